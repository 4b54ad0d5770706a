"""report.md: the runs' metrics, the paper's claims beside them with a verdict computed from the
numbers, the reasons our set-up differs from the paper's, and the sweep's table when there is one.

Verdicts are computed, never written by hand: each claim names the metrics it reads and the
thresholds below (fixed before looking at any result; runs are never tuned until they agree).
"""

from __future__ import annotations

import json
from pathlib import Path

from .estimation_table import estimation_section

# "Zero" steady-state chest error: the mean |desired - actual| pitch over the last 0.5 s of the
# 5 s hold at 60 deg, below this (the paper's Fig. 3 curves reach the set point to the eye).
ZERO_ERROR_DEG = 0.5
# A steady-state error worth the name: at least this, and at least STEADY_RATIO times the
# integral controllers' error with the same gains.
STEADY_ERROR_DEG = 1.0
STEADY_RATIO = 2.0
# The paper reports ~500 N between the QP's and the measured left normal force for the decoupled
# controller only, during the CoM transfer onto the left foot (Fig. 9); we call it reproduced from
# half of that, and STEADY_RATIO times the others', read as the peak of the gap's 0.5 s moving
# average in that phase (a sustained gap, not one tick's impact).
DISCREPANCY_N = 250.0
TRANSFER_PHASE, TRANSFER_SOLE = "com_over_left", "left"

MODES = ("none", "decoupled", "passivity")

COLUMNS = [
    ("run", lambda s: s["name"]),
    ("completed", lambda s: "yes" if s["completed"] else "no"),
    ("fell", lambda s: "yes" if s["fell"] else "no"),
    ("sim [s]", lambda s: f"{s['duration_s']:.2f}"),
    ("torque-limit ticks", lambda s: str(s["torque_limit_violations"])),
    ("QP failures", lambda s: str(s["qp_failures"])),
    ("chest err [deg]", lambda s: _num(s.get("chest_pitch_final_error_deg"), "{:.2f}")),
    ("chest max [deg]", lambda s: _num(s.get("chest_pitch_max_deg"), "{:.1f}")),
    ("CoM xy RMS [mm]", lambda s: _num(s.get("com_xy_rms_m"), "{:.1f}", 1e3)),
    ("R hand final [mm]", lambda s: _num(s.get("right_hand_final_error_m"), "{:.1f}", 1e3)),
    ("L foot RMS [mm]", lambda s: _num(s.get("left_foot_rms_m"), "{:.1f}", 1e3)),
    ("max ΔFz [N]", lambda s: _num(s.get("normal_force_discrepancy_max_N"), "{:.0f}")),
    ("mean ΔFz left, whole run [N]", lambda s: _num((s.get("normal_force_gap_mean_N") or {}).get("left"), "{:.0f}")),
    ("ΔFz left, CoM over left, 0.5 s peak [N]", lambda s: _num(_transfer(s).get("peak_avg_N"), "{:.0f}")),
    ("anti-windup active [%]", lambda s: _num(s.get("windup_fraction"), "{:.2f}", 100.0)),
]


def _transfer(s: dict) -> dict:
    """The run's normal-force gap on the left sole while the CoM moves over the left foot (Fig. 9)."""
    return ((s.get("normal_force_gap_by_phase") or {}).get(TRANSFER_PHASE) or {}).get(TRANSFER_SOLE) or {}


def _num(value, fmt, scale=1.0) -> str:
    return "-" if value is None else fmt.format(value * scale)


def runs_table(summaries: list[dict]) -> str:
    head = "| " + " | ".join(c for c, _ in COLUMNS) + " |"
    rule = "|" + "|".join("---" for _ in COLUMNS) + "|"
    rows = ["| " + " | ".join(f(s) for _, f in COLUMNS) + " |" for s in summaries]
    return "\n".join([head, rule, *rows])


def _find(summaries, scenario, mode, gains=None):
    for s in summaries:
        if s.get("scenario") == scenario and s.get("mode") == mode and (gains is None or s.get("gain_set") == gains):
            return s
    return None


def _verdict(n_ok: int, n: int) -> str:
    if n == 0:
        return "not run"
    return "holds" if n_ok == n else ("partly holds" if n_ok else "does not hold")


MARGIN_CLAIM = (
    "Stability margin: the decoupled term's stability limit is well below the passivity term's "
    "(paper: 30 vs 200, each the largest found stable; we require the decoupled limit interval's upper "
    "end at most half the passivity's lower end), lifting feet over mass seeds, the paper's controller "
    "(no anti-windup) when the margin has it (`hrpqp margin`)"
)


