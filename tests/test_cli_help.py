"""Every command's ``--help`` works: a user's first try of each command must not end in a traceback."""

from __future__ import annotations

import argparse

import pytest

from binpick.cli import build_parser, main


def _commands(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    """The command paths of a parser and of every subcommand below it (``("calibrate", "photometric")``)."""
    out = [path]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                out += _commands(sub, (*path, name))
    return out


COMMANDS = _commands(build_parser())


def test_every_top_level_command_is_walked():
    names = {c[0] for c in COMMANDS if c}
    assert {"demo", "sim", "run", "calibrate", "eval", "bench", "config"} <= names


@pytest.mark.parametrize("command", COMMANDS, ids=lambda c: " ".join(c) or "binpick")
def test_help_exits_zero_with_examples(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([*command, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: binpick")
    assert "examples:" in out, f"'binpick {' '.join(command)} --help' shows no examples"


@pytest.mark.parametrize("command", [c for c in COMMANDS if c], ids=lambda c: " ".join(c))
def test_every_option_group_has_help(command, capsys):
    parser = build_parser()
    for name in command:
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = sub.choices[name]
    for group in parser._action_groups:
        for action in group._group_actions:
            if isinstance(action, argparse._SubParsersAction) or action.help == argparse.SUPPRESS:
                continue
            assert action.help, (
                f"'binpick {' '.join(command)}' option {action.option_strings or action.dest} has no help"
            )
