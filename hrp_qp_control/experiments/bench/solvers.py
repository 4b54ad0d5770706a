"""`hrpqp bench --solvers`: every QP backend on the recorded QP set (bench/qp_set.py), in sequence
and warm-started as the controller would, with one accuracy measure for all.

Per repeat, every segment of the set is solved in order by a fresh solver object of each
backend: its first QP untimed (warming the solver as the tick before would have), then each QP
by every backend, their order rotated from one QP to the next (interleaved: the machine's drift
over a run reaches them alike). A solve's time is its wall time (and thread CPU time) around
`QPSolver.solve`, the backend's own array preparation included.

Measured the same way for every backend, from its solution x and its multipliers (the convention
of controller/qp/solver.py), on the recorded (full) QP:
- primal residual: the largest violation of A x = b, l <= C x <= u, l_box <= x <= u_box;
- dual residual: |H x + g + A^T y + C^T z + z_box|_inf;
- torque error: the joint torques of (30) from x (qp_set.torques) against the reference
  solution's, N m.
A backend passes the accuracy bar on a feasible QP when it reports it solved with both residuals
within RESIDUAL_BAR and the torques within TORQUE_BAR; on an infeasible QP (HiGHS's verdict) when
it does not report it solved. `detected` counts the infeasible QPs it reported infeasible (the
others ended at an iteration cap or an error).
"""

from __future__ import annotations

import time

import numpy as np

from hrp_qp_control.controller.qp.problem import QPProblem
from hrp_qp_control.controller.qp.solver import QPSettings, QPSolver, make_solver
from hrp_qp_control.params.controller import SOLVERS
from hrp_qp_control.robot.description import ConfigError
from .qp_set import QP_SET, RecordedQP, load, torques

RESIDUAL_BAR = 1e-5  # 10 x qp.eps_abs: the controller's tolerance, with room for the solvers' scaling
TORQUE_BAR = 1e-2  # N m: "the same QP to the solver tolerance" (test_qp_regularization)


def residuals(p: QPProblem, s: QPSolver) -> tuple[float, float]:
    """(primal, dual) residuals of s's last solution on p (the module docstring)."""
    x = s.x
    primal = max(
        float(np.abs(p.A @ x - p.b).max(initial=0.0)),
        float(np.maximum(p.C @ x - p.u, p.l - p.C @ x).max(initial=0.0)),
        float(np.maximum(x - p.u_box, p.l_box - x).max(initial=0.0)),
    )
    dual = float(np.abs(p.H @ x + p.g + p.A.T @ s.y + p.C.T @ s.z + s.z_box).max())
    return primal, dual


REDUCED = "_reduced"  # a variant's suffix: the backend on the reduced QP (qp.eliminate_equalities)
VARIANTS = (*SOLVERS, *(name + REDUCED for name in SOLVERS))


def variant_settings(base: QPSettings, variant: str) -> QPSettings:
    """The settings of a variant: a backend of SOLVERS, on the reduced QP with the suffix."""
    from dataclasses import replace

    reduced = variant.endswith(REDUCED)
    return replace(base, solver=variant.removesuffix(REDUCED), eliminate_equalities=reduced)


def available(names=VARIANTS) -> tuple[list[str], dict[str, str]]:
    """(the variants that can be built here, {missing one: why})."""
    ok, missing = [], {}
    for name in names:
        try:
            make_solver(2, 1, variant_settings(QPSettings(), name))
            ok.append(name)
        except ConfigError as e:
            missing[name] = str(e)
    return ok, missing


def _segments(qps: list[RecordedQP]) -> list[list[RecordedQP]]:
    out: list[list[RecordedQP]] = []
    for q in qps:
        if q.first or not out:
            out.append([])
        out[-1].append(q)
    return out


