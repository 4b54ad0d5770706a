"""The stability margin in lambda: lifting_feet over a grid of integral gains, per mode and set-up.

The paper picks each integral term's lambda at its stability limit: 30, "the largest value
empirically found for which the closed-loop was stable", for the decoupled term, 200 for the
passivity-based one. Here every (set-up, mode, lambda, mass seed) is one run of the sweep's
machinery (`runs.sweep_outcome`, any executor), a success by the sweep's criterion (completed, no
fall, no torque beyond the limits). A mode's largest stable lambda is the largest grid value up
to which every run at every lambda succeeded (null if the smallest already fails): a margin, so a
success above a failing lambda does not extend it. At each mode's own largest stable lambda the
seeds' mean tracking errors and normal-force gap are the paper's comparison.
"""

from __future__ import annotations

import numpy as np

from .runs import SWEEP_KEYS, SWEEP_SCENARIO, RunSpec, robot_identity, sweep_outcome

COMPARISON_KEYS = ("com_xy_rms_m", "right_hand_final_error_m", "left_foot_rms_m")
MARGIN_KEYS = (*SWEEP_KEYS, *COMPARISON_KEYS, "normal_force_gap_mean_N", "windup_ticks")


def margin_runs(
    setups, modes, lambdas, seeds: int, duration: float | None = None, robot: str | None = None
) -> list[RunSpec]:
    return [
        RunSpec(SWEEP_SCENARIO, m, seed=s, duration=duration, setup=u, integral_lambda=float(lam), robot=robot)
        for u in setups
        for m in modes
        for lam in lambdas
        for s in range(seeds)
    ]


def margin_outcome(spec: RunSpec) -> dict:
    """One margin run: the sweep's outcome with the comparison's metrics, its set-up and lambda."""
    out = sweep_outcome(spec, MARGIN_KEYS)
    out.update(setup=spec.setup, integral_lambda=spec.integral_lambda)
    return out


def run_margin(specs, executor, on_result=None) -> dict:
    return margin_result(specs, executor.map(margin_outcome, specs, on_result=on_result))


def _key(lam: float) -> str:
    return f"{lam:g}"


def largest_stable(rates: dict) -> float | None:
    """{lambda key: success rate} -> the largest lambda below which (inclusive) every rate is 1."""
    best = None
    for k in sorted(rates, key=float):
        if rates[k] < 1.0:
            break
        best = float(k)
    return best


def _mean(values):
    vals = [v for v in values if v is not None]
    return float(np.mean(vals)) if vals else None


def margin_result(specs, outcomes) -> dict:
    meta = {
        "torque_scale": specs[0].torque_scale,
        "mass_error": specs[0].mass_error,
        "duration": specs[0].duration,
        "robot": robot_identity(specs[0].robot),
    }
    return _assemble(
        list(dict.fromkeys(s.setup for s in specs)),
        list(dict.fromkeys(s.mode for s in specs)),
        sorted({s.integral_lambda for s in specs}),
        sorted({s.seed for s in specs}),
        meta,
        outcomes,
    )


def combine(margins: list[dict]) -> dict:
    """One result from several (e.g. one margin run per set-up), recomputed from their runs."""

    def union(key):
        return list(dict.fromkeys(v for m in margins for v in m[key]))

    meta = {k: margins[0].get(k) for k in ("torque_scale", "mass_error", "duration", "robot")}
    for m in margins[1:]:
        if any(m.get(k) != v for k, v in meta.items()):
            raise ValueError(
                f"margins of different settings cannot be combined: {meta} vs { {k: m.get(k) for k in meta} }"
            )
    return _assemble(
        union("setups"),
        union("modes"),
        sorted(union("lambdas")),
        sorted(union("seeds")),
        meta,
        [r for m in margins for r in m["runs"]],
    )


def _assemble(setups, modes, lambdas, seeds, meta, outcomes) -> dict:
    runs = sorted(
        outcomes, key=lambda r: (setups.index(r["setup"]), modes.index(r["mode"]), r["integral_lambda"], r["seed"])
    )
    rate, largest, at_largest = {}, {}, {}
    for u in setups:
        rate[u], largest[u], at_largest[u] = {}, {}, {}
        for m in modes:
            sel = {
                _key(lam): [r for r in runs if r["setup"] == u and r["mode"] == m and r["integral_lambda"] == lam]
                for lam in lambdas
            }
            rate[u][m] = {k: float(np.mean([r["success"] for r in v])) if v else None for k, v in sel.items()}
            lam = largest[u][m] = largest_stable({k: v for k, v in rate[u][m].items() if v is not None})
            if lam is None:
                at_largest[u][m] = None
                continue
            chosen = sel[_key(lam)]
            at_largest[u][m] = {
                "lambda": lam,
                "runs": len(chosen),
                **{k: _mean(r[k] for r in chosen) for k in COMPARISON_KEYS},
                "normal_force_gap_mean_left_N": _mean((r["normal_force_gap_mean_N"] or {}).get("left") for r in chosen),
                "normal_force_discrepancy_max_N": _mean(r["normal_force_discrepancy_max_N"] for r in chosen),
            }
    return {
        "scenario": SWEEP_SCENARIO,
        "setups": setups,
        "modes": modes,
        "lambdas": lambdas,
        "seeds": seeds,
        **meta,
        "largest_stable_lambda": largest,
        "success_rate": rate,
        "at_largest_stable_lambda": at_largest,
        "runs": runs,
    }


