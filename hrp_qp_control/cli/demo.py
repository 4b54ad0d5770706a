"""`hrpqp demo`: the main job a new user sees (what `make demo` runs).

`hrpqp reproduce --quick`: the paper's lifting-feet motion with the three controllers (inverse
dynamics, decoupled integral, passivity-based) under the full disturbance model, in parallel
worker processes; then the report's path (report.md, figures, one MCAP per run).
"""

from . import reproduce
from .robot_option import add_robot_argument


EPILOG = "The controller's model has the paper's +-10 % link-mass errors (seed 0; section IV-A)."


def add_arguments(parser):
    parser.add_argument("--out", metavar="DIR", help="output directory (default runs/<timestamp>/)")
    parser.add_argument("--jobs", type=int, default=None, help="worker processes (default: 2 or the cores, if fewer)")
    add_robot_argument(parser)


def run(args) -> int:
    """`reproduce --quick` with demo's options over reproduce's own defaults (so a new reproduce
    option needs nothing here)."""
    import argparse

    parser = argparse.ArgumentParser()
    reproduce.add_arguments(parser)
    full = parser.parse_args([])
    vars(full).update(vars(args))
    full.quick = True
    return reproduce.run(full)
