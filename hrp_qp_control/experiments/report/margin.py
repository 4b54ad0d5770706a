"""The stability margin in lambda: lifting_feet over integral gains, per set-up, mode and anti-windup.

The paper picks each integral term's lambda at its stability limit: 30, "the largest value
empirically found for which the closed-loop was stable", for the decoupled term, 200 for the
passivity-based one. Here every (set-up, mode, anti-windup, lambda, mass seed) is one run of the
sweep's machinery (`runs.execute`, any executor) and has one outcome:
  success    completed, no fall, no torque beyond the limits, and the anti-windup active on at
             most SATURATED_FRACTION of the ticks;
  saturated  the same but for the anti-windup, active on more ticks: the integral action is the
             clamp's, not the gain's, so the gain was not tested;
  failed     a fall, a torque-limit tick or a scenario not completed.
A mode's `limit_interval` is [lo, hi): lo the largest lambda up to which every run at every lambda
succeeded, hi the smallest lambda with a run that did not (saturated or failed). lo is None when
the smallest lambda already fails, hi None when every lambda succeeds.

`--refine` searches instead of running the whole grid: per set-up, mode and anti-windup it walks
up the grid and stops at the first lambda that does not succeed (the runs above cannot change the
interval), then bisects [lo, hi) on the same seeds until hi - lo <= REFINE_TOLERANCE lo; if the
grid's smallest lambda fails it halves below it (at most WALK_DOWN times). At a lambda that
fails, seeds not started before the first failure are not run.

Runs that differ only in their anti-windup and never had |(L s)_j| beyond the bound (their
over_bound_ticks is 0) are the same run, bit for bit: one is run, the others share its outcome
(marked `same_as`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .runs import SWEEP_KEYS, SWEEP_SCENARIO, RunSpec, execute, outcome, robot_identity, rounded

SATURATED_FRACTION = 0.01
REFINE_TOLERANCE = 0.10
WALK_DOWN = 3
# margin mode -> (integral mode, aware): the two terms as the paper has them (controller.yaml's
# awareness) and crossed, to tell whether the margin comes from the QP knowing L s or from K = lambda M
VARIANTS = {
    "decoupled": ("decoupled", None),
    "passivity": ("passivity", None),
    "decoupled_aware": ("decoupled", True),
    "passivity_unaware": ("passivity", False),
}
# The paper's Fig. 9 quantity: the gap between the QP's and the measured normal force of the left
# sole while the CoM moves over the left foot.
TRANSFER_PHASE, TRANSFER_SOLE = "com_over_left", "left"
COMPARISON_KEYS = ("com_xy_rms_m", "right_hand_final_error_m", "left_foot_rms_m")
MARGIN_KEYS = (
    *SWEEP_KEYS,
    *COMPARISON_KEYS,
    "normal_force_gap_mean_N",
    "integral_torque_rms_Nm",
)
OUTCOMES = ("success", "saturated", "failed")


def margin_spec(setup, mode, lam, seed, anti_windup, duration=None, robot=None) -> RunSpec:
    integral_mode, aware = VARIANTS[mode]
    return RunSpec(
        SWEEP_SCENARIO,
        integral_mode,
        seed=seed,
        duration=duration,
        setup=setup,
        integral_lambda=float(lam),
        robot=robot,
        aware=aware,
        anti_windup=anti_windup,
    )


def variant(spec: RunSpec) -> str:
    return next(name for name, v in VARIANTS.items() if v == (spec.mode, spec.aware))


def classify(summary_outcome: dict) -> str:
    if not summary_outcome["success"]:
        return "failed"
    return "saturated" if (summary_outcome.get("windup_fraction") or 0.0) > SATURATED_FRACTION else "success"


def margin_outcome(spec: RunSpec) -> dict:
    """One margin run: the sweep's outcome with the comparison's metrics, the Fig. 9 gap, its set-up,
    mode, anti-windup, lambda and outcome."""
    summary = execute(spec, record=False, progress="lines").summary
    out = outcome(spec, summary, MARGIN_KEYS)
    phase = (summary.get("normal_force_gap_by_phase") or {}).get(TRANSFER_PHASE) or {}
    out.update(
        mode=variant(spec),
        integral_mode=spec.mode,
        setup=spec.setup,
        integral_lambda=spec.integral_lambda,
        anti_windup=summary["anti_windup"],
        transfer_gap=rounded(phase.get(TRANSFER_SOLE)),
    )
    out["outcome"] = classify(out)
    out["success"] = out["outcome"] == "success"
    return out


def _key(lam: float) -> str:
    return f"{lam:g}"


def _verdict(runs: list[dict], n_seeds: int) -> str | None:
    """A lambda's runs: 'fail' if one did not succeed, 'pass' if every seed did, else None."""
    if any(not r["success"] for r in runs):
        return "fail"
    return "pass" if len({r["seed"] for r in runs}) >= n_seeds else None


