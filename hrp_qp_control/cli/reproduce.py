"""`hrpqp reproduce`: the paper's section IV in one command.

Bowing x chest gain sets a, b x {none, decoupled, passivity} and lifting_feet x the three
controllers (`--quick`: lifting_feet only), in-process and lockstep, with the full disturbance
model (torque scale 0.9, Table I friction, +-10 % link masses, seed 0), in parallel worker
processes. Writes into DIR (default runs/<timestamp>/): summary.json, report.md, the PNG
figures and one MCAP per run. Progress on stderr, the table of runs on stdout.

summary.json: {"settings": {...}, "runs": [one object per run]}, each run with the keys of
`hrpqp simulate --json` (SUMMARY_KEYS and the scenario's SCENARIO_KEYS below) plus its spec
(name, seed, torque_scale, mass_error) and "mcap": {"file", "messages": {topic: count}}.
A metric with nothing to measure (e.g. left_foot_rms_m before the left foot lifts) is null, as
is the end of the phase still running when a run stops.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from hrp_qp_control.params.controller import ANTI_WINDUPS
from .json_output import with_provenance
from .robot_option import add_robot_argument


SUMMARY_KEYS = (
    "name",
    "scenario",
    "mode",
    "seed",
    "torque_scale",
    "mass_error",
    "completed",
    "fell",
    "duration_s",
    "ticks",
    "torque_limit_violations",
    "qp_failures",
    "qp_failed_share",
    "cycle_ms_median",
    "cycle_ms_p99",
    "normal_force_gap_mean_N",
    "com_final",
    "base_height_final",
    "windup_ticks",
    "windup_fraction",
    "over_bound_ticks",
    "integral_torque_rms_Nm",
    "integral_torque_slow_rms_Nm",
    "normal_force_gap_by_phase",
    "anti_windup",
    "scenario_phase",
    "phases",
    "mcap",
    "robot",
)
SCENARIO_KEYS = {
    "bowing": ("gain_set", "chest_pitch_final_error_deg", "chest_pitch_max_deg", "chest_pitch_hold_s"),
    "lifting_feet": (
        "com_xy_rms_m",
        "right_hand_final_error_m",
        "left_foot_rms_m",
        "left_foot_lifted_s",
        "normal_force_discrepancy_max_N",
        "left_foot_rise_m",
    ),
}


# The paper's set-up: Table II's contact and finite-difference velocity (docs/margin.md).
DEFAULT_SETUP = "table2_fd"


EPILOG = "The controller's model has the paper's +-10 % link-mass errors (seed 0; section IV-A)."


def add_arguments(parser):
    from hrp_qp_control.experiments.setups import SETUPS

    parser.add_argument("--out", metavar="DIR", help="output directory (default runs/<timestamp>/)")
    parser.add_argument(
        "--setup",
        choices=list(SETUPS),
        default=DEFAULT_SETUP,
        help=f"simulation set-up (default {DEFAULT_SETUP}): "
        + "; ".join(f"{s.name}: {s.summary}" for s in SETUPS.values()),
    )
    parser.add_argument(
        "--margin",
        metavar="JSON",
        help="an `hrpqp margin --json` file: its limit intervals for this set-up make "
        "the claims table's margin row (without it the row says how to get one)",
    )
    parser.add_argument(
        "--anti-windup",
        choices=ANTI_WINDUPS,
        default=None,
        help="integral.anti_windup for every run (default controller.yaml's; none is the paper's controller)",
    )
    parser.add_argument("--quick", action="store_true", help="lifting_feet only (three runs)")
    parser.add_argument("--jobs", type=int, default=None, help="worker processes (default: 2 or the cores, if fewer)")
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        help="cap every run at this many simulated seconds (default: each scenario's length)",
    )
    add_robot_argument(parser)


def default_out_dir() -> Path:
    return Path("runs") / time.strftime("%Y%m%d-%H%M%S")


def final_table(summaries) -> str:
    from hrp_qp_control.experiments.closed_loop import failed_ticks_note

    lines = [
        f"{'run':<26} {'result':<10} {'sim s':>6} {'torque-lim':>10} {'chest err':>9} {'CoM xy':>8} {'max dFz':>8}"
    ]
    for s in summaries:
        result = "fell" if s["fell"] else ("completed" if s["completed"] else "stopped")
        if failed_ticks_note(s):
            result = f"QP {100 * s['qp_failed_share']:.1f}%"
        chest = s.get("chest_pitch_final_error_deg")
        com = s.get("com_xy_rms_m")
        gap = s.get("normal_force_discrepancy_max_N")
        lines.append(
            f"{s['name']:<26} {result:<10} {s['duration_s']:6.2f} {s['torque_limit_violations']:10d} "
            f"{'-' if chest is None else f'{chest:.2f} deg':>9} "
            f"{'-' if com is None else f'{1e3 * com:.1f} mm':>8} {'-' if gap is None else f'{gap:.0f} N':>8}"
        )
    return "\n".join(lines)


def run(args) -> int:
    from functools import partial

    from hrp_qp_control.controller.config import ControllerConfig
    from hrp_qp_control.params.errors import ConfigError
    from hrp_qp_control.experiments.report import figures, renders, report_md
    from hrp_qp_control.experiments.report.runs import (
        MASS_ERROR,
        SEED,
        TORQUE_SCALE,
        LocalExecutor,
        execute,
        paper_runs,
        robot_identity,
    )
    from hrp_qp_control.experiments.setups import SETUPS

    robot = getattr(args, "robot", None)
    try:
        identity = robot_identity(robot)
    except ConfigError as e:
        print(f"hrpqp {args.command}: {e}", file=sys.stderr)
        return 2
    margin = None
    if args.margin:
        try:
            margin = json.loads(Path(args.margin).read_text())
            margin["limit_interval"]  # noqa: B018 - the key the claim reads
        except (OSError, ValueError, KeyError, TypeError) as e:
            print(
                f"hrpqp reproduce: --margin {args.margin}: not a margin JSON ({type(e).__name__}: {e})", file=sys.stderr
            )
            return 2
    out = Path(args.out) if args.out else default_out_dir()
    out.mkdir(parents=True, exist_ok=True)
    specs = paper_runs(
        quick=args.quick, duration=args.duration, robot=robot, setup=args.setup, anti_windup=args.anti_windup
    )
    executor = LocalExecutor(args.jobs)
    progress = "bar" if executor.jobs == 1 and sys.stderr.isatty() else "lines"
    print(
        f"hrpqp reproduce: {len(specs)} runs, set-up {args.setup} ({SETUPS[args.setup].summary}), on "
        f"{min(executor.jobs, len(specs))} worker(s) into {out}",
        file=sys.stderr,
    )

    def done(r):
        s = r.summary
        print(
            f"{r.spec.name:<28} {'FELL' if s['fell'] else 'done'} at {s['duration_s']:.2f} s ({r.wall_s:.0f} s wall)",
            file=sys.stderr,
        )

    try:
        results = executor.map(
            partial(execute, out_dir=str(out), record=True, progress=progress), specs, on_result=done
        )
    except RuntimeError as e:  # a run's process failed; its traceback is on stderr above
        print(f"hrpqp reproduce: {e}", file=sys.stderr)
        return 1
    for r in results:
        r.summary["mcap"] = {"file": Path(r.mcap).name, "messages": r.mcap_counts}
    summaries = [r.summary for r in results]
    figures.paper_figures(results, out)
    _, render_note = renders.robot_snapshots(results, out)
    if render_note:
        print(f"hrpqp reproduce: {render_note}", file=sys.stderr)
    settings = {
        "quick": bool(args.quick),
        "duration": args.duration,
        "torque_scale": TORQUE_SCALE,
        "mass_error": MASS_ERROR,
        "seed": SEED,
        "robot": identity,
        "setup": args.setup,
        "setup_summary": SETUPS[args.setup].summary,
        "renders": render_note or "rendered",
        "margin_file": args.margin,
        "anti_windup": args.anti_windup or ControllerConfig.load("controller.yaml").integral.anti_windup,
        "qp_solver": ControllerConfig.load("controller.yaml").qp.solver,
    }
    body = {"settings": settings, "runs": summaries}
    if margin is not None:
        body["margin"] = {
            k: margin[k]
            for k in ("setups", "modes", "anti_windups", "grid", "seeds", "limit_interval", "predicted_lambda_limit")
        }
    (out / "summary.json").write_text(json.dumps(with_provenance(body), indent=2) + "\n")
    report = report_md.write_report(out, quick=args.quick)
    print(final_table(summaries))
    print(f"report: {report}")
    return 0