def run_repeat(qps: list[RecordedQP], names: list[str], settings: QPSettings) -> dict[str, list[dict]]:
    """One pass over the set: per backend, one record per timed QP."""
    out: dict[str, list[dict]] = {name: [] for name in names}
    k = 0
    clock, cpu = time.perf_counter, time.thread_time
    for seg in _segments(qps):
        p0 = seg[0].problem
        solvers = {}
        for name in names:
            s = solvers[name] = make_solver(p0.H.shape[0], p0.C.shape[0], variant_settings(settings, name))
            s.solve(p0)
        for q in seg[1:]:
            p = q.problem
            tau_ref = torques(p, q.x_ref, q.n_torque_rows) if q.feasible else None
            for name in names[k % len(names) :] + names[: k % len(names)]:
                s = solvers[name]
                c0, t0 = cpu(), clock()
                ok = s.solve(p)
                wall, thread = clock() - t0, cpu() - c0
                rec = {
                    "wall_s": wall,
                    "cpu_s": thread,
                    "ok": ok,
                    "status": s.status,
                    "iterations": s.iterations,
                    "feasible": q.feasible,
                    "segment": q.segment,
                }
                if ok:
                    rec["primal"], rec["dual"] = residuals(p, s)
                    if tau_ref is not None:
                        rec["tau"] = torques(p, s.x, q.n_torque_rows)
                        rec["torque_err"] = float(np.abs(rec["tau"] - tau_ref).max())
                out[name].append(rec)
            k += 1
    return out


def summarise(repeats: list[list[dict]]) -> dict:
    """One backend's figures: times (median over repeats of each repeat's median, p99, max),
    iterations, worst residuals and torque error, failures, infeasible QPs detected."""

    def times(key, recs_of):
        per = [np.array([r[key] for r in recs_of(rs)]) * 1e6 for rs in repeats]
        per = [a for a in per if a.size]
        if not per:
            return None
        return {
            "median_us": float(np.median([np.median(a) for a in per])),
            "p99_us": float(np.median([np.percentile(a, 99) for a in per])),
            "max_us": float(max(a.max() for a in per)),
            "spread_us": [float(min(np.median(a) for a in per)), float(max(np.median(a) for a in per))],
        }

    feasible = lambda rs: [r for r in rs if r["feasible"]]  # noqa: E731
    infeasible = lambda rs: [r for r in rs if not r["feasible"]]  # noqa: E731
    rs = repeats[0]  # statuses and accuracy: deterministic over repeats (checked below)
    f, inf = feasible(rs), infeasible(rs)
    solved = [r for r in f if r["ok"]]
    worst = lambda key: max((r[key] for r in solved if key in r), default=None)  # noqa: E731
    passed = [
        r
        for r in solved
        if r["primal"] <= RESIDUAL_BAR and r["dual"] <= RESIDUAL_BAR and r.get("torque_err", 0.0) <= TORQUE_BAR
    ]
    statuses = sorted({r["status"] for r in f if not r["ok"]})
    return {
        "feasible": {
            **(times("wall_s", feasible) or {}),
            "cpu": times("cpu_s", feasible),
            "qps": len(f),
            "solved": len(solved),
            "failed_statuses": statuses,
            "iterations_median": float(np.median([r["iterations"] for r in f])) if f else None,
            "iterations_max": max((r["iterations"] for r in f), default=None),
            "primal_max": worst("primal"),
            "dual_max": worst("dual"),
            "torque_err_max_nm": worst("torque_err"),
            "within_bar": len(passed),
        },
        "infeasible": {
            **(times("wall_s", infeasible) or {}),
            "qps": len(inf),
            "detected": sum(r["status"] == "primal_infeasible" for r in inf),
            "reported_solved": sum(r["ok"] for r in inf),
            "other_statuses": sorted({r["status"] for r in inf if r["status"] != "primal_infeasible"}),
            "iterations_max": max((r["iterations"] for r in inf), default=None),
        },
        "passes_bar": len(passed) == len(f) and not any(r["ok"] for r in inf),
        "same_outcome_every_repeat": all([r["status"] for r in x] == [r["status"] for r in rs] for x in repeats),
    }