def interval(by_lambda: dict, n_seeds: int) -> tuple[float | None, float | None]:
    """{lambda: runs} -> (lo, hi): up the lambdas, the last that passed before the first that did not."""
    lo = None
    for lam in sorted(by_lambda):
        v = _verdict(by_lambda[lam], n_seeds)
        if v != "pass":
            return lo, (lam if v == "fail" else None)
        lo = lam
    return lo, None


@dataclass
class Search:
    """One (set-up, mode, anti-windup)'s runs and which lambda it needs next."""

    setup: str
    mode: str
    anti_windup: str
    grid: list
    seeds: list
    refine: bool
    results: dict = field(default_factory=dict)  # lambda -> {seed: outcome}
    started: set = field(default_factory=set)  # (lambda, seed)

    def record(self, lam: float, seed: int, out: dict) -> None:
        self.started.add((lam, seed))
        self.results.setdefault(lam, {})[seed] = out

    def wanted(self) -> list[float]:
        if not self.refine:
            return list(self.grid)
        runs = {lam: list(v.values()) for lam, v in self.results.items()}
        for lam in sorted(set(self.grid) | set(runs)):
            if _verdict(runs.get(lam, []), len(self.seeds)) is None:
                return [lam]  # the first lambda not decided yet
            if _verdict(runs[lam], len(self.seeds)) == "fail":
                break
        lo, hi = interval(runs, len(self.seeds))
        if hi is None:
            return []
        if lo is None:
            return [hi / 2] if hi / 2 >= min(self.grid) / 2**WALK_DOWN else []
        if hi - lo > REFINE_TOLERANCE * lo:
            return [float(f"{(lo + hi) / 2:.4g}")]
        return []

    def ready(self) -> list[tuple[float, int]]:
        return [(lam, s) for lam in self.wanted() for s in self.seeds if (lam, s) not in self.started]


def search(searches: list[Search], pool, spec_of, run=margin_outcome, on_result=None) -> list[dict]:
    """Every search's runs on `pool` (runs.LocalExecutor.pool or DaskExecutor.pool), each next run
    chosen from the results so far, one per search in turn while slots are free."""
    shared: dict = {}  # (set-up, mode, lambda, seed) -> an outcome that never reached the bound
    inflight: dict = {}  # future -> (search, lambda, seed, key)
    busy: set = set()
    while True:
        filled = True
        while filled:
            filled = False
            for srch in searches:
                for lam, seed in srch.ready():
                    key = (srch.setup, srch.mode, lam, seed)
                    if key in shared:
                        srch.record(
                            lam,
                            seed,
                            {**shared[key], "anti_windup": srch.anti_windup, "same_as": shared[key]["anti_windup"]},
                        )
                        filled = True
                        break
                    if key in busy or len(inflight) >= pool.slots:
                        continue
                    inflight[pool.submit(run, spec_of(srch, lam, seed))] = (srch, lam, seed, key)
                    busy.add(key)
                    srch.started.add((lam, seed))
                    filled = True
                    break
        if not inflight:
            break
        for fut in pool.wait_first(list(inflight)):
            srch, lam, seed, key = inflight.pop(fut)
            busy.discard(key)
            out = fut.result()
            srch.record(lam, seed, out)
            if out.get("over_bound_ticks") == 0 and "same_as" not in out:
                shared[key] = out
            if on_result:
                on_result(out)
    return [r for srch in searches for lam in sorted(srch.results) for r in srch.results[lam].values()]


