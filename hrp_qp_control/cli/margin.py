"""`hrpqp margin`: each integral term's stability margin in lambda, per simulation set-up.

lifting_feet per set-up x mode x lambda x mass seed (report/margin.py), on local worker processes
or a Dask cluster (`--scheduler`, as `hrpqp sweep`). Prints the largest stable lambda per set-up and
mode, the success rates and the comparison at each mode's own largest stable lambda; writes them
with every run's metrics to --json and the success-rate curves to --plot.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from hrp_qp_control.experiments.setups import SETUPS
from .json_output import with_provenance
from .robot_option import add_robot_argument

MODES = ("decoupled", "passivity")
LAMBDAS = (10.0, 20.0, 30.0, 50.0, 75.0, 100.0, 150.0, 200.0, 300.0, 400.0)


EPILOG = "The controller's model has the paper's +-10 % link-mass errors, one draw per seed."


def add_arguments(parser):
    from .sweep import CONNECT_TIMEOUT

    setups = "; ".join(f"{s.name}: {s.summary}" for s in SETUPS.values())
    parser.add_argument(
        "--setups",
        nargs="+",
        choices=list(SETUPS),
        default=list(SETUPS),
        help=f"simulation set-ups (default all): {setups}",
    )
    parser.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES), help="integral modes (default both)")
    parser.add_argument(
        "--lambdas",
        type=float,
        nargs="+",
        default=list(LAMBDAS),
        help="integral gains lambda [1/s] (default " + " ".join(f"{v:g}" for v in LAMBDAS) + ")",
    )
    parser.add_argument("--seeds", type=int, default=3, help="mass-perturbation seeds 0..N-1 (default 3)")
    parser.add_argument("--jobs", type=int, default=None, help="local worker processes (default: 2 or the cores)")
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on this Dask scheduler (e.g. tcp://host:8786); an error if it does not answer "
        f"within {CONNECT_TIMEOUT} s",
    )
    parser.add_argument("--json", metavar="FILE", help="write the results (every run's metrics) there")
    parser.add_argument("--plot", metavar="FILE", help="write the success-rate plot (PNG) there")
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        help="cap every run at this many simulated seconds (default: the scenario's length)",
    )
    add_robot_argument(parser)
    parser.add_argument(
        "--from",
        dest="sources",
        nargs="+",
        metavar="JSON",
        help="run nothing: combine these margin JSON files (e.g. one per set-up) into one result",
    )


def run(args) -> int:
    from hrp_qp_control.experiments.report import margin as mg
    from .sweep import open_executor

    if args.sources:
        try:
            inputs = [json.loads(Path(p).read_text()) for p in args.sources]
            margin = mg.combine(inputs)
        except (OSError, ValueError, KeyError) as e:
            print(f"hrpqp margin: --from: {type(e).__name__}: {e}", file=sys.stderr)
            return 2
        margin["inputs"] = [
            {"file": p, "provenance": d.get("provenance")} for p, d in zip(args.sources, inputs, strict=True)
        ]
        return _write(args, margin)
    if args.seeds < 1 or any(lam <= 0 for lam in args.lambdas):
        print("hrpqp margin: --seeds must be at least 1 and every lambda > 0", file=sys.stderr)
        return 2
    opened = open_executor("margin", args.jobs, args.scheduler)
    if opened is None:
        return 2
    executor, where = opened
    specs = mg.margin_runs(args.setups, args.modes, sorted(set(args.lambdas)), args.seeds, args.duration, args.robot)
    print(f"hrpqp margin: {len(specs)} runs on {where}", file=sys.stderr)

    def done(r):
        print(
            f"margin {r['setup']:<10} {r['mode']:<10} lambda {r['integral_lambda']:5g} seed {r['seed']:2d}: "
            f"{'success' if r['success'] else 'FAILED (' + str(r['scenario_phase']) + ')'}",
            file=sys.stderr,
        )

    try:
        margin = mg.run_margin(specs, executor, on_result=done)
    except RuntimeError as e:  # a run's process failed; its traceback is on stderr above
        print(f"hrpqp margin: {e}", file=sys.stderr)
        return 1
    return _write(args, margin)


def _write(args, margin) -> int:
    from hrp_qp_control.experiments.report import margin as mg

    wrote = []
    if args.json:
        Path(args.json).write_text(json.dumps(with_provenance(margin), indent=2) + "\n")
        wrote.append(args.json)
    if args.plot:
        wrote.append(str(mg.figure(margin, args.plot)))
    print(mg.margin_table(margin), mg.rate_table(margin), mg.comparison_table(margin), sep="\n\n")
    if wrote:
        print("wrote: " + ", ".join(wrote))
    return 0
