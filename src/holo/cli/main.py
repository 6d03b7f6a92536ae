"""Entry point of the ``holo`` command.

Each sub-command lives in its own module of ``holo.cli`` exposing ``register(subparsers)``, which adds
its parser and sets ``func`` (called with the parsed namespace, returning an exit code). Errors that a
user can fix are raised as ``holo.errors.HoloError`` and printed as one line. Results go to stdout,
messages to the ``holo`` logger on stderr (``holo.log``: ``-v`` / ``-q``).
"""

from __future__ import annotations

import argparse
import importlib
import re
import signal
import sys

from holo import __version__
from holo.errors import HoloError
from holo.log import setup as setup_logging
from holo.log import verbosity_level

#: Sub-command modules, in the order they are listed by ``holo --help``.
COMMAND_MODULES: list[str] = [
    "holo.cli.demo",
    "holo.cli.osm",
    "holo.cli.synth",
    "holo.cli.data",
    "holo.cli.train",
    "holo.cli.coarse",
    "holo.cli.localize",
    "holo.cli.export",
    "holo.cli.bench",
]


#: Commands that handle SIGTERM themselves (training: Lightning saves last.ckpt and stops).
OWN_SIGTERM = ("train",)


class _Terminated(BaseException):
    """SIGTERM, raised where the process was, so cleanups run (not an Exception: nothing swallows it)."""


def _terminate(signum: int, frame: object) -> None:
    raise _Terminated


class DefaultsFormatter(argparse.HelpFormatter):
    """Help that states every option's default (unless its text already does)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if (
            action.option_strings
            and action.default not in (None, False, argparse.SUPPRESS)
            and "default" not in text.lower()
        ):
            text += " (default: %(default)s)"
        return text


class HoloParser(argparse.ArgumentParser):
    """``holo``'s parsers (sub-commands included): defaults shown in ``--help``, and a usage error as one
    line naming the option (exit status 2), like every other error of holo."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", DefaultsFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _verbosity(parser: argparse.ArgumentParser, default: object) -> None:
    parser.add_argument(
        "-v", "--verbose", action="count", default=default, help="also show debug messages (on stderr)"
    )
    parser.add_argument(
        "-q", "--quiet", action="count", default=default, help="only warnings and errors; no progress bars"
    )


def build_parser() -> argparse.ArgumentParser:
    parser = HoloParser(prog="holo", description="Homography-guided localization on OSM maps.")
    parser.add_argument("--version", action="version", version=f"holo {__version__}")
    _verbosity(parser, 0)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    stack = list(sub.choices.values())  # holo -q CMD and holo CMD [SUBCMD] ... -q alike
    while stack:
        command = stack.pop()
        _verbosity(command, argparse.SUPPRESS)
        for action in command._actions:
            if isinstance(action, argparse._SubParsersAction):
                stack.extend(action.choices.values())
    return parser


def _join_negative_values(argv: list[str]) -> list[str]:
    """``--center -30,40`` -> ``--center=-30,40``: argparse reads a value that starts with '-' and is not a
    plain number as an option, so comma lists with a negative first value need the '=' form."""
    out: list[str] = []
    for arg in argv:
        if (
            out
            and out[-1].startswith("--")
            and "=" not in out[-1]
            and re.fullmatch(r"-[\d.][\d.eE+-]*(,[-\d.eE+]+)+", arg)
        ):
            out[-1] = f"{out[-1]}={arg}"
        else:
            out.append(arg)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = _join_negative_values(list(sys.argv[1:] if argv is None else argv))
    # Config overrides (key=value) may come anywhere after the sub-command, between its options.
    args, extra = parser.parse_known_args(argv)
    if extra:
        if not hasattr(args, "overrides") or any(e.startswith("-") or "=" not in e for e in extra):
            parser.error(f"unrecognized arguments: {' '.join(extra)}")
        args.overrides = [*args.overrides, *extra]
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    setup_logging(verbosity_level(args.verbose, args.quiet))
    # SIGTERM unwinds like Ctrl-C, so what a command writes is cleaned up (atomic writes' temporary
    # files, staging folders). Not for training: Lightning's own handler saves last.ckpt there.
    previous = None if args.command in OWN_SIGTERM else signal.signal(signal.SIGTERM, _terminate)
    try:
        return int(args.func(args) or 0)
    except _Terminated:
        print(f"holo {args.command}: stopped by SIGTERM", file=sys.stderr)
        return 128 + signal.SIGTERM
    except HoloError as exc:
        print(f"holo {args.command}: error: {exc}", file=sys.stderr)
        return getattr(exc, "exit_code", 1)
    except OSError as exc:
        # The environment refused (an unwritable output, a missing or full disk): say what and where.
        where = f": {exc.filename}" if exc.filename else ""
        print(f"holo {args.command}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        # What an interrupted command leaves is already cleaned up (staging folders, atomic writes).
        print(f"holo {args.command}: interrupted", file=sys.stderr)
        return 128 + signal.SIGINT
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