def run_margin(
    executor,
    setups,
    modes,
    anti_windups,
    lambdas,
    seeds: int,
    refine: bool = False,
    duration: float | None = None,
    robot: str | None = None,
    on_result=None,
) -> dict:
    grid = sorted({float(lam) for lam in lambdas})
    searches = [Search(u, m, w, grid, list(range(seeds)), refine) for u in setups for m in modes for w in anti_windups]

    def spec_of(srch, lam, seed):
        return margin_spec(srch.setup, srch.mode, lam, seed, srch.anti_windup, duration, robot)

    with executor.pool() as pool:
        runs = search(searches, pool, spec_of, on_result=on_result)
    meta = {
        "setups": list(setups),
        "modes": list(modes),
        "anti_windups": list(anti_windups),
        "grid": grid,
        "seeds": list(range(seeds)),
        "refine": refine,
        "torque_scale": RunSpec("", "").torque_scale,
        "mass_error": RunSpec("", "").mass_error,
        "duration": duration,
        "robot": robot_identity(robot),
    }
    return margin_result(meta, runs)


SETTINGS = ("torque_scale", "mass_error", "duration", "robot")


def margin_result(meta: dict, runs: list[dict], predicted: dict | None = None) -> dict:
    """The margin's JSON: its settings, every run (sorted), per set-up / mode / anti-windup the
    outcomes per lambda, the limit interval and the comparison at its lower end; `predicted`
    (stability.predicted_limits) beside them when given."""
    setups, modes, windups = meta["setups"], meta["modes"], meta["anti_windups"]
    n_seeds = len(meta["seeds"])
    runs = sorted(
        runs,
        key=lambda r: (
            setups.index(r["setup"]),
            modes.index(r["mode"]),
            windups.index(r["anti_windup"]),
            r["integral_lambda"],
            r["seed"],
        ),
    )
    # per set-up, mode and anti-windup: {lambda key: {outcome: runs}}, [lo, hi), its runs' means at lo
    counts: dict[str, dict[str, dict[str, dict[str, dict[str, int]]]]] = {}
    limit: dict[str, dict[str, dict[str, list[float | None]]]] = {}
    at_lower: dict[str, dict[str, dict[str, dict | None]]] = {}
    for u in setups:
        counts[u], limit[u], at_lower[u] = {}, {}, {}
        for m in modes:
            counts[u][m], limit[u][m], at_lower[u][m] = {}, {}, {}
            for w in windups:
                sel = [r for r in runs if (r["setup"], r["mode"], r["anti_windup"]) == (u, m, w)]
                if not sel:  # a combination no run had (e.g. in a combined result)
                    continue
                by_lam: dict = {}
                for r in sel:
                    by_lam.setdefault(r["integral_lambda"], []).append(r)
                counts[u][m][w] = {
                    _key(lam): {o: sum(r["outcome"] == o for r in rs) for o in OUTCOMES}
                    for lam, rs in sorted(by_lam.items())
                }
                lo, hi = interval(by_lam, n_seeds)
                limit[u][m][w] = [lo, hi]
                at_lower[u][m][w] = None if lo is None else _comparison(lo, by_lam[lo])
    lambdas = sorted({r["integral_lambda"] for r in runs})
    return {
        "scenario": SWEEP_SCENARIO,
        **meta,
        "lambdas": lambdas,
        "saturated_fraction": SATURATED_FRACTION,
        "refine_tolerance": REFINE_TOLERANCE,
        "limit_interval": limit,
        "predicted_lambda_limit": predicted or {},
        "outcomes": counts,
        "at_lower_limit": at_lower,
        "runs": runs,
    }


def _mean(values):
    vals = [v for v in values if v is not None]
    return float(np.mean(vals)) if vals else None


