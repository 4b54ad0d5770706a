"""The integral loop's stability limit in lambda, predicted from its linearisation (docs/margin.md).

At half-sitting in double support, at rest, the velocity error s = alpha_r - alpha of the lockstep
loop obeys, to first order in s and with the task feedback left out (see the docs),

    s(k+1) = s(k) + T (R - P) s_meas(k)

R = d alpha_dot_r / d s, the QP's answer to L s (zero when the QP is not aware of it), and
P = d alpha_dot / d s, the plant's: its constrained acceleration under torque_scale times the
commanded joint torques, both soles held (6D each). Both are linear in lambda (L is), so R = lambda R1
and P = lambda P1. s_meas is what the controller computes s from: with the exact velocity s itself
(A = I + T (R - P)); with finite differences of the configuration alpha_fd(k) = v(k) - T a(k-1) / 2
(a zero-order-hold acceleration over the tick), a second state. The limit is the largest lambda with
every eigenvalue of A inside the unit circle, leaving out those at exactly 1: directions the plant
cannot move and the QP does not answer, which the loop neither drives nor damps.

R and P come from the controller itself (finite differences of its command at the half-sitting
state, the QP included) and from the exact model (pinocchio, no mass error) as the plant.
"""

from __future__ import annotations

import numpy as np

UNIT_TOL = 1e-7  # an eigenvalue of A this close to 1 is an undriven direction
LAMBDA_MAX = 1e4
LAMBDA_REF = 100.0  # the gain the controller is linearised at (the answer scales with lambda)
DELTA_NM = 1.0  # each finite-difference column moves (L s)_i by about this much


def _limit_measured(G: np.ndarray, period: float) -> float:
    """sup lambda with |1 - lambda T mu| < 1 for every eigenvalue mu != 0 of G = P1 - R1: the
    smallest 2 Re mu / (T |mu|^2); 0 when some mu has Re mu <= 0 (unstable at any lambda)."""
    mu = np.linalg.eigvals(G)
    scale = np.abs(mu).max() if mu.size else 0.0
    mu = mu[np.abs(mu) > 1e-9 * scale] if scale > 0 else mu[:0]
    if not mu.size:
        return float("inf")
    if np.any(mu.real <= 1e-9 * scale):
        return 0.0
    return float(np.min(2 * mu.real / (period * np.abs(mu) ** 2)))


def transition(R1: np.ndarray, P1: np.ndarray, lam: float, period: float, velocity: str) -> np.ndarray:
    """A of the loop at `lam`: (n, n) for the exact velocity, (2n, 2n) on [e(k), s_meas(k-1)]
    for finite differences, e = alpha_r - v the true error."""
    n = len(R1)
    B = period * lam * (R1 - P1)
    if velocity == "measured":
        return np.eye(n) + B
    if velocity != "finite_difference":
        raise ValueError(f"unknown velocity source {velocity!r}")
    half = 0.5 * period * lam * P1  # s_meas(k) = e(k) + half s_meas(k-1)
    return np.block([[np.eye(n) + B, B @ half], [np.eye(n), half]])


def spectral_radius(A: np.ndarray) -> float:
    """The largest |eigenvalue| of A, those within UNIT_TOL of 1 left out."""
    z = np.linalg.eigvals(A)
    z = z[np.abs(z - 1.0) > UNIT_TOL]
    return float(np.abs(z).max()) if z.size else 0.0


def lambda_limit(R1: np.ndarray, P1: np.ndarray, period: float, velocity: str = "measured") -> float:
    """The largest lambda for which the linearised loop is stable (inf: every lambda up to
    LAMBDA_MAX; 0: none). R1, P1: the QP's and the plant's answers per unit lambda."""
    if velocity == "measured":
        return _limit_measured(P1 - R1, period)
    lams = np.geomspace(1e-2, LAMBDA_MAX, 400)
    stable = [spectral_radius(transition(R1, P1, lam, period, velocity)) < 1.0 for lam in lams]
    if all(stable):
        return float("inf")
    first = stable.index(False)
    if first == 0:
        return 0.0
    lo, hi = lams[first - 1], lams[first]
    while hi - lo > 1e-6 * lo:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if spectral_radius(transition(R1, P1, mid, period, velocity)) < 1.0 else (lo, mid)
    return float(lo)


def constrained_inverse_inertia(M: np.ndarray, J: np.ndarray) -> np.ndarray:
    """Mc^-1 = M^-1 - M^-1 J^T (J M^-1 J^T)^-1 J M^-1: generalised force -> acceleration with J a = 0."""
    Minv = np.linalg.inv(M)
    MJ = Minv @ J.T
    return Minv - MJ @ np.linalg.solve(J @ MJ, MJ.T)


