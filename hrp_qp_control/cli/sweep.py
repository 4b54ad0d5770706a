"""`hrpqp sweep`: lifting_feet over many mass-perturbation seeds and torque scales, per mode.

The evidence the paper did not give (it tested one mass draw). Success = the scenario completed,
no fall, no torque-limit violation. Runs execute in local worker processes, or on a Dask cluster
with `--scheduler ADDRESS` (the optional `cluster` extra). Writes sweep.json, sweep.md and a
success-rate plot per mode into DIR (and the sweep's table into DIR/report.md when a reproduction
is there).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .json_output import with_provenance
from .reproduce import default_out_dir
from .robot_option import add_robot_argument

# Seconds to reach --scheduler: dask's default (30 s, then a long traceback) looks like a hang.
CONNECT_TIMEOUT = 10


EPILOG = "The controller's model has the paper's +-10 % link-mass errors, one draw per seed."


def add_arguments(parser):
    parser.add_argument("--seeds", type=int, default=20, help="mass-perturbation seeds 0..N-1 (default 20)")
    parser.add_argument(
        "--torque-scales",
        type=float,
        nargs="+",
        default=[0.8, 0.9, 1.0],
        help="simulated torque scales (default 0.8 0.9 1.0)",
    )
    parser.add_argument(
        "--modes",
        nargs="+",
        choices=["none", "decoupled", "passivity"],
        default=["none", "decoupled", "passivity"],
        help="controllers (default all three)",
    )
    parser.add_argument("--out", metavar="DIR", help="output directory (default runs/<timestamp>/)")
    parser.add_argument("--jobs", type=int, default=None, help="local worker processes (default: 2 or the cores)")
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on this Dask scheduler (e.g. tcp://host:8786); an error if it does not answer "
        f"within {CONNECT_TIMEOUT} s",
    )
    add_robot_argument(parser)
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        help="cap every run at this many simulated seconds (default: the scenario's length)",
    )


def run_sweep(modes, seeds, torque_scales, executor, duration=None, robot=None) -> dict:
    """sweep.json's content for these runs on this executor."""
    from hrp_qp_control.experiments.report.runs import sweep_outcome, sweep_result, sweep_runs

    specs = sweep_runs(modes, seeds, torque_scales, duration, robot)

    def done(r):
        print(
            f"sweep {r['mode']:<10} seed {r['seed']:3d} torque scale {r['torque_scale']:g}: "
            f"{'success' if r['success'] else 'FAILED (' + str(r['scenario_phase']) + ')'}",
            file=sys.stderr,
        )

    return sweep_result(specs, executor.map(sweep_outcome, specs, on_result=done))


def scheduler_problem(address: str) -> str | None:
    """Why the Dask scheduler at `address` cannot be used (one line), or None: checked before the sweep
    starts, so that a wrong address is an error rather than a wait."""
    from dask.distributed import Client

    try:
        Client(address, timeout=CONNECT_TIMEOUT).close()
    except (OSError, ValueError, TypeError) as e:  # nothing answered in time / a malformed address
        return f"cannot connect to the Dask scheduler {address}: {e}"
    return None


def open_executor(command: str, jobs: int, scheduler: str | None):
    """(executor, where it runs) for `hrpqp <command>`, or None after a one-line error on stderr
    (--scheduler without dask installed, or a scheduler that does not answer)."""
    from hrp_qp_control.experiments.report.runs import make_executor

    try:
        executor = make_executor(jobs, scheduler)
    except RuntimeError as e:  # --scheduler without dask installed
        print(f"hrpqp {command}: {e}", file=sys.stderr)
        return None
    problem = scheduler_problem(scheduler) if scheduler else None
    if problem:
        print(f"hrpqp {command}: {problem}", file=sys.stderr)
        return None
    return executor, (f"Dask scheduler {scheduler}" if scheduler else f"{executor.jobs} local worker(s)")


def write_outputs(out: Path, sweep: dict) -> list[Path]:
    from hrp_qp_control.experiments.report import figures, report_md

    out.mkdir(parents=True, exist_ok=True)
    (out / "sweep.json").write_text(json.dumps(with_provenance(sweep), indent=2) + "\n")
    paths = [out / "sweep.json", report_md.write_sweep_md(out, sweep), *figures.sweep_success(sweep, out)]
    if (out / "summary.json").exists():
        paths.append(report_md.write_report(out))
    return paths


def run(args) -> int:
    from hrp_qp_control.experiments.report.report_md import sweep_table

    if args.seeds < 1:
        print("hrpqp sweep: --seeds must be at least 1", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else default_out_dir()
    opened = open_executor("sweep", args.jobs, args.scheduler)
    if opened is None:
        return 2
    executor, where = opened
    n = len(args.modes) * len(args.torque_scales) * args.seeds
    print(f"hrpqp sweep: {n} runs on {where} into {out}", file=sys.stderr)
    try:
        sweep = run_sweep(args.modes, args.seeds, args.torque_scales, executor, args.duration, args.robot)
    except RuntimeError as e:  # a run's process failed; its traceback is on stderr above
        print(f"hrpqp sweep: {e}", file=sys.stderr)
        return 1
    paths = write_outputs(out, sweep)
    print(sweep_table(sweep))
    print("wrote: " + ", ".join(str(p) for p in paths))
    return 0
