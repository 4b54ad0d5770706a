"""The QP test set: our controller's own QPs, recorded from its runs into a versioned file
(qp_set.npz beside this module), for `hrpqp bench --solvers` to solve with every backend.

Segments of consecutive ticks, each QP with what the controller had before it (the previous
tick's solution and working set) and the reference solution:
- the benchmark scenario (bench/ours.py), each contact model, each integral mode;
- lifting_feet, each contact model (passivity): the ticks around every change of the equality
  rows (a sole released after its ramp, a sole touching down);
- the "no joint may move" episode of bench/worst_tick.py (an infeasible QP), each contact model,
  from a few ticks before it to a few after.
(The other two episodes, a CoM target 1000 km away and gains of 1e12, are refused before any QP
by qp.max_task_acceleration.)

Each QP's feasibility is decided at recording by HiGHS (scipy's linprog on its constraints, no
cost), independently of the QP solvers measured. Its reference solution is DAQP's, solved cold to
1e-9, checked against Goldfarb-Idnani's (quadprog): the file keeps their largest disagreement.
"""

from __future__ import annotations

import json
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hrp_qp_control.controller.qp.problem import QPProblem
from hrp_qp_control.controller.qp.solver import QPSettings, make_solver

QP_SET = Path(__file__).with_name("qp_set.npz")
FORMAT = 1  # the file's layout; bumped when it changes
ACTIVE_TOL = 1e-7  # a row within this of its bound is in the working set
ARRAYS = QPProblem._fields


@dataclass
class RecordedQP:
    """One QP of the set: the problem, the controller's state before it, the reference."""

    problem: QPProblem
    prev_x: np.ndarray  # the controller's solution of the tick before (zeros before any)
    prev_working_set: np.ndarray  # (n_in + n,) int8: +1 upper, -1 lower, 0 free, at prev_x
    x_ref: np.ndarray  # the reference solution (zeros when infeasible)
    feasible: bool  # HiGHS's verdict
    n_torque_rows: int  # the first rows of C are the torque limits (33): tau = C x - (l + u) / 2
    segment: str
    tick: int
    first: bool  # the first QP of its segment (the bench solves it to warm the solvers, untimed)


def working_set(p: QPProblem, x: np.ndarray, tol: float = ACTIVE_TOL) -> np.ndarray:
    """The rows of C and the bounds active at x: +1 at the upper bound, -1 at the lower."""
    Cx = p.C @ x
    ws = np.zeros(p.C.shape[0] + x.size, dtype=np.int8)
    with np.errstate(invalid="ignore"):  # an infinite bound is never active (inf - inf: NaN, compares False)
        for off, v, lo, hi in ((0, Cx, p.l, p.u), (p.C.shape[0], x, p.l_box, p.u_box)):
            ws[off : off + v.size][v >= hi - tol * (1 + np.abs(hi))] = 1
            ws[off : off + v.size][v <= lo + tol * (1 + np.abs(lo))] = -1
    return ws


def torques(p: QPProblem, x: np.ndarray, nj: int) -> np.ndarray:
    """The joint torques of (30) before clipping, from the QP alone: (33)'s rows are
    [M_j -D_j] x within -tau - bias .. tau - bias, so bias = -(l + u) / 2."""
    return p.C[:nj] @ x - 0.5 * (p.l[:nj] + p.u[:nj])


def feasible(p: QPProblem) -> bool:
    """HiGHS (scipy's linprog) finds a point that satisfies every constraint."""
    from scipy.optimize import linprog

    lo, hi = np.isfinite(p.l), np.isfinite(p.u)
    A_ub = np.vstack([p.C[hi], -p.C[lo]])
    b_ub = np.concatenate([p.u[hi], -p.l[lo]])
    bounds = [(None if not np.isfinite(a) else a, None if not np.isfinite(b) else b) for a, b in zip(p.l_box, p.u_box)]
    res = linprog(np.zeros(p.H.shape[0]), A_ub=A_ub, b_ub=b_ub, A_eq=p.A, b_eq=p.b, bounds=bounds, method="highs")
    return res.status == 0


