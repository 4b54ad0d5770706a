"""`hrpqp bench`: our control step against its floors and the peer controllers, and the closed loops.

Runs single-threaded (BLAS/OpenMP thread counts set to 1 before numpy loads; the command re-executes
itself if they were not) and pinned to one core when the OS allows. The round trip over DDS runs
its two processes on every core the command was given (one core would time the scheduler).
Peer venvs are looked up under ./.venv-peers (`make bench-peers`).
"""

from __future__ import annotations

import os
import sys
from typing import Any

from .json_output import write_json
from .robot_option import add_robot_argument

SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
TINY: dict[str, Any] = {  # BenchSettings fields of `--tiny`
    "steps": 200,
    "repeats": 1,
    "closed_loop_s": 0.5,
    "nodes_s": 0.5,
    "realtime_s": 0.5,
    "roundtrip_samples": 50,
    "flood_goals": 500,
}


EPILOG = "The controller's model has the paper's +-10 % link-mass errors (seed 0), as in every experiment."


def add_arguments(parser):
    parser.add_argument("--json", metavar="FILE", help="write the report there ('-' for stdout)")
    parser.add_argument("--plot", metavar="FILE", help="draw the step times as a PNG figure there")
    parser.add_argument("--steps", type=int, default=2000, help="control steps per repeat (default 2000)")
    parser.add_argument("--repeats", type=int, default=3, help="repeats of each measurement (default 3)")
    parser.add_argument("--peers", action="store_true", help="also run TSID and PlaCo (their venvs: make bench-peers)")
    parser.add_argument(
        "--tiny",
        action="store_true",
        help=f"a quick check that everything runs ({TINY['steps']} steps, 1 repeat, short closed loop)",
    )
    parser.add_argument(
        "--solvers",
        action="store_true",
        help="only the QP backends on the recorded QP set (bench/qp_set.npz): times, iterations, residuals",
    )
    parser.add_argument(
        "--record-qps",
        metavar="FILE",
        help="record the QP set from the controller's runs into FILE (a few minutes), then stop",
    )
    add_robot_argument(parser)


def _single_threaded() -> bool:
    return all(os.environ.get(k) == v for k, v in SINGLE_THREAD_ENV.items())


def _pin_to_one_core() -> int | None:
    from hrp_qp_control.experiments.bench.peers.runner import BENCH_CORE

    if not hasattr(os, "sched_setaffinity"):
        return None
    allowed = sorted(os.sched_getaffinity(0))
    core = BENCH_CORE if BENCH_CORE in allowed else allowed[0]
    os.sched_setaffinity(0, {core})
    return core


def run(args) -> int:
    if not _single_threaded():
        if "numpy" in sys.modules:  # too late for the thread pools: start again with the environment set
            entry = "import sys; from hrp_qp_control.cli import main; sys.exit(main(sys.argv[1:]))"
            os.execve(sys.executable, [sys.executable, "-c", entry, *sys.argv[1:]], {**os.environ, **SINGLE_THREAD_ENV})
        os.environ.update(SINGLE_THREAD_ENV)

    progress = lambda msg: print(f"hrpqp bench: {msg}", file=sys.stderr, flush=True)  # noqa: E731
    if args.record_qps or args.solvers:
        return _record_qps(args, progress) if args.record_qps else _solvers(args, progress)

    from hrp_qp_control.experiments.bench.suite import BenchSettings, format_table, run_bench

    settings = BenchSettings(
        steps=args.steps, repeats=args.repeats, peers=args.peers, repo_root=os.getcwd(), robot=args.robot
    )
    if args.tiny:
        settings = BenchSettings(**TINY, peers=args.peers, repo_root=os.getcwd(), robot=args.robot)
    if settings.steps < 1 or settings.repeats < 1:
        print("hrpqp bench: --steps and --repeats must be >= 1", file=sys.stderr)
        return 2
    cores = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    core = _pin_to_one_core()
    report = run_bench(settings, progress=progress, all_cores=cores)
    report["settings"].update({"pinned_core": core, "blas_threads": 1})
    write_json(report, args.json)
    if args.plot:
        from hrp_qp_control.experiments.bench.plot import plot_bench

        plot_bench(report, args.plot)
    print(format_table(report), file=sys.stderr if args.json == "-" else sys.stdout)
    return 0


def _record_qps(args, progress) -> int:
    from pathlib import Path

    from hrp_qp_control.experiments.bench import qp_set

    from .json_output import provenance

    qps = qp_set.record(progress)
    qp_set.save(qps, Path(args.record_qps), provenance())
    bad = sum(not q.feasible for q in qps)
    print(f"{len(qps)} QPs ({bad} infeasible) written to {args.record_qps}")
    return 0


def _solvers(args, progress) -> int:
    from hrp_qp_control.experiments.bench.solvers import format_table, run_solver_bench

    repeats = 1 if args.tiny else args.repeats
    load_before = os.getloadavg() if hasattr(os, "getloadavg") else None
    core = _pin_to_one_core()
    report = run_solver_bench(repeats=repeats, progress=progress)
    report["settings"].update({"pinned_core": core, "blas_threads": 1})
    report["load_average_before"] = [round(x, 2) for x in load_before] if load_before else None
    write_json(report, args.json)  # its provenance: the load average at the end
    if args.plot:
        from hrp_qp_control.experiments.bench.plot import plot_solvers

        plot_solvers(report, args.plot)
    print(format_table(report), file=sys.stderr if args.json == "-" else sys.stdout)
    return 0