def margin_table(margin: dict) -> str:
    """Markdown: largest stable lambda per set-up (rows) and mode (columns), with seeds and runs."""
    n_seeds = len(margin["seeds"])
    head = "| set-up | " + " | ".join(f"{m}: largest stable lambda" for m in margin["modes"]) + " | seeds | runs |"
    rows = [head, "|---|" + "---|" * (len(margin["modes"]) + 2)]
    for u in margin["setups"]:
        cells = []
        for m in margin["modes"]:
            lam = margin["largest_stable_lambda"][u][m]
            cells.append(f"< {margin['lambdas'][0]:g} (none stable)" if lam is None else f"{lam:g}")
        n = sum(r["setup"] == u for r in margin["runs"])
        rows.append(f"| {u} | " + " | ".join(cells) + f" | {n_seeds} | {n} |")
    return "\n".join(rows)


def comparison_table(margin: dict) -> str:
    """Markdown: lifting feet at each mode's own largest stable lambda (means over the seeds)."""

    def mm(v):
        return "-" if v is None else f"{1e3 * v:.1f} mm"

    def n(v):
        return "-" if v is None else f"{v:.0f} N"

    rows = [
        "| set-up | mode | lambda | CoM xy RMS | right hand final error | left foot RMS | "
        "mean / max normal-force gap, left sole |",
        "|---|---|---|---|---|---|---|",
    ]
    for u in margin["setups"]:
        for m in margin["modes"]:
            a = margin["at_largest_stable_lambda"][u][m]
            if a is None:
                rows.append(f"| {u} | {m} | none stable | - | - | - | - |")
                continue
            rows.append(
                f"| {u} | {m} | {a['lambda']:g} | {mm(a['com_xy_rms_m'])} | {mm(a['right_hand_final_error_m'])} | "
                f"{mm(a['left_foot_rms_m'])} | {n(a['normal_force_gap_mean_left_N'])} / "
                f"{n(a['normal_force_discrepancy_max_N'])} |"
            )
    return "\n".join(rows)


def rate_table(margin: dict) -> str:
    """Markdown: success rate per lambda (columns), one row per set-up and mode."""
    lams = margin["lambdas"]
    rows = ["| set-up | mode | " + " | ".join(f"{lam:g}" for lam in lams) + " |", "|---|---|" + "---|" * len(lams)]
    for u in margin["setups"]:
        for m in margin["modes"]:
            r = margin["success_rate"][u][m]
            rows.append(
                f"| {u} | {m} | "
                + " | ".join("-" if r[_key(lam)] is None else f"{100 * r[_key(lam)]:.0f}%" for lam in lams)
                + " |"
            )
    return "\n".join(rows)


def margin_verdict(margin: dict, setup: str) -> tuple[str, str]:
    """The paper's claim 'the decoupled term's largest stable lambda is well below the passivity
    term's' (30 against 200: a factor 6.7) on one set-up: (our numbers, verdict). 'Well below' is
    read as at most half; the verdict says which way the numbers fall."""
    lam = margin["largest_stable_lambda"].get(setup, {})
    dec, pas = lam.get("decoupled"), lam.get("passivity")
    top, bottom = max(margin["lambdas"]), min(margin["lambdas"])

    def show(v):
        return f"< {bottom:g}" if v is None else (f">= {v:g}" if v == top else f"{v:g}")

    ours = f"decoupled {show(dec)}, passivity {show(pas)} ({setup}, {len(margin['seeds'])} seeds)"
    if pas is None:
        return ours, "not shown: passivity has no stable lambda on the grid"
    if dec is None or dec <= 0.5 * pas:
        return ours, "holds"
    if dec == top and pas == top:
        return ours, "not shown: both stable over the whole grid"
    return ours, "does not hold" if dec >= pas else "partly holds: below, but not by half"


def figure(margin: dict, path):
    """Success rate against lambda, one curve per mode and set-up."""
    from .figures import COLORS, LABELS, _save, plt

    styles = ["-", "--", ":", "-."]
    markers = ["o", "s", "^", "d"]
    fig, ax = plt.subplots(figsize=(7, 4))
    lams = margin["lambdas"]
    for i, u in enumerate(margin["setups"]):
        for m in margin["modes"]:
            r = margin["success_rate"][u][m]
            ax.plot(
                lams,
                [np.nan if r[_key(lam)] is None else 100 * r[_key(lam)] for lam in lams],
                linestyle=styles[i % 4],
                marker=markers[i % 4],
                color=COLORS.get(m),
                label=f"{LABELS.get(m, m)}, {u}",
            )
    ax.set_xscale("log")
    ax.set_xticks(lams, [f"{lam:g}" for lam in lams])
    ax.minorticks_off()
    ax.set_ylim(-5, 105)
    ax.set_xlabel("lambda [1/s]")
    ax.set_ylabel("success [%]")
    ax.set_title(f"{margin['scenario']}: success over {len(margin['seeds'])} mass seeds", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    return _save(fig, path)