def margin_claim(margin: dict | None, setup: str) -> tuple[str, str, str]:
    from .margin import margin_verdict, show_interval

    if margin is None:
        return MARGIN_CLAIM, "-", "not run: `hrpqp margin --json FILE`, then `hrpqp reproduce --margin FILE`"
    if "limit_interval" not in margin:  # a summary written before saturated runs stopped counting as stable
        return MARGIN_CLAIM, "-", "not read: its margin file predates limit intervals (saturated runs counted stable)"
    if setup not in margin["limit_interval"]:
        return MARGIN_CLAIM, "-", f"not run for set-up {setup} (the margin file has {', '.join(margin['setups'])})"
    windup = "none" if "none" in margin["anti_windups"] else margin["anti_windups"][0]
    ours, verdict = margin_verdict(margin, setup, windup)
    others = [
        f"{u}: "
        + ", ".join(
            f"{m} {show_interval(by_windup[windup][0], by_windup[windup][1], margin['grid'])}"
            for m, by_windup in margin["limit_interval"][u].items()
            if m in ("decoupled", "passivity") and windup in by_windup
        )
        for u in margin["setups"]
        if u != setup
    ]
    return MARGIN_CLAIM, ours + ("; other set-ups: " + "; ".join(others) if others else ""), verdict


def claims(summaries: list[dict], margin: dict | None = None, setup: str = "current") -> list[tuple[str, str, str]]:
    """(paper's claim, our numbers, verdict) for each claim of section IV; the margin claim from an
    `hrpqp margin` result (`margin`, for `setup`) when given."""
    out = []

    # IV-B: inverse dynamics keeps a steady-state chest error; higher gains reduce it.
    checks, found = [], []
    for g in ("a", "b"):
        none = _find(summaries, "bowing", "none", g)
        others = [_find(summaries, "bowing", m, g) for m in ("decoupled", "passivity")]
        if none is None or None in others or none.get("chest_pitch_final_error_deg") is None:
            continue
        e = none["chest_pitch_final_error_deg"]
        e_int = max(o.get("chest_pitch_final_error_deg") or 0.0 for o in others)
        checks.append(none["completed"] and e >= STEADY_ERROR_DEG and e >= STEADY_RATIO * e_int)
        found.append(f"gains {g}: ID {e:.2f} deg vs integral <= {e_int:.2f} deg")
    out.append(
        (
            "Bowing: inverse dynamics keeps a steady-state chest pitch error (Fig. 3)",
            "; ".join(found) or "-",
            _verdict(sum(checks), len(checks)),
        )
    )

    none_a, none_b = _find(summaries, "bowing", "none", "a"), _find(summaries, "bowing", "none", "b")
    if (
        none_a
        and none_b
        and none_a.get("chest_pitch_final_error_deg") is not None
        and none_b.get("chest_pitch_final_error_deg") is not None
    ):
        ea, eb = none_a["chest_pitch_final_error_deg"], none_b["chest_pitch_final_error_deg"]
        out.append(
            (
                "Bowing: with inverse dynamics, higher chest gains (set b) shrink that error",
                f"ID gains a {ea:.2f} deg, gains b {eb:.2f} deg",
                _verdict(int(eb < ea), 1),
            )
        )
    else:
        out.append(("Bowing: with inverse dynamics, higher chest gains (set b) shrink that error", "-", "not run"))

    checks, found = [], []
    for g in ("a", "b"):
        for m in ("decoupled", "passivity"):
            s = _find(summaries, "bowing", m, g)
            if s is None or s.get("chest_pitch_final_error_deg") is None:
                continue
            e = s["chest_pitch_final_error_deg"]
            checks.append(s["completed"] and e < ZERO_ERROR_DEG)
            found.append(f"{m} {g}: {e:.2f} deg{'' if s['completed'] else ' (not completed)'}")
    out.append(
        (
            f"Bowing: decoupled and passivity reach zero steady-state chest error (< {ZERO_ERROR_DEG} deg)",
            "; ".join(found) or "-",
            _verdict(sum(checks), len(checks)),
        )
    )

    # IV-C: decoupled breaks the contact model (~500 N discrepancy in the CoM transfer onto the left
    # foot, Fig. 9) and falls.
    dec = _find(summaries, "lifting_feet", "decoupled")
    if dec is not None:
        others = [s for s in (_find(summaries, "lifting_feet", m) for m in ("none", "passivity")) if s]

        def gap(s):
            return _transfer(s).get("peak_avg_N") or 0.0

        def show(s):
            g = _transfer(s)
            if not g:
                return f"{s['mode']}: never in {TRANSFER_PHASE}"
            return (
                f"{s['mode']}: {g['peak_avg_N']:.0f} N (mean {g['mean_N']:.0f}, p99 {g['p99_N']:.0f}; QP "
                f"{g['expected_mean_N']:.0f} N, measured {g['measured_mean_N']:.0f} N)"
            )

        fell = dec["fell"]
        big = gap(dec) >= DISCREPANCY_N and all(gap(dec) >= STEADY_RATIO * gap(o) for o in others)
        text = (
            f"decoupled {'fell' if fell else 'did not fall'} at {dec['duration_s']:.2f} s "
            f"({dec.get('scenario_phase')}). Left sole gap in {TRANSFER_PHASE}, 0.5 s peak: "
            + "; ".join(show(s) for s in (dec, *others))
        )
        out.append(
            (
                "Lifting feet: the decoupled controller breaks the contact model (~500 N calculated-vs-"
                f"measured normal force on the left sole while the CoM moves onto it, Fig. 9; we require a "
                f"0.5 s peak >= {DISCREPANCY_N:.0f} N and {STEADY_RATIO:g}x the others') and falls",
                text,
                _verdict(int(fell) + int(big), 2),
            )
        )
    else:
        out.append(("Lifting feet: the decoupled controller breaks the contact model and falls", "-", "not run"))

    pas = _find(summaries, "lifting_feet", "passivity")
    if pas is not None:
        ok = pas["completed"] and not pas["fell"] and pas["torque_limit_violations"] == 0
        out.append(
            (
                "Lifting feet: the passivity-based controller completes the motion, no fall, within torque limits",
                f"completed {'yes' if pas['completed'] else 'no'}, fell {'yes' if pas['fell'] else 'no'}, "
                f"torque-limit ticks {pas['torque_limit_violations']}",
                _verdict(int(ok), 1),
            )
        )
    else:
        out.append(
            ("Lifting feet: the passivity-based controller completes the motion within torque limits", "-", "not run")
        )

    none = _find(summaries, "lifting_feet", "none")
    if (
        none is not None
        and pas is not None
        and none.get("com_xy_rms_m") is not None
        and pas.get("com_xy_rms_m") is not None
    ):
        ok = not none["fell"] and none["com_xy_rms_m"] > pas["com_xy_rms_m"]
        out.append(
            (
                "Lifting feet: inverse dynamics tracks worse than passivity but does not fall",
                f"CoM xy RMS ID {1e3 * none['com_xy_rms_m']:.1f} mm vs passivity {1e3 * pas['com_xy_rms_m']:.1f} mm; "
                f"ID fell {'yes' if none['fell'] else 'no'}",
                _verdict(int(ok), 1),
            )
        )
    else:
        out.append(("Lifting feet: inverse dynamics tracks worse than passivity but does not fall", "-", "not run"))

    decoupled = [s for s in summaries if s.get("mode") == "decoupled"]
    over = [s for s in decoupled if s["torque_limit_violations"] > 0]
    out.append(
        (
            "Decoupled: the torque it adds outside the QP can exceed the torque limits",
            ", ".join(f"{s['name']}: {s['torque_limit_violations']} ticks" for s in decoupled) or "-",
            "not run" if not decoupled else ("holds" if over else "not observed"),
        )
    )
    out.append(margin_claim(margin, setup))
    return out


