"""The one robot switch of every `hrpqp` command: `--robot ROBOT`."""

from __future__ import annotations


def add_robot_argument(parser) -> None:
    parser.add_argument(
        "--robot",
        default=None,
        metavar="ROBOT",
        help="a packaged robot (hrp5p_like, talos, h1) or a robot file (default: the params files', hrp5p_like)",
    )