def _comparison(lam: float, chosen: list[dict]) -> dict:
    gap = [r.get("transfer_gap") or {} for r in chosen]
    return {
        "lambda": lam,
        "runs": len(chosen),
        **{k: _mean(r.get(k) for r in chosen) for k in COMPARISON_KEYS},
        "transfer_gap_peak_avg_N": _mean(g.get("peak_avg_N") for g in gap),
        "transfer_gap_mean_N": _mean(g.get("mean_N") for g in gap),
        "normal_force_gap_mean_left_N": _mean((r.get("normal_force_gap_mean_N") or {}).get("left") for r in chosen),
        "windup_fraction": _mean(r.get("windup_fraction") for r in chosen),
        "integral_torque_slow_rms_Nm": _mean(r.get("integral_torque_slow_rms_Nm") for r in chosen),
    }


def combine(margins: list[dict]) -> dict:
    """One result from several (e.g. one margin run per set-up, or per mode), recomputed from their
    runs; their predictions merged."""

    def union(key):
        return list(dict.fromkeys(v for m in margins for v in m[key]))

    settings = {k: margins[0].get(k) for k in SETTINGS}
    for m in margins[1:]:
        if any(m.get(k) != v for k, v in settings.items()):
            raise ValueError(
                f"margins of different settings cannot be combined: {settings} vs { {k: m.get(k) for k in settings} }"
            )
    seeds = [set(m["seeds"]) for m in margins]
    meta = {
        "setups": union("setups"),
        "modes": union("modes"),
        "anti_windups": union("anti_windups"),
        "grid": sorted(union("grid")),
        "seeds": sorted(set().union(*seeds)),
        "refine": all(m["refine"] for m in margins),
        **settings,
    }
    if len({len(s) for s in seeds}) > 1:
        raise ValueError(f"margins with different seed counts cannot be combined: {[sorted(s) for s in seeds]}")
    predicted: dict = {}
    for m in margins:
        for u, by_mode in (m.get("predicted_lambda_limit") or {}).items():
            predicted.setdefault(u, {}).update(by_mode)
    return margin_result(meta, [r for m in margins for r in m["runs"]], predicted)


# -- tables -----------------------------------------------------------------------------------------
def show_interval(lo, hi, grid) -> str:
    if lo is None and hi is None:
        return "-"
    if lo is None:
        return f"< {hi:g} (none stable)"
    if hi is None:
        return f">= {lo:g} (the top)"
    return f"[{lo:g}, {hi:g})"


def prediction(margin: dict, setup: str, mode: str) -> dict | None:
    return (margin.get("predicted_lambda_limit") or {}).get(setup, {}).get(mode)


def show_prediction(p: dict | None) -> str:
    if p is None:
        return "-"
    lam = p["lambda"]
    if lam is None:
        return "stable at every lambda"
    return "unstable at every lambda" if lam == 0 else f"{lam:.0f}"


def _runs_of(margin, u, m, w):
    return [r for r in margin["runs"] if (r["setup"], r["mode"], r["anti_windup"]) == (u, m, w)]


