"""holo's messages: results on stdout, everything else through ``logging`` on stderr.

A command's results (tables, a localized pose, what ``holo osm info`` reads) are printed to stdout;
what it is doing (files written, datasets reused, warnings) goes to the ``holo`` logger, and progress
bars to stderr. ``holo -v`` shows debug messages, ``holo -q`` only warnings and errors, without
progress bars. Progress bars draw only on a terminal: a log file gets no carriage-return frames.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Iterable
from typing import Any, TypeVar

from tqdm import tqdm

T = TypeVar("T")

#: The root of holo's loggers (``holo.data.dataset`` etc. log below it).
LOGGER = "holo"


def verbosity_level(verbose: int = 0, quiet: int = 0) -> int:
    """``-v`` / ``-q`` counts -> a logging level: INFO by default, DEBUG with -v, WARNING with -q."""
    if quiet:
        return logging.WARNING
    return logging.DEBUG if verbose else logging.INFO


class _Format(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        msg = record.getMessage()
        if record.levelno >= logging.WARNING:
            return f"holo: {record.levelname.lower()}: {msg}"
        if record.levelno <= logging.DEBUG:
            return f"holo: debug: {record.name}: {msg}"
        return msg


class _Stderr(logging.StreamHandler):
    """A handler on whatever ``sys.stderr`` is when a record is written (a redirected or captured one)."""

    @property
    def stream(self):  # type: ignore[override]
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:
        pass


def setup(level: int = logging.INFO) -> None:
    """Send holo's log records at ``level`` and above to stderr (once; a later call sets the level)."""
    log = logging.getLogger(LOGGER)
    log.setLevel(level)
    if not any(isinstance(h, _Stderr) for h in log.handlers):
        handler = _Stderr()
        handler.setFormatter(_Format())
        log.addHandler(handler)


def progress_enabled() -> bool:
    """Whether progress bars draw: stderr is a terminal and messages at INFO are shown."""
    return sys.stderr.isatty() and logging.getLogger(LOGGER).getEffectiveLevel() <= logging.INFO


def progress_bar(iterable: Iterable[T] | None = None, **kwargs: Any) -> tqdm:
    """A tqdm bar on stderr that draws only where ``progress_enabled`` (``disable=True`` forces it off)."""
    disable = bool(kwargs.pop("disable", False)) or not progress_enabled()
    return tqdm(iterable, disable=disable, file=sys.stderr, **kwargs)
