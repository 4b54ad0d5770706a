"""Every `hrpqp` command and sub-command prints its help (docs/commands.md points users at it)."""

import argparse

import pytest

from hrp_qp_control.cli import build_parser


def _help_paths(parser, prefix=()):
    yield prefix
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _help_paths(sub, prefix + (name,))


PATHS = list(_help_paths(build_parser()))


@pytest.mark.parametrize("path", PATHS, ids=[" ".join(p) or "hrpqp" for p in PATHS])
def test_help_exits_zero(path, capsys):
    with pytest.raises(SystemExit) as done:
        build_parser().parse_args([*path, "--help"])
    assert done.value.code == 0
    assert "usage: hrpqp" in capsys.readouterr().out


def test_negative_coordinates_are_numbers():
    args = build_parser().parse_args(["goal", "com", "0.0", "-0.05", "0.85"])
    assert (args.x, args.y, args.z) == (0.0, -0.05, 0.85)