def margin_table(margin: dict) -> str:
    """Markdown: per set-up, mode and anti-windup the limit interval, the prediction, seeds, runs
    (shared ones included), saturated runs and falls."""
    rows = [
        "| set-up | mode | anti-windup | limit interval [stable, not) | predicted limit | seeds | runs | "
        "saturated runs | failed runs |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for u in margin["setups"]:
        for m in margin["modes"]:
            for w in margin["anti_windups"]:
                sel = _runs_of(margin, u, m, w)
                if not sel:
                    continue
                lo, hi = margin["limit_interval"][u][m][w]
                rows.append(
                    f"| {u} | {m} | {w} | {show_interval(lo, hi, margin['grid'])} | "
                    f"{show_prediction(prediction(margin, u, m))} | {len(margin['seeds'])} | {len(sel)} | "
                    f"{sum(r['outcome'] == 'saturated' for r in sel)} | {sum(r['outcome'] == 'failed' for r in sel)} |"
                )
    return "\n".join(rows)


def _cell(c: dict | None) -> str:
    if not c:
        return "-"
    n = sum(c.values())
    extra = [f"{c[o]} {'sat.' if o == 'saturated' else o}" for o in ("saturated", "failed") if c[o]]
    return f"{c['success']}/{n}" + (f" ({', '.join(extra)})" if extra else "")


def rate_table(margin: dict) -> str:
    """Markdown: successes / runs at each lambda of the grid (the saturated and failed ones named),
    one row per set-up, mode and anti-windup; the bisection's lambdas in the last column."""
    grid = margin["grid"]
    rows = [
        "| set-up | mode | anti-windup | " + " | ".join(f"{lam:g}" for lam in grid) + " | bisection |",
        "|---|---|---|" + "---|" * (len(grid) + 1),
    ]
    for u in margin["setups"]:
        for m in margin["modes"]:
            for w in margin["anti_windups"]:
                c = margin["outcomes"][u][m].get(w)
                if not c:
                    continue
                extra = [f"{k}: {_cell(v)}" for k, v in c.items() if float(k) not in grid]
                rows.append(
                    f"| {u} | {m} | {w} | "
                    + " | ".join(_cell(c.get(_key(lam))) for lam in grid)
                    + f" | {'; '.join(extra) or '-'} |"
                )
    return "\n".join(rows)


def comparison_table(margin: dict) -> str:
    """Markdown: lifting feet at each interval's lower end (means over its seeds)."""

    def mm(v):
        return "-" if v is None else f"{1e3 * v:.1f} mm"

    def n(v):
        return "-" if v is None else f"{v:.0f} N"

    rows = [
        "| set-up | mode | anti-windup | lambda | CoM xy RMS | right hand final error | left foot RMS | "
        "left sole gap, CoM over left (0.5 s peak) | left sole gap, whole run (mean) | anti-windup active | "
        "slow integral torque RMS |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for u in margin["setups"]:
        for m in margin["modes"]:
            for w in margin["anti_windups"]:
                if not _runs_of(margin, u, m, w):
                    continue
                a = margin["at_lower_limit"][u][m][w]
                if a is None:
                    rows.append(f"| {u} | {m} | {w} | none stable | - | - | - | - | - | - | - |")
                    continue
                rows.append(
                    f"| {u} | {m} | {w} | {a['lambda']:g} | {mm(a['com_xy_rms_m'])} | "
                    f"{mm(a['right_hand_final_error_m'])} | {mm(a['left_foot_rms_m'])} | "
                    f"{n(a['transfer_gap_peak_avg_N'])} | {n(a['normal_force_gap_mean_left_N'])} | "
                    f"{100 * (a['windup_fraction'] or 0):.2f} % | "
                    + (
                        "-"
                        if a["integral_torque_slow_rms_Nm"] is None
                        else f"{a['integral_torque_slow_rms_Nm']:.1f} N m"
                    )
                    + " |"
                )
    return "\n".join(rows)


CROSSED = (("decoupled", "decoupled_aware"), ("passivity_unaware", "passivity"))


def crossed_table(margin: dict, setup: str) -> str | None:
    """Markdown: the gain's structure (rows) against the QP's awareness of L s (columns) on one
    set-up, each cell the limit interval and the prediction; None without the crossed modes."""
    if setup not in margin["setups"] or not {"decoupled_aware", "passivity_unaware"} & set(margin["modes"]):
        return None
    rows = [
        "| gain L | anti-windup | L s outside the QP (torque only) | L s inside the QP (32)-(34) |",
        "|---|---|---|---|",
    ]
    names = {"decoupled": "lambda diag(M) (decoupled)", "passivity_unaware": "C + lambda M (passivity)"}
    for outside, inside in CROSSED:
        for w in margin["anti_windups"]:
            cells = []
            for m in (outside, inside):
                if m not in margin["modes"] or not _runs_of(margin, setup, m, w):
                    cells.append("-")
                    continue
                lo, hi = margin["limit_interval"][setup][m][w]
                cells.append(
                    f"{show_interval(lo, hi, margin['grid'])}, predicted {show_prediction(prediction(margin, setup, m))}"
                )
            if cells != ["-", "-"]:
                rows.append(f"| {names[outside]} | {w} | {cells[0]} | {cells[1]} |")
    return "\n".join(rows)


def margin_verdict(margin: dict, setup: str, anti_windup: str = "none") -> tuple[str, str]:
    """The paper's claim 'the decoupled term's stability limit is well below the passivity term's'
    (30 against 200: a factor 6.7) on one set-up and anti-windup: (our numbers, verdict). 'Well
    below' is read as at most half: it holds when the decoupled interval's upper end is at most half
    the passivity interval's lower end, does not hold when the decoupled lower end is at least the
    passivity upper end or half its lower end, and is undecided in between."""
    lim = margin["limit_interval"].get(setup, {})
    dec, pas = (lim.get(m, {}).get(anti_windup) for m in ("decoupled", "passivity"))
    if dec is None or pas is None:
        return "-", f"not run for anti-windup {anti_windup} on {setup}"
    grid = margin["grid"]
    (dlo, dhi), (plo, phi) = dec, pas
    ours = (
        f"decoupled {show_interval(dlo, dhi, grid)}, passivity {show_interval(plo, phi, grid)} "
        f"({setup}, anti-windup {anti_windup}, {len(margin['seeds'])} seeds)"
    )
    if plo is None:
        return ours, "not shown: passivity has no stable lambda"
    if dhi is None and phi is None:
        return ours, "not shown: both stable over the whole grid"
    if dlo is not None and dhi is not None:
        ratio = f"; ratio {plo / dhi:.1f} to " + ("-" if phi is None else f"{phi / dlo:.1f}")
        ours += ratio
    if dhi is not None and dhi <= 0.5 * plo:
        return ours, "holds"
    if dlo is not None and (phi is not None and dlo >= phi or dlo > 0.5 * plo):
        return ours, "does not hold"
    return ours, "not decided by these intervals"


def figure(margin: dict, path):
    """Per set-up a panel: the share of runs that succeed (filled) and that saturate (hollow) against
    lambda, one curve per mode and anti-windup; the predicted limits as dotted lines."""
    from .figures import COLORS, LABELS, _save, plt

    setups = margin["setups"]
    styles = {"none": "-", "vector": "--", "per_joint": ":"}
    fig, axes = plt.subplots(1, len(setups), figsize=(6.5 * len(setups), 4.2), squeeze=False, sharey=True)
    for ax, u in zip(axes[0], setups):
        for m in margin["modes"]:
            for w in margin["anti_windups"]:
                c = margin["outcomes"][u][m].get(w)
                if not c:
                    continue
                lams = sorted(float(k) for k in c)
                n = [sum(c[_key(lam)].values()) for lam in lams]
                style = dict(linestyle=styles.get(w, "-."), color=COLORS.get(m))
                ok = [100 * c[_key(lam)]["success"] / k for lam, k in zip(lams, n)]
                ax.plot(lams, ok, marker="o", label=f"{LABELS.get(m, m)}, anti-windup {w}", **style)
                sat = [
                    (lam, 100 * c[_key(lam)]["saturated"] / k) for lam, k in zip(lams, n) if c[_key(lam)]["saturated"]
                ]
                if sat:
                    ax.plot(*zip(*sat), marker="s", mfc="none", markersize=9, linestyle="none", color=COLORS.get(m))
            p = prediction(margin, u, m)
            if p is not None and p["lambda"]:
                ax.axvline(p["lambda"], color=COLORS.get(m), linestyle=":", linewidth=1.0)
        ax.set_xscale("log")
        ax.set_xticks(margin["grid"], [f"{lam:g}" for lam in margin["grid"]])
        ax.minorticks_off()
        ax.set_ylim(-5, 105)
        ax.set_xlabel("lambda [1/s]")
        ax.set_title(f"{u}: {len(margin['seeds'])} mass seeds", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=6, loc="center left")
    axes[0][0].set_ylabel("runs [%]: success (dots), saturated (squares)")
    return _save(fig, path)
