import argparse

import pytest

from holo.cli.main import main


def test_help_and_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert "holo" in capsys.readouterr().out
    assert main([]) == 2
    with pytest.raises(SystemExit):
        main(["demo", "--bogus"])


def _all_actions(parser, name="holo"):
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub_name, sub in action.choices.items():
                yield from _all_actions(sub, f"{name} {sub_name}")
        elif not isinstance(action, (argparse._HelpAction, argparse._VersionAction)):
            yield name, sub_parser_formatter(parser), action


def sub_parser_formatter(parser):
    return parser._get_formatter()


def test_every_option_has_help_and_shows_its_default():
    from holo.cli.main import build_parser

    missing = []
    for name, formatter, action in _all_actions(build_parser()):
        text = formatter._get_help_string(action) % {"default": action.default}
        # SUPPRESS: -v / -q after a sub-command, whose default is the top-level option's.
        needs_default = action.option_strings and action.default not in (None, False, argparse.SUPPRESS)
        if not action.help or (needs_default and "default" not in text.lower()):
            missing.append(f"{name} {action.option_strings or action.dest}")
    assert not missing, missing
