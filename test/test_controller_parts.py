"""The controller's parts read alone: each one's arrays after a step are what its equations say,
written out here in full (the task stack's objectives, the cost (22) with the posture rows kept out
of the dense product, the constraints (32)-(33), the torque law (30)), and the solver is handed the
formulation's arrays."""

import numpy as np

from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.controller.config import ControllerConfig
from hrp_qp_control.controller.reference import Constant
from hrp_qp_control.robot.state import RobotState
from sim_bridge.params import load_sim_params
from sim_bridge.simulator import Simulator


def _stepped(desc):
    """One step of the packaged controller at the simulator's standing state, with a nonzero L s
    and a moved hand (nonzero objectives), both soles in contact."""
    ctrl = WholeBodyController(desc, ControllerConfig.load())
    s = Simulator(desc, load_sim_params()).state()
    state = RobotState(t=s.t, q=s.q, v=s.v + np.random.default_rng(3).normal(0.0, 0.05, len(s.v)))
    ctrl.reset(state)
    ctrl.integral.alpha_r += np.random.default_rng(4).normal(0.0, 0.01, ctrl.nv)
    ctrl.set_reference(
        "right_hand",
        Constant(pos=ctrl.current_value("right_hand").pos + [0.0, 0.0, 0.05], rot=ctrl.current_value("right_hand").rot),
    )
    return ctrl, ctrl.step(state, 0.0)


def test_each_part_holds_what_its_equations_say(desc):
    ctrl, cmd = _stepped(desc)
    dyn, st, form, nv = ctrl.dyn, ctrl.stack, ctrl.formulation, ctrl.nv
    # task stack: b = kp e + kv (rate_d - J alpha) + ff - drift
    b = st.kp * st.error + st.kv * (st.rate_d - st.A @ dyn.v) + st.ff - st.drift
    np.testing.assert_allclose(st.b, b, rtol=1e-12, atol=1e-12)
    # cost (22): H = A^T W^2 A / s + gamma I, g = -A^T W^2 b / s, s the task cost's largest curvature
    gamma = ctrl.config.regularization
    W2 = st.weight**2
    H_aa = st.A.T @ (W2[:, None] * st.A)
    scale = 1.0 / max(1.0, H_aa.diagonal().max())
    np.testing.assert_allclose(form.H[:nv, :nv], H_aa * scale + gamma * np.eye(nv), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(form.g[:nv], -(st.A.T @ (W2 * st.b)) * scale, rtol=1e-10, atol=1e-10)
    # the forces' block: gamma times the projector onto the null space of D_B (the internal forces)
    D_b = form.D[ctrl.unact_v]
    P = np.eye(D_b.shape[1]) - np.linalg.pinv(D_b) @ D_b
    np.testing.assert_allclose(form.H[nv:, nv:], gamma * P, rtol=1e-8, atol=1e-12)
    # underactuation (32) and torque limits (33), the QP aware of L s (passivity)
    Ls, unact, act = cmd.integral_term, ctrl.unact_v, ctrl.act_v
    nb = len(unact)
    np.testing.assert_array_equal(form.A_eq[:nb, :nv], dyn.M[unact])
    np.testing.assert_array_equal(form.A_eq[:nb, nv:], -form.D[unact])
    np.testing.assert_allclose(form.b_eq[:nb], -dyn.nle[unact] - Ls[unact])
    np.testing.assert_allclose(form.u_in[: ctrl.nj], form.tau_qp - dyn.nle[act] - Ls[act])
    # the solver got the formulation's arrays
    assert all(np.shares_memory(a, b) and a.shape == b.shape for a, b in zip(ctrl.qp.problem, form.problem()))
    # torque law (30): u = M a + C alpha + g - D rho + L s
    assert cmd.ok
    u = dyn.M @ cmd.alpha_dot_r + dyn.nle - form.D @ cmd.rho + Ls
    np.testing.assert_allclose(cmd.tau_unclipped, u[act], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(cmd.u_unactuated, u[unact], rtol=1e-12, atol=1e-9)
    tau, clipped = ctrl.torque_law.clip(u[act])
    np.testing.assert_array_equal(tau, np.clip(u[act], -ctrl.torque_limits, ctrl.torque_limits))
    assert clipped == np.count_nonzero(np.abs(u[act]) > ctrl.torque_limits)