def claims_table(summaries, margin: dict | None = None, setup: str = "current") -> str:
    rows = ["| paper's claim | our numbers | verdict |", "|---|---|---|"]
    rows += [f"| {c} | {n} | **{v}** |" for c, n, v in claims(summaries, margin, setup)]
    return "\n".join(rows)


def sweep_table(sweep: dict) -> str:
    scales = sweep["torque_scales"]
    head = "| mode | " + " | ".join(f"torque scale {s:g}" for s in scales) + " | all |"
    rule = "|---|" + "---|" * (len(scales) + 1)
    rows = []
    for mode in sweep["modes"]:
        runs = [r for r in sweep["runs"] if r["mode"] == mode]
        cells = []
        for s in scales:
            sel = [r for r in runs if r["torque_scale"] == s]
            cells.append(
                f"{sum(r['success'] for r in sel)}/{len(sel)} ({100 * sweep['success_rate'][mode][f'{s:g}']:.0f}%)"
            )
        cells.append(f"{sum(r['success'] for r in runs)}/{len(runs)} ({100 * sweep['success_rate'][mode]['all']:.0f}%)")
        rows.append(f"| {mode} | " + " | ".join(cells) + " |")
    return "\n".join([head, rule, *rows])


def failure_reason(run: dict) -> str:
    """Why a sweep run is not a success, first reason first."""
    if run["fell"]:
        return f"fell in {run['scenario_phase']}"
    if run["torque_limit_violations"]:
        return "exceeded the torque limits"
    return f"not completed by {run['duration_s']:g} s (in {run['scenario_phase']})"


