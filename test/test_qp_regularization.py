"""The QP's regularisation gamma is defined on the normalised cost (the task cost divided by its
largest curvature), on the accelerations and on the contact forces' internal part: the solution
does not change with a common factor on the task weights, and the contact-force split is the
regularised minimiser's, not wherever the solver started from."""

import copy

import numpy as np
import pytest
from proxsuite import proxqp

from hrp_qp_control.experiments.closed_loop import ClosedLoop
from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.controller.config import ControllerConfig
from sim_bridge.params import SimParams
from sim_bridge.simulator import Simulator


@pytest.fixture(scope="module")
def standing_qp(desc):
    """Two controllers, one with every task weight x10, each solving the QP of one standing state."""
    config = ControllerConfig.load()
    heavy = copy.deepcopy(config)
    for task in heavy.tasks.values():
        task.weight *= 10.0
    sim = Simulator(desc, SimParams())
    ctrl = WholeBodyController(desc, config)
    loop = ClosedLoop(sim, ctrl)
    loop.start()
    loop.run(0.2)
    state = loop.robot_state()
    ctrl_heavy = WholeBodyController(desc, heavy)
    ctrl_heavy.reset(state)
    ctrl.reset(state)
    cmds = [c.step(state, 0.2) for c in (ctrl, ctrl_heavy)]
    return ctrl, ctrl_heavy, cmds


def test_a_common_factor_on_the_task_weights_changes_nothing(standing_qp):
    ctrl, ctrl_heavy, (cmd, cmd_heavy) = standing_qp
    assert cmd.ok and cmd_heavy.ok
    H, H_heavy = ctrl.qp.problem[0], ctrl_heavy.qp.problem[0]
    np.testing.assert_allclose(H_heavy, H, rtol=1e-9, atol=1e-15)
    # the rho block is gamma P, P the projector onto the forces that leave the base's net wrench
    gamma, H_rho, D_b = ctrl.config.regularization, H[ctrl.nv :, ctrl.nv :], ctrl.formulation.D[ctrl.unact_v]
    np.testing.assert_allclose(H_rho @ H_rho, gamma * H_rho, atol=1e-12 * gamma)
    np.testing.assert_allclose(D_b @ H_rho, 0.0, atol=1e-9 * gamma * np.abs(D_b).max())
    assert np.trace(H_rho) == pytest.approx(gamma * (H_rho.shape[0] - 6))
    np.testing.assert_allclose(ctrl_heavy.qp.problem[1], ctrl.qp.problem[1], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(cmd_heavy.tau, cmd.tau, atol=1e-2)  # N m: the same QP, to the solver tolerance


def _solve(problem, x0=None):
    H, g, A, b, C, l, u, lb, ub = problem
    qp = proxqp.dense.QP(H.shape[0], A.shape[0], C.shape[0], True)
    qp.settings.eps_abs, qp.settings.eps_rel = 1e-6, 0.0
    qp.settings.max_iter, qp.settings.max_iter_in = 1000, 1500
    if x0 is not None:
        qp.settings.initial_guess = proxqp.InitialGuess.WARM_START
    qp.init(H, g, A, b, C, l, u, lb, ub)
    qp.solve(x0, None, None) if x0 is not None else qp.solve()
    assert qp.results.info.status == proxqp.QPSolverOutput.PROXQP_SOLVED
    return qp.results.x.copy()


def test_the_force_split_does_not_depend_on_the_solver_start(standing_qp):
    """Started from the solution with a third of one sole's pyramid coefficients moved onto the
    other (same total force), the solver ends at the same split within 1 % of the robot's weight."""
    ctrl, _, (cmd, _) = standing_qp
    problem = [np.array(z, copy=True) for z in ctrl.qp.problem]
    nv = ctrl.nv
    x = _solve(problem)
    left, right = (ctrl.formulation.rho_cols[s] for s in ("left", "right"))
    shifted = x.copy()
    moved = shifted[left] / 3.0
    shifted[left] -= moved
    shifted[right] += moved
    x_shifted = _solve(problem, shifted)
    wrenches = [
        {s: c.wrench(z[nv:][cols]) for (s, c), cols in zip(ctrl.soles.items(), ctrl.formulation.rho_in_rho)}
        for z in (x, x_shifted)
    ]
    weight = sum(w[2] for w in wrenches[0].values())
    assert weight > 100.0
    for s in ctrl.soles:
        assert abs(wrenches[1][s][2] - wrenches[0][s][2]) < 0.01 * weight, (s, wrenches[0][s][2], wrenches[1][s][2])
