"""`hrpqp`: the umbrella command for users without ROS.

Each subcommand lives in its own module with `add_arguments(parser)` and `run(args) -> int`;
heavy imports stay inside `run` so that `hrpqp --help` is instant.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from hrp_qp_control.ros import BackendError  # light: the backend itself loads on first use

from . import json_output

# name -> (module, one-line help)
COMMANDS = {
    "demo": ("hrp_qp_control.cli.demo", "the main job: what `make demo` runs"),
    "topic": ("hrp_qp_control.cli.topic", "list topics / echo a topic as YAML, without ROS (like ros2 topic)"),
    "simulate": ("hrp_qp_control.cli.simulate", "simulator + controller in one process, lockstep, headless"),
    "bench": (
        "hrp_qp_control.cli.bench",
        "time the control step against its floors and TSID/PlaCo; closed-loop real-time factors",
    ),
    "launch": ("hrp_qp_control.cli.launch", "start sim_bridge, controller and task_manager (like ros2 launch)"),
    "goal": ("hrp_qp_control.cli.goal", "send a CoM/pose/posture/scenario goal to the task manager"),
    "reproduce": (
        "hrp_qp_control.cli.reproduce",
        "the paper's section IV comparison: runs, report, figures, MCAP logs",
    ),
    "sweep": ("hrp_qp_control.cli.sweep", "lifting_feet over many mass seeds and torque scales, per controller"),
    "margin": ("hrp_qp_control.cli.margin", "each integral term's largest stable lambda, per simulation set-up"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hrpqp", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, (module, help_) in COMMANDS.items():
        mod = importlib.import_module(module)
        # EPILOG: what a command's controller models wrongly on purpose (the paper's mass errors)
        p = sub.add_parser(name, help=help_, description=help_, epilog=getattr(mod, "EPILOG", None))
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    if argv is None:  # the process's entry point: runs must not depend on the heap layout
        from hrp_qp_control.runtime.determinism import reexec_with_aligned_heap

        reexec_with_aligned_heap()
    args = build_parser().parse_args(argv)
    json_output.set_command_line(sys.argv[1:] if argv is None else argv)
    try:
        return int(args._run(args) or 0)
    except BackendError as e:  # raised wherever a command first uses the ROS layer
        print(f"hrpqp {args.command}: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