def linearise(ctrl, state, plant_model, sole_frames, torque_scale: float) -> tuple[np.ndarray, np.ndarray]:
    """(R1, P1) of `ctrl` (integral mode, awareness and lambda as configured, anti-windup off) at
    `state` (at rest, its contacts active): central differences of its command in alpha_r, one
    column per velocity coordinate; the plant `plant_model` with the soles `sole_frames` held."""
    from hrp_qp_control.robot.dynamics import RobotDynamics

    integral = ctrl.integral
    if integral.settings.anti_windup != "none":
        raise ValueError("linearise with integral.anti_windup none: the clamp is not linear")
    lam = integral.settings.lambda_decoupled if integral.mode == "decoupled" else integral.settings.lambda_passivity
    ctrl.reset(state)
    v0, q0, nv = ctrl.dyn.v.copy(), ctrl.dyn.q.copy(), ctrl.nv
    step = DELTA_NM / (lam * np.diagonal(ctrl.dyn.M))

    def command(s):
        integral.alpha_r[:] = v0 + s
        cmd = ctrl.step(state, 0.0)
        if not cmd.ok:
            raise RuntimeError(f"the QP failed at the linearisation point: {cmd.qp_status}")
        return cmd.alpha_dot_r.copy(), cmd.tau_unclipped.copy()

    R = np.zeros((nv, nv))
    dtau = np.zeros((ctrl.nj, nv))
    for i in range(nv):
        e = np.zeros(nv)
        e[i] = step[i]
        (ap, tp), (am, tm) = command(e), command(-e)
        R[:, i] = (ap - am) / (2 * step[i])
        dtau[:, i] = (tp - tm) / (2 * step[i])
    plant = RobotDynamics(plant_model)
    plant.update(q0, np.zeros(nv))
    J = np.vstack([plant.jacobian(f) for f in sole_frames])
    S = np.zeros((ctrl.nj, nv))
    S[np.arange(ctrl.nj), ctrl.act_v] = 1.0
    P = torque_scale * constrained_inverse_inertia(plant.M, J) @ S.T @ dtau
    return R / lam, P / lam


def half_sitting(desc):
    """The robot's initial state, as a scenario starts (the simulator's keyframe), at rest."""
    from sim_bridge.params import load_sim_params
    from sim_bridge.simulator import Simulator

    from hrp_qp_control.robot.state import RobotState

    s = Simulator(desc, load_sim_params()).state()
    state = RobotState(t=0.0, q=s.q, v=np.zeros_like(s.v), tau_measured=s.tau_applied, stamp=0)
    state.extras["sole_wrenches"] = s.sole_wrenches
    return state


def predicted_limits(
    setups,
    variants: dict,
    seeds,
    robot: str | None = None,
    mass_error: float | None = None,
    torque_scale: float | None = None,
) -> dict:
    """{set-up: {name: {"lambda": the smallest over the seeds' controller models (None: stable up
    to LAMBDA_MAX), "by_seed", "velocity", "dominant_joints"}}} for `variants` {name: (integral mode,
    aware or None for controller.yaml's)}; dominant_joints: those with the largest share of the
    limiting mode. Defaults: the margin's mass error and torque scale (report/runs.py)."""
    import copy

    from hrp_qp_control.controller.config import ControllerConfig
    from hrp_qp_control.controller.controller import WholeBodyController
    from hrp_qp_control.robot.description import RobotDescription
    from hrp_qp_control.robot.model import build_controller_model, joint_map

    from .report.runs import MASS_ERROR, TORQUE_SCALE
    from .setups import SETUPS

    mass_error = MASS_ERROR if mass_error is None else mass_error
    torque_scale = TORQUE_SCALE if torque_scale is None else torque_scale
    base = ControllerConfig.load("controller.yaml")
    desc = RobotDescription.load(robot or base.robot)
    state = half_sitting(desc)
    exact = build_controller_model(desc, 0.0, None)
    jm = joint_map(desc, exact)
    soles = [jm.sole_frame_ids[s] for s in base.contacts.soles]
    names = {int(v): j for v, j in zip(jm.v_idx, desc.joint_names)}
    velocities = {u: SETUPS[u].velocity for u in setups}
    out: dict = {u: {} for u in setups}
    for m, (mode, aware) in variants.items():
        by_seed: dict = {v: [] for v in set(velocities.values())}
        dominant: dict = {}
        for seed in seeds:
            cfg = copy.deepcopy(base)
            cfg.integral.mode, cfg.integral.anti_windup = mode, "none"
            setattr(cfg.integral, f"lambda_{mode}", LAMBDA_REF)
            if aware is not None:
                setattr(cfg.integral, f"aware_{mode}", aware)
            ctrl = WholeBodyController(desc, cfg, build_controller_model(desc, mass_error, seed))
            R1, P1 = linearise(ctrl, state, exact, soles, torque_scale)
            for v in by_seed:
                by_seed[v].append(lambda_limit(R1, P1, ctrl.period, v))
            if not dominant:
                dominant = _dominant(P1 - R1, names)
        for u, v in velocities.items():
            lams = by_seed[v]
            out[u][m] = {
                "lambda": _finite(min(lams)),
                "by_seed": [_finite(x) for x in lams],
                "velocity": v,
                "dominant_joints": dominant,
            }
    return out


def _dominant(G: np.ndarray, names: dict, k: int = 3) -> dict:
    """The joints with the largest components of G's eigenvector whose eigenvalue sets the limit
    with the exact velocity (the largest |mu|^2 / Re mu, or the first with Re mu <= 0), and how
    many eigenvalues share that limit (several: the joints are one of their directions)."""
    mu, W = np.linalg.eig(G)
    keep = np.abs(mu) > 1e-9 * np.abs(mu).max()
    score = np.where(mu.real > 0, np.abs(mu) ** 2 / np.maximum(mu.real, 1e-300), np.inf)
    score = np.where(keep, score, -np.inf)
    i = int(np.argmax(score))
    w = np.abs(W[:, i])
    shared = int(np.count_nonzero(np.abs(score - score[i]) <= 1e-6 * abs(score[i]))) if np.isfinite(score[i]) else 1
    return {"joints": [names.get(j, f"base[{j}]") for j in np.argsort(-w)[:k]], "modes_at_the_limit": shared}


def _finite(x: float):
    return None if not np.isfinite(x) else round(float(x), 2)