def reference(p: QPProblem) -> tuple[np.ndarray, float]:
    """(DAQP's cold solution to 1e-9, its largest difference from quadprog's: inf where quadprog
    did not solve it).

    Raises:
        RuntimeError: DAQP did not solve a QP HiGHS found feasible.
    """
    n, n_in = p.H.shape[0], p.C.shape[0]
    ref = make_solver(n, n_in, QPSettings(solver="daqp", eps_abs=1e-9))
    if not ref.solve(p):
        raise RuntimeError(f"daqp: {ref.status} on a QP HiGHS found feasible")
    check = make_solver(n, n_in, QPSettings(solver="quadprog"))
    return ref.x.copy(), float(np.abs(ref.x - check.x).max()) if check.solve(p) else float("inf")


class QPTap:
    """Takes copies of the QPs a controller solves (call `take` after each step)."""

    def __init__(self, ctrl, segment: str):
        self.ctrl, self.segment = ctrl, segment
        self.prev_x = np.zeros(ctrl.nx)
        self.prev_ws: np.ndarray | None = None

    def take(self, tick: int) -> dict | None:
        """The last step's QP with the controller's solution and working set before it (None when
        the step solved none: refused, or a non-finite state)."""
        qp = self.ctrl.qp
        if qp.problem is None or (qp.status != "solved" and qp.solve_time_s == 0.0):
            return None
        p = QPProblem(*(np.array(a, copy=True) for a in qp.problem))
        ws = self.prev_ws if self.prev_ws is not None else np.zeros(p.C.shape[0] + p.H.shape[0], dtype=np.int8)
        out = {"problem": p, "prev_x": self.prev_x.copy(), "prev_ws": ws, "segment": self.segment, "tick": tick}
        if qp.status == "solved":
            self.prev_x = qp.x.copy()
            self.prev_ws = working_set(p, self.prev_x)
        return out


def _finish(taken: list[dict], nj: int) -> list[RecordedQP]:
    out = []
    for i, t in enumerate(taken):
        p = t["problem"]
        ok = feasible(p)
        x_ref, gap = reference(p) if ok else (np.zeros(p.H.shape[0]), 0.0)
        first = i == 0 or taken[i - 1]["segment"] != t["segment"]
        rec = RecordedQP(p, t["prev_x"], t["prev_ws"], x_ref, ok, nj, t["segment"], t["tick"], first)
        rec.reference_gap = gap  # type: ignore[attr-defined]  # kept for the file's summary
        out.append(rec)
    return out


def record_bench(model: str, mode: str, start: int, ticks: int) -> list[dict]:
    """`ticks` consecutive QPs of the benchmark scenario from tick `start`."""
    from .ours import Bench, BenchSetup

    bench = Bench(mode, BenchSetup(contact_model=model))
    tap, taken = QPTap(bench.ctrl, f"bench/{model}/{mode}"), []

    def on_tick(k, state):
        t = tap.take(k)
        if t is not None and start <= k < start + ticks:
            taken.append(t)

    bench.run(start + ticks, on_tick=on_tick)
    return taken


def record_infeasible(model: str, before: int, after: int, steps: int = 400) -> list[dict]:
    """The infeasible episode's QPs (bench/worst_tick.py), with `before` and `after` ticks around it."""
    from .ours import Bench, BenchSetup
    from .worst_tick import EPISODE_TICKS, Episode

    bench = Bench("passivity", BenchSetup(contact_model=model))
    start = steps // 2
    episode = Episode(bench, "infeasible", start)
    tap, taken = QPTap(bench.ctrl, f"infeasible/{model}"), []

    def on_tick(k, state):
        t = tap.take(k)
        if t is not None and start - before <= k < start + EPISODE_TICKS + after:
            taken.append(t)
        episode(k, state)

    bench.run(start + EPISODE_TICKS + after, on_tick=on_tick)
    return taken


