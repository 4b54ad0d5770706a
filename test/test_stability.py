"""The linearised integral loop's stability limit: on small systems whose limit is known in closed
form, then on the robot against limits computed independently (pinocchio directly)."""

import copy

import numpy as np
import pinocchio as pin
import pytest

from hrp_qp_control.controller.config import ControllerConfig
from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.experiments.stability import (
    constrained_inverse_inertia,
    half_sitting,
    lambda_limit,
    linearise,
    spectral_radius,
    transition,
)
from hrp_qp_control.robot.model import build_controller_model, joint_map

T = 0.005


@pytest.mark.parametrize("velocity", ["measured", "finite_difference"])
def test_a_diagonal_loop_is_stable_below_2_over_T_mu(velocity):
    """s_i(k+1) = (1 - lambda T mu_i) s_i(k): lambda < 2 / (T max mu). With finite differences each
    mode's characteristic polynomial is z^2 - (1 - g/2) z + g/2 (g = lambda T mu), whose roots
    leave the unit circle at g = 2 too (as a complex pair, not at -1)."""
    mu = np.array([0.5, 7.7, 3.0, 0.0])  # the last: a direction the loop does not drive
    limit = lambda_limit(np.zeros((4, 4)), np.diag(mu), T, velocity)
    assert limit == pytest.approx(2 / (T * 7.7), rel=1e-5)
    assert spectral_radius(transition(np.zeros((4, 4)), np.diag(mu), 0.99 * limit, T, velocity)) < 1
    assert spectral_radius(transition(np.zeros((4, 4)), np.diag(mu), 1.01 * limit, T, velocity)) > 1


def test_a_qp_that_answers_moves_the_limit_with_it():
    """R1 = r I (the QP's reference acceleration follows s): mu = p - r."""
    assert lambda_limit(-2.0 * np.eye(2), np.eye(2), T) == pytest.approx(2 / (T * 3.0))
    assert lambda_limit(np.eye(2), np.eye(2), T) == float("inf")  # nothing left to act on s


def test_complex_modes_measured_and_by_finite_differences():
    a, b = 2.0, 3.0
    G = np.array([[a, -b], [b, a]])  # mu = a +- ib
    assert lambda_limit(np.zeros((2, 2)), G, T) == pytest.approx(2 * a / (T * (a * a + b * b)))
    fd = lambda_limit(np.zeros((2, 2)), G, T, "finite_difference")

    def largest_root(lam):
        g = lam * T * (a + 1j * b)
        return np.abs(np.roots([1.0, -(1 - g / 2), g / 2])).max()

    assert largest_root(fd * (1 - 1e-4)) < 1 < largest_root(fd * (1 + 1e-4))


def test_a_mode_pushed_the_wrong_way_is_unstable_at_every_lambda():
    assert lambda_limit(np.zeros((2, 2)), np.diag([5.0, -0.01]), T) == 0.0
    assert lambda_limit(np.zeros((2, 2)), np.diag([5.0, -0.01]), T, "finite_difference") == 0.0


@pytest.fixture(scope="module")
def robot(desc):
    exact = build_controller_model(desc, 0.0, None)
    jm = joint_map(desc, exact)
    return desc, half_sitting(desc), exact, [jm.sole_frame_ids[s] for s in ("left", "right")]


def _controller(desc, mode, aware, lam, mass_error=0.0, seed=None):
    cfg = copy.deepcopy(ControllerConfig.load("controller.yaml"))
    cfg.integral.mode, cfg.integral.anti_windup = mode, "none"
    setattr(cfg.integral, f"lambda_{mode}", lam)
    setattr(cfg.integral, f"aware_{mode}", aware)
    return WholeBodyController(desc, cfg, build_controller_model(desc, mass_error, seed))


def test_passivity_in_the_qp_on_the_exact_plant_is_stable_below_2_over_T(robot):
    """Exact model, full torque, exact velocity: the plant does what the QP predicts,
    s(k+1) = (1 - lambda T) s(k). (With finite differences P, not only P - R, enters: no closed form.)"""
    desc, state, exact, soles = robot
    ctrl = _controller(desc, "passivity", True, 100.0)
    R1, P1 = linearise(ctrl, state, exact, soles, torque_scale=1.0)
    np.testing.assert_allclose(P1 - R1, np.eye(ctrl.nv), atol=2e-4)
    assert lambda_limit(R1, P1, T) == pytest.approx(2 / T, rel=1e-3)


def test_decoupled_outside_the_qp_is_the_constrained_inverse_inertia_times_diag_M(robot):
    """The QP does not answer L s (R1 = 0); the plant's answer is 0.9 Mc^-1 S^T S diag(M_model),
    here from pinocchio directly: the model's crba, the exact model's sole Jacobians."""
    desc, state, exact, soles = robot
    ctrl = _controller(desc, "decoupled", False, 30.0, mass_error=0.1, seed=0)
    R1, P1 = linearise(ctrl, state, exact, soles, torque_scale=0.9)
    assert np.abs(R1).max() < 1e-6
    q = ctrl.dyn.q.copy()
    data = exact.createData()
    M = pin.crba(exact, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    pin.computeJointJacobians(exact, data, q)
    pin.updateFramePlacements(exact, data)
    J = np.vstack([pin.getFrameJacobian(exact, data, f, pin.LOCAL_WORLD_ALIGNED) for f in soles])
    model = ctrl.dyn.model
    M_model = pin.crba(model, model.createData(), q)
    S = np.zeros((ctrl.nj, ctrl.nv))
    S[np.arange(ctrl.nj), ctrl.act_v] = 1.0
    expected = 0.9 * constrained_inverse_inertia(M, J) @ S.T @ S @ np.diag(np.diagonal(M_model))
    np.testing.assert_allclose(P1, expected, atol=1e-6 * np.abs(expected).max())
    limit = lambda_limit(R1, P1, T)
    mu = np.linalg.eigvals(expected)
    assert limit == pytest.approx(2 / (T * np.abs(mu).max()), rel=1e-4)  # the largest mu is real


def test_the_qp_answers_linearly_in_lambda(robot):
    """What the prediction rests on: R and P per unit lambda do not depend on lambda."""
    desc, state, exact, soles = robot
    a = linearise(_controller(desc, "passivity", True, 50.0), state, exact, soles, 0.9)
    b = linearise(_controller(desc, "passivity", True, 300.0), state, exact, soles, 0.9)
    for x, y in zip(a, b):
        np.testing.assert_allclose(x, y, atol=1e-5 * np.abs(y).max())