def sweep_failures(sweep: dict) -> list[str]:
    lines = []
    for mode in sweep["modes"]:
        reasons: dict[str, int] = {}
        for r in sweep["runs"]:
            if r["mode"] == mode and not r["success"]:
                reasons[failure_reason(r)] = reasons.get(failure_reason(r), 0) + 1
        if reasons:
            lines.append(
                f"- {mode}: " + "; ".join(f"{n} {why}" for why, n in sorted(reasons.items(), key=lambda x: -x[1]))
            )
    return lines


def sweep_windup(sweep: dict) -> str:
    """How much of the runs the anti-windup acted on (a run beyond 1 % did not test its gain)."""
    lines = []
    for mode in sweep["modes"]:
        runs = [r for r in sweep["runs"] if r["mode"] == mode and r.get("windup_fraction") is not None]
        if mode == "none" or not runs:
            continue
        worst = max(r["windup_fraction"] for r in runs)
        over = sum(r["windup_fraction"] > 0.01 for r in runs)
        lines.append(f"{mode}: at most {100 * worst:.2f} % of ticks, {over} of {len(runs)} runs beyond 1 %")
    return ("Anti-windup active: " + "; ".join(lines) + ".") if lines else ""


def sweep_section(sweep: dict) -> str:
    seeds = sweep["seeds"]
    return "\n".join(
        [
            "## Robustness sweep (beyond the paper)",
            "",
            robot_line(sweep.get("robot")),
            "",
            f"`{sweep['scenario']}` over {len(seeds)} mass-perturbation seeds ({seeds[0]}..{seeds[-1]}, "
            f"+-{100 * sweep['mass_error']:g} % link masses) x simulated torque scales "
            f"{', '.join(f'{s:g}' for s in sweep['torque_scales'])}"
            + (f", runs capped at {sweep['duration']:g} s simulated" if sweep.get("duration") else "")
            + ". Success = the scenario completed within the run (its nominal length plus 1 s; a phase waits "
            "for the foot's touch-down, or for the CoM over the support before a lift), no fall, no tick "
            "with a commanded torque beyond the limits.",
            "",
            sweep_table(sweep),
            "",
            *([sweep_windup(sweep), ""] if sweep_windup(sweep) else []),
            *(["Failed runs:", "", *sweep_failures(sweep), ""] if sweep_failures(sweep) else []),
            *[f"![sweep {m}](sweep_success_{m}.png)" for m in sweep["modes"]],
            "",
        ]
    )


HRP5P_LIKE_MODEL = """- **Robot model.** The real HRP-5P model is not public. Ours is an HRP-5P-like MJCF with the
  public joint naming, total mass (104.835 kg) and height, public torque limits and armatures,
  but approximate link geometry, masses and inertias, and plausible (not the real) gear ratios."""


def robot_line(robot: dict | None) -> str:
    """Which robot ran (name, file, joints, mass), as every report says it."""
    if not robot:
        return "Robot: not recorded (a summary written before runs named their robot)."
    return (
        f"Robot: {robot['name']} ({robot['file']}; model {Path(robot['model']).name}, {robot['joints']} "
        f"joints, {robot['mass_kg']:g} kg)."
    )


def robot_difference(robot: dict | None) -> str:
    if robot and robot.get("name") != "hrp5p_like":
        return (
            f"- **Robot.** The paper's robot is HRP-5P; these runs used {robot['name']} ({robot['joints']} "
            f"joints, {robot['mass_kg']:g} kg), with the paper's gains and scenario amounts unchanged."
        )
    return HRP5P_LIKE_MODEL


