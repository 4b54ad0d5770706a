"""Remark 2: with K = lambda M on the exact model of a fixed-base robot, V = 1/2 s^T M s decays
as exp(-2 lambda t). With a zero-order hold over T the discrete decay is (1 - lambda T)^2 per tick,
never slower than exp(-2 lambda T); the bound is checked within a small discretisation margin."""

import numpy as np
import pytest

from fixed_base_robot import FixedBaseRobot, arm_config
from hrp_qp_control.controller.controller import WholeBodyController


def lyapunov_history(robot, ctrl, s0, ticks):
    V = []
    for _ in range(ticks):
        state = robot.state()
        cmd = ctrl.step(state, state.t)
        assert cmd.ok and cmd.clipped == 0
        s = ctrl.integral.s
        V.append(0.5 * s @ ctrl.dyn.M @ s)
        robot.apply(cmd.tau)
    return np.array(V)


@pytest.fixture(scope="module")
def robot(tmp_path_factory):
    return FixedBaseRobot(tmp_path_factory.mktemp("arm"), joints=None)  # all 35 joints, base welded


@pytest.mark.parametrize("lam", [20.0, 200.0])
def test_lyapunov_decays_at_least_as_fast_as_exp_minus_2_lambda_t(robot, lam):
    rng = np.random.default_rng(1)
    robot.random_state(rng)
    ctrl = WholeBodyController(robot.desc, arm_config(mode="passivity", lambda_passivity=lam, gain="mass"))
    ctrl.reset(robot.state())
    s0 = rng.normal(0, 0.3, ctrl.nv)
    ctrl.integral.alpha_r += s0
    V = lyapunov_history(robot, ctrl, s0, ticks=40)
    t = ctrl.period * np.arange(len(V))
    bound = V[0] * np.exp(-2 * lam * t)
    assert V[0] > 1e-3
    assert np.all(V <= 1.05 * bound + 1e-6 * V[0]), np.max((V - bound) / V[0])
    assert V[-1] < 1e-3 * V[0]


def test_without_the_integral_term_s_does_not_decay(robot):
    """The decay above comes from L s: with L = 0 the same velocity error persists."""
    rng = np.random.default_rng(2)
    robot.random_state(rng, speed=0.0)
    ctrl = WholeBodyController(robot.desc, arm_config(mode="passivity", lambda_passivity=20.0))
    ctrl.reset(robot.state())
    ctrl.integral.mode = "none"
    ctrl.integral.alpha_r += rng.normal(0, 0.3, ctrl.nv)
    s_start = ctrl.integral.alpha_r - robot.state().v
    for _ in range(20):
        state = robot.state()
        cmd = ctrl.step(state, state.t)
        robot.apply(cmd.tau)
    s_end = ctrl.integral.alpha_r - robot.state().v
    assert np.linalg.norm(s_end) > 0.5 * np.linalg.norm(s_start)


def delayed_lyapunov(robot, lam, ticks=60):
    """V when each torque answers the state of one tick earlier (a realtime transport delay)."""
    rng = np.random.default_rng(1)
    robot.random_state(rng)
    ctrl = WholeBodyController(robot.desc, arm_config(mode="passivity", lambda_passivity=lam))
    ctrl.reset(robot.state())
    ctrl.integral.alpha_r += rng.normal(0, 0.3, ctrl.nv)
    previous, V = robot.state(), []
    for _ in range(ticks):
        current = robot.state()
        cmd = ctrl.step(previous, previous.t)
        s = ctrl.integral.s
        V.append(0.5 * s @ ctrl.dyn.M @ s)
        robot.apply(cmd.tau)
        previous = current
    return np.array(V)


def test_one_tick_of_delay_needs_a_derated_lambda(robot):
    """lambda T = 1 (the paper's 200 at 5 ms) is dead-beat without delay but loses its decay with
    one tick of delay (s_k+1 = s_k - lambda T s_k-1 has roots on the unit circle); lambda T = 0.5 decays."""
    paper = delayed_lyapunov(robot, 200.0)
    derated = delayed_lyapunov(robot, 100.0)
    assert paper[-10:].max() > 0.1 * paper[0]
    assert derated[-1] < 1e-4 * derated[0]