def record_lifting_feet(model: str, before: int, after: int) -> list[dict]:
    """lifting_feet (passivity): `before` ticks before and `after` from every change of the
    equality rows in use."""
    from dataclasses import replace

    from sim_bridge.params import load_sim_params
    from sim_bridge.simulator import Simulator
    from hrp_qp_control.controller.config import ControllerConfig
    from hrp_qp_control.controller.controller import WholeBodyController
    from hrp_qp_control.robot.description import RobotDescription
    from hrp_qp_control.robot.model import build_controller_model
    from ..closed_loop import ClosedLoop
    from ..scenario_runner import ScenarioHook

    cfg = ControllerConfig.load("controller.yaml")
    cfg.integral.mode, cfg.contacts.model = "passivity", model
    desc = RobotDescription.load(cfg.robot)
    ctrl = WholeBodyController(desc, cfg, build_controller_model(desc, 0.10, 0))
    loop = ClosedLoop(Simulator(desc, replace(load_sim_params(), robot=cfg.robot)), ctrl)
    hook = ScenarioHook(loop, "lifting_feet")
    tap = QPTap(ctrl, f"lifting_feet/{model}")
    recent: deque[dict] = deque(maxlen=before)  # the last QPs, taken when the equality rows change
    taken: list[dict] = []
    tick, left, switches = 0, 0, 0  # left: QPs still to take after the last change
    n_eq_before: int | None = None

    def on_step(t, s, c):
        nonlocal tick, left, switches, n_eq_before
        got = tap.take(tick - 1) if tick else None
        if got is not None:
            n_eq = got["problem"].A.shape[0]
            if n_eq_before is not None and n_eq != n_eq_before:
                switches += 1
                got["segment"] = tap.segment = f"lifting_feet/{model}/switch{switches}"
                for r in recent:
                    r["segment"] = got["segment"]
                taken.extend(recent)
                recent.clear()
                left = after
            n_eq_before = n_eq
            if left:
                taken.append(got)
                left -= 1
            else:
                recent.append(got)
        tick += 1
        hook(t, s, c)

    loop.run(hook.duration, hook=on_step)
    return taken


def record(progress=print) -> list[RecordedQP]:
    """The whole set (a few minutes on one core)."""
    from hrp_qp_control.controller.integral import MODES
    from hrp_qp_control.params.controller import CONTACT_MODELS

    taken: list[dict] = []
    for model in CONTACT_MODELS:
        for mode in MODES:
            progress(f"benchmark scenario, {model}, {mode}")
            taken += record_bench(model, mode, start=300, ticks=26)
        progress(f"lifting_feet, {model}")
        taken += record_lifting_feet(model, before=3, after=10)
        progress(f"infeasible episode, {model}")
        taken += record_infeasible(model, before=3, after=4)
    from hrp_qp_control.robot.description import RobotDescription

    nj = RobotDescription.load().nj
    progress(f"{len(taken)} QPs: feasibility (HiGHS) and reference solutions")
    return _finish(taken, nj)


def _json_float(x: float) -> float | None:
    return x if np.isfinite(x) else None


def save(qps: list[RecordedQP], path: Path, provenance: dict) -> None:
    """The set as one compressed .npz: per QP i the arrays under 'i/<name>', and 'meta' (JSON: the
    format, the provenance of the command that recorded it, each QP's particulars)."""
    arrays: dict[str, np.ndarray] = {}
    meta = []
    for i, q in enumerate(qps):
        for name, a in zip(ARRAYS, q.problem):
            arrays[f"{i}/{name}"] = a
        arrays[f"{i}/prev_x"], arrays[f"{i}/prev_working_set"], arrays[f"{i}/x_ref"] = (
            q.prev_x,
            q.prev_working_set,
            q.x_ref,
        )
        meta.append(
            {
                "segment": q.segment,
                "tick": q.tick,
                "first": q.first,
                "feasible": q.feasible,
                "n_torque_rows": q.n_torque_rows,
                "reference_gap": _json_float(getattr(q, "reference_gap", 0.0)),
            }
        )
    header = {"format": FORMAT, "provenance": provenance, "qps": meta}
    # no object arrays: np.load (load) refuses pickles
    np.savez_compressed(path, meta=np.array(json.dumps(header)), allow_pickle=False, **arrays)


def load(path: Path = QP_SET) -> tuple[dict, list[RecordedQP]]:
    """(the file's header: format, provenance, each QP's particulars; its QPs in order).

    Raises:
        ValueError: a file of another format.
    """
    with np.load(path) as f:
        header = json.loads(str(f["meta"]))
        if header.get("format") != FORMAT:
            raise ValueError(f"{path}: QP set format {header.get('format')}, this version reads {FORMAT}")
        qps = []
        for i, m in enumerate(header["qps"]):
            p = QPProblem(*(f[f"{i}/{name}"] for name in ARRAYS))
            qps.append(
                RecordedQP(
                    p,
                    f[f"{i}/prev_x"],
                    f[f"{i}/prev_working_set"],
                    f[f"{i}/x_ref"],
                    m["feasible"],
                    m["n_torque_rows"],
                    m["segment"],
                    m["tick"],
                    m["first"],
                )
            )
    return header, qps