DIFFERENCES = """## Why our results may differ from the paper's

{robot}
- **Scenario targets.** The paper's Table V (the lifting-feet final values) is not in our copy of
  the paper: hand, CoM and foot targets, move durations and phase lengths are our choices (see
  `config/scenarios/lifting_feet.yaml`). Both scenarios start in the half-sitting keyframe
  instead of from all joints at 0 deg.
- **Contact.** Set-up `current`: MuJoCo's soft contact (one contact per sole corner, Table II's
  stiffness asked but 50-90x stiffer as measured, damping raised to critical, a single friction
  coefficient 0.4). Set-ups `table2`, `table2_fd`: Table II's spring-damper and stick-slip friction
  (0.4 / 0.3, 1 mm/s) per sole vertex, applied by us at a 0.5 ms physics step, in place of the
  Simscape Contact Forces Library's penalty spheres (its exact friction curve is our guess).
- **Velocity.** `current` and `table2` give the controller the simulator's exact velocity;
  `table2_fd` differences the measured configuration, as the paper does.
- **Actuators and solver.** Table I friction as implicit velocity-dependent damping in MuJoCo's
  discrete integrator at a fixed 1 ms step, versus Simscape with ode15s (variable step). The
  QP is solved by {solver} (`qp.solver`); the paper's solver is quadprog (`qp.solver: quadprog`
  runs ours with it).
- **Mass errors.** +-10 % per link with our random generator and seed: not the paper's draw.
- **Integral term details.** The paper has no anti-windup; ours (`integral.anti_windup`, the runs'
  share of ticks with it active is in the table) and the reset of the integral state on contact
  switches are our design choices (see `config/controller.yaml`).

- **Sensitivity.** Every run is bit-for-bit reproducible (a fresh process with a fixed
  environment and an aligned heap, see `determinism.py`). The peak metric max ΔFz comes from
  single ticks at foot touch-downs (impacts) and moves by hundreds of newtons with any change in
  the last bits (another machine's libm, another mass seed); the discrete outcomes (completed,
  fell, torque limits), the RMS tracking errors and the mean ΔFz move far less.

None of the runs above was tuned to agree with the paper: parameters are the paper's where it
gives them and fixed choices otherwise.
"""


def write_report(out_dir, quick: bool = False) -> Path:
    """report.md from `summary.json` (and `sweep.json` when present) in out_dir."""
    out_dir = Path(out_dir)
    summary = json.loads((out_dir / "summary.json").read_text())
    runs = summary["runs"]
    settings = summary["settings"]
    figures = sorted(p.name for p in out_dir.glob("fig*.png"))
    setup = settings.get("setup", "current")
    parts = [
        "# Reproduction of Cisneros et al., IROS 2018, section IV",
        "",
        robot_line(settings.get("robot")),
        "",
        f"Set-up **{setup}**: {settings.get('setup_summary', 'MuJoCo soft contact, 1 ms physics step, exact velocity')}. "
        f"Disturbances (every run): simulated torque scale {settings['torque_scale']:g}, Table I joint "
        f"friction, controller model with +-{100 * settings['mass_error']:g} % link masses (seed "
        f"{settings['seed']}); lockstep, controller 5 ms."
        + (" Quick variant: lifting_feet only." if quick or settings.get("quick") else "")
        + (f" Runs capped at {settings['duration']:g} s simulated." if settings.get("duration") else ""),
        "",
        "## Runs",
        "",
        runs_table(runs),
        "",
        "chest err: mean |desired - actual| chest pitch over the last 0.5 s of the 60 deg hold. "
        "CoM xy RMS: whole run. L foot RMS: while the left sole is released. ΔFz: the absolute "
        "difference between the QP-expected and the measured sole normal force; max ΔFz: over both "
        "soles after the first phase (contact switches and impacts included); mean ΔFz left, whole "
        "run: the left sole's mean over the run (air and standing phases included); ΔFz left, CoM over "
        "left: the peak of its 0.5 s moving average while the CoM moves over the left foot, the "
        "quantity of the paper's Fig. 9. anti-windup active: the share of ticks the clamp acted on "
        "L s (the paper has none).",
        "",
        *estimation_section(runs),
        "## The paper's claims",
        "",
        claims_table(runs, summary.get("margin"), setup),
        "",
        "## Figures",
        "",
        *[f"![{name}]({name})" for name in figures],
        *([f"{settings['renders']}."] if settings.get("renders", "rendered") != "rendered" else []),
        "",
        "Every run also has an MCAP file (`<run>.mcap`) with the topics the nodes would publish "
        "(open it in Foxglove or PlotJuggler, or `ros2 bag play <run>.mcap`).",
        "",
    ]
    sweep_path = out_dir / "sweep.json"
    if sweep_path.exists():
        parts.append(sweep_section(json.loads(sweep_path.read_text())))
    # a summary without the key predates qp.solver: proxsuite was the only backend
    solver = settings.get("qp_solver", "proxsuite")
    parts.append(DIFFERENCES.format(robot=robot_difference(settings.get("robot")), solver=solver))
    path = out_dir / "report.md"
    path.write_text("\n".join(parts))
    return path


def write_sweep_md(out_dir, sweep: dict) -> Path:
    path = Path(out_dir) / "sweep.md"
    path.write_text("# " + sweep_section(sweep).lstrip("# "))
    return path
