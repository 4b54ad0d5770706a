"""`hrpqp margin`: each integral term's stability limit in lambda, per simulation set-up and anti-windup.

lifting_feet per set-up x mode x anti-windup x lambda x mass seed (report/margin.py), on local
worker processes or a Dask cluster (`--scheduler`, as `hrpqp sweep`). Prints per set-up, mode and
anti-windup the limit interval beside the predicted limit of the linearised loop
(experiments/stability.py), the outcomes per lambda and the comparison at each interval's lower
end; writes them with every run's metrics to --json and the curves to --plot.
"""

from __future__ import annotations

import json
import resource
import sys
import time
from pathlib import Path

from hrp_qp_control.experiments.setups import SETUPS
from .json_output import with_provenance
from hrp_qp_control.params.controller import ANTI_WINDUPS, CONTROLLER_PARAMS
from .robot_option import add_robot_argument

MODES = ("decoupled", "passivity", "decoupled_aware", "passivity_unaware")
LAMBDAS = (10.0, 30.0, 50.0, 100.0, 200.0, 300.0, 400.0, 500.0)
RULE = (
    "A run succeeds when lifting_feet completes with no fall and no torque beyond the limits and the "
    "anti-windup was active on at most 1 % of its ticks; with the anti-windup active on more it is "
    "'saturated' (the clamp, not the gain, made the integral action): neither a success nor a fall, "
    "it ends a mode's stable range as a fall does. limit_interval [lo, hi): lo the largest lambda up "
    "to which every seed succeeded at every lambda, hi the smallest at which one did not."
)


EPILOG = "The controller's model has the paper's +-10 % link-mass errors, one draw per seed."


def add_arguments(parser):
    from .sweep import CONNECT_TIMEOUT

    parser.description = (parser.description or "") + ". " + RULE
    setups = "; ".join(f"{s.name}: {s.summary}" for s in SETUPS.values())
    paper_like = [s.name for s in SETUPS.values() if s.joint_friction]
    parser.add_argument(
        "--setups",
        nargs="+",
        choices=list(SETUPS),
        default=paper_like,
        help=f"simulation set-ups (default {' '.join(paper_like)}): {setups}",
    )
    parser.add_argument(
        "--modes",
        nargs="+",
        choices=MODES,
        default=list(MODES[:2]),
        help="decoupled, passivity (default both, each with controller.yaml's awareness of L s) and the "
        "crossed cases decoupled_aware (its L s inside the QP) and passivity_unaware (outside it)",
    )
    parser.add_argument(
        "--anti-windup",
        dest="anti_windups",
        nargs="+",
        choices=ANTI_WINDUPS,
        default=[CONTROLLER_PARAMS["integral.anti_windup"].value],
        help=f"integral.anti_windup settings to run (default controller.yaml's, {CONTROLLER_PARAMS['integral.anti_windup'].value}; "
        "none is the paper's controller)",
    )
    parser.add_argument(
        "--lambdas",
        type=float,
        nargs="+",
        default=list(LAMBDAS),
        help="integral gains lambda [1/s] (default " + " ".join(f"{v:g}" for v in LAMBDAS) + ")",
    )
    parser.add_argument("--seeds", type=int, default=5, help="mass-perturbation seeds 0..N-1 (default 5)")
    parser.add_argument(
        "--refine",
        action="store_true",
        help="search each interval instead of running the whole grid: up the lambdas to the first that "
        "does not succeed, then bisect on the same seeds until the interval is within 10 %% of its "
        "lower end",
    )
    parser.add_argument("--jobs", type=int, default=None, help="local worker processes (default: 2 or the cores)")
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on this Dask scheduler (e.g. tcp://host:8786); an error if it does not answer "
        f"within {CONNECT_TIMEOUT} s",
    )
    parser.add_argument("--json", metavar="FILE", help="write the results (every run's metrics) there")
    parser.add_argument("--plot", metavar="FILE", help="write the outcome curves (PNG) there")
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
    parser.add_argument(
        "--predict",
        action="store_true",
        help="with --from: compute the predicted limits again with this code (else the files' are merged)",
    )


def run(args) -> int:
    from hrp_qp_control.experiments.report import margin as mg
    from .sweep import open_executor

    if args.sources:
        try:
            inputs = [json.loads(Path(p).read_text()) for p in args.sources]
            margin = mg.combine(inputs)
        except (OSError, ValueError, KeyError, TypeError) as e:
            print(f"hrpqp margin: --from: {type(e).__name__}: {e}", file=sys.stderr)
            return 2
        margin["inputs"] = [
            {"file": p, "provenance": d.get("provenance"), "compute": d.get("compute")}
            for p, d in zip(args.sources, inputs, strict=True)
        ]
        if args.predict:
            margin["predicted_lambda_limit"] = _predictions(
                margin["setups"],
                margin["modes"],
                len(margin["seeds"]),
                args.robot or (margin.get("robot") or {}).get("name"),
            )
        return _write(args, margin)
    if args.seeds < 1 or any(lam <= 0 for lam in args.lambdas):
        print("hrpqp margin: --seeds must be at least 1 and every lambda > 0", file=sys.stderr)
        return 2
    opened = open_executor("margin", args.jobs, args.scheduler)
    if opened is None:
        return 2
    executor, where = opened
    n = len(args.setups) * len(args.modes) * len(args.anti_windups)
    print(
        f"hrpqp margin: {n} set-up x mode x anti-windup, {args.seeds} seeds, "
        + ("searched (--refine)" if args.refine else f"{len(set(args.lambdas))} lambdas each")
        + f", on {where}",
        file=sys.stderr,
    )

    def done(r):
        print(
            f"margin {r['setup']:<10} {r['mode']:<17} {r['anti_windup']:<9} lambda {r['integral_lambda']:6g} "
            f"seed {r['seed']:2d}: {r['outcome']}"
            + ("" if r["outcome"] == "success" else f" ({r['scenario_phase']}, anti-windup {r['windup_fraction']})"),
            file=sys.stderr,
        )

    wall0 = time.perf_counter()
    try:
        margin = mg.run_margin(
            executor,
            args.setups,
            args.modes,
            args.anti_windups,
            args.lambdas,
            args.seeds,
            refine=args.refine,
            duration=args.duration,
            robot=args.robot,
            on_result=done,
        )
    except RuntimeError as e:  # a run's process failed; its traceback is on stderr above
        print(f"hrpqp margin: {e}", file=sys.stderr)
        return 1
    margin["predicted_lambda_limit"] = _predictions(args.setups, args.modes, args.seeds, args.robot)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    executed = sum("same_as" not in r for r in margin["runs"])
    margin["compute"] = {
        "wall_s": round(time.perf_counter() - wall0, 1),
        # local workers only: a Dask cluster's processes are not this process's children
        "cpu_s_local_children": round(children.ru_utime + children.ru_stime, 1),
        "runs_executed": executed,
        "runs_shared": len(margin["runs"]) - executed,
    }
    return _write(args, margin)


def _predictions(setups, modes, seeds: int, robot) -> dict:
    from hrp_qp_control.experiments.report.margin import VARIANTS
    from hrp_qp_control.experiments.stability import predicted_limits

    print("hrpqp margin: the linearised loop's predicted limits ...", file=sys.stderr)
    return predicted_limits(setups, {m: VARIANTS[m] for m in modes}, range(seeds), robot=robot)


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