def compare(full: list[list[dict]], reduced: list[list[dict]]) -> dict:
    """The reduced QP against the full one with the same backend, QP for QP: the largest torque
    difference where both solved, and the time ratio reduced / full of each QP (solved seconds
    apart, interleaved), its median and p99 over the set, the median over repeats."""
    diffs = [
        float(np.abs(a["tau"] - b["tau"]).max())
        for a, b in zip(full[0], reduced[0])
        if a["ok"] and b["ok"] and "tau" in a and "tau" in b
    ]
    ratios = [
        np.array([b["wall_s"] / a["wall_s"] for a, b in zip(f, r) if a["feasible"]]) for f, r in zip(full, reduced)
    ]
    return {
        "torque_diff_max_nm": max(diffs, default=None),
        "both_solved": len(diffs),
        "time_ratio_median": float(np.median([np.median(x) for x in ratios])),
        "time_ratio_p99": float(np.median([np.percentile(x, 99) for x in ratios])),
    }


def run_solver_bench(
    names: list[str] | None = None, repeats: int = 3, settings: QPSettings | None = None, path=QP_SET, progress=print
) -> dict:
    """Every available backend (or `names`) over the recorded set, `repeats` times."""
    header, qps = load(path)
    names, missing = available(names or VARIANTS)
    settings = settings or QPSettings()
    runs: dict[str, list[list[dict]]] = {name: [] for name in names}
    for r in range(repeats):
        progress(f"solvers {', '.join(names)} on {len(qps)} recorded QPs: repeat {r + 1}/{repeats}")
        for name, recs in run_repeat(qps, names, settings).items():
            runs[name].append(recs)
    solvers = {name: summarise(runs[name]) for name in names}
    reduced = {name: compare(runs[name], runs[name + REDUCED]) for name in names if name + REDUCED in runs}
    passing = [n for n in names if solvers[n]["passes_bar"]]
    return {
        "qp_set": {
            "file": path.name,
            "format": header["format"],
            "recorded_at_commit": header["provenance"]["commit"],
            "recorded_by": header["provenance"]["command"],
            "qps": len(qps),
            "timed": sum(len(s) - 1 for s in _segments(qps)),
            "segments": len(_segments(qps)),
            "infeasible": sum(not q.feasible for q in qps),
        },
        "bar": {"residual": RESIDUAL_BAR, "torque_nm": TORQUE_BAR},
        "settings": {
            k: getattr(settings, k) for k in ("eps_abs", "eps_rel", "max_iter", "max_iter_in", "eps_primal_inf")
        },
        "solvers": solvers,
        "reduced_vs_full": reduced,
        "missing": missing,
        "passing": passing,
        "fastest_passing": min(passing, key=lambda n: solvers[n]["feasible"]["median_us"]) if passing else None,
        "repeats": repeats,
    }


def format_table(r: dict) -> str:
    """The solver table: one row per backend."""
    head = (
        "solver",
        "median us",
        "p99 us",
        "max us",
        "cpu med/p99 us",
        "iter med/max",
        "primal",
        "dual",
        "tau err",
        "solved",
        "infeas det",
        "bar",
    )
    rows = [head]
    for name, s in r["solvers"].items():
        f, i = s["feasible"], s["infeasible"]
        g = lambda v: "-" if v is None else f"{v:.1e}"  # noqa: E731
        rows.append(
            (
                name,
                f"{f.get('median_us', float('nan')):.1f}",
                f"{f.get('p99_us', float('nan')):.1f}",
                f"{f.get('max_us', float('nan')):.0f}",
                f"{f['cpu']['median_us']:.1f}/{f['cpu']['p99_us']:.1f}" if f.get("cpu") else "-",
                f"{f['iterations_median']:.0f}/{f['iterations_max']}",
                g(f["primal_max"]),
                g(f["dual_max"]),
                g(f["torque_err_max_nm"]),
                f"{f['solved']}/{f['qps']}",
                f"{i['detected']}/{i['qps']}" + (f" ({i['reported_solved']} solved!)" if i["reported_solved"] else ""),
                "pass" if s["passes_bar"] else "fail",
            )
        )
    widths = [max(len(row[c]) for row in rows) for c in range(len(head))]
    lines = ["  ".join(v.ljust(w) for v, w in zip(row, widths)) for row in rows]
    for name, why in r["missing"].items():
        lines.append(f"{name}: not installed ({why})")
    return "\n".join(lines)
