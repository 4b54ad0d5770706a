"""Contacts and QP failure handling: friction pyramids, no pulling on the floor, an infeasible QP
reported with the documented safe command, and a released sole's force ramping down."""

import copy

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fixed_base_robot import FixedBaseRobot, arm_config
from hrp_qp_control.experiments.closed_loop import ClosedLoop
from hrp_qp_control.controller.constraints import GENERATORS_PER_VERTEX, pyramid_wrench_map
from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.controller.config import ControllerConfig
from hrp_qp_control.controller.reference import Constant
from sim_bridge.params import SimParams
from sim_bridge.simulator import Simulator

VERTICES = np.array([[0.125, 0.07, 0.0], [0.125, -0.07, 0.0], [-0.125, 0.07, 0.0], [-0.125, -0.07, 0.0]])


def vertex_forces(rho, mu):
    """Per-vertex force from the pyramid coefficients, via the wrench map of a single vertex."""
    G1 = pyramid_wrench_map(np.zeros((1, 3)), mu)[:3]
    return rho.reshape(-1, GENERATORS_PER_VERTEX) @ G1.T


def in_cone(forces, mu, tol):
    fn = forces[:, 2]
    ft = np.linalg.norm(forces[:, :2], axis=1)
    return bool(np.all(fn >= -tol) and np.all(ft <= mu * fn + tol))


@settings(max_examples=60, deadline=None)
@given(mu=st.floats(0.05, 1.5), rho=st.lists(st.floats(0, 1e3), min_size=16, max_size=16))
def test_any_nonnegative_rho_gives_forces_in_the_cone(mu, rho):
    rho = np.array(rho)
    f = vertex_forces(rho, mu)
    assert in_cone(f, mu, 1e-9 * (1 + rho.max()))
    # and the map's wrench is the sum of those forces and their moments about the sole centre
    W = pyramid_wrench_map(VERTICES, mu) @ rho
    np.testing.assert_allclose(W[:3], f.sum(axis=0), atol=1e-9 * (1 + rho.sum()))
    np.testing.assert_allclose(W[3:], np.cross(VERTICES, f).sum(axis=0), atol=1e-9 * (1 + rho.sum()))


def test_pyramid_edges_lie_on_the_cone():
    mu = 0.3
    f = vertex_forces(np.eye(GENERATORS_PER_VERTEX).ravel()[: GENERATORS_PER_VERTEX * GENERATORS_PER_VERTEX], mu)
    np.testing.assert_allclose(np.linalg.norm(f[:, :2], axis=1), mu * f[:, 2], rtol=1e-12)


@pytest.fixture(scope="module")
def config():
    return ControllerConfig.load()


def standing(desc, config):
    sim = Simulator(desc, SimParams())
    ctrl = WholeBodyController(desc, config)
    loop = ClosedLoop(sim, ctrl)
    loop.start()
    return sim, ctrl, loop


def test_qp_forces_stay_in_the_cone_when_tasks_ask_for_more(desc, config):
    """A CoM goal far outside the feet and a violent chest goal: the QP may not pull on the floor."""
    sim, ctrl, loop = standing(desc, config)
    c0 = ctrl.current_value("com").pos
    mu = config.contacts.friction_coefficient

    def hook(t, state, c):
        if t >= 0.05:
            c.set_reference("com", Constant(pos=c0 + np.array([0.4, -0.5, 0.0])))
            c.set_reference("base", Constant(pos=state.q[:3], rot=np.diag([1.0, -1.0, -1.0])))

    loop.run(0.3, hook=hook, stop_on_fall=False)
    assert ctrl.qp_failures == 0
    cmd = ctrl.step(loop.robot_state(), 0.3)
    assert cmd.ok
    for cols in ctrl.formulation.rho_cols.values():
        rho = cmd.rho[cols.start - ctrl.nv : cols.stop - ctrl.nv]
        assert np.all(rho >= -1e-6)
        assert in_cone(vertex_forces(rho, mu), mu, 1e-4)
    normals = loop.log.wrench_expected[:, :, 2]
    assert normals.min() >= -1e-4
    assert np.abs(loop.log.wrench_expected[:, :, :2]).max() > 10.0  # friction was used, not trivial


def test_infeasible_qp_reports_failure_and_sends_the_safe_command(tmp_path):
    arm = FixedBaseRobot(tmp_path)
    arm.set_state(arm.halfsit, np.zeros(arm.desc.nj))
    cfg = arm_config()
    cfg.failure_hold_ticks = 0  # the safe command at the first failure (the held solution: test_bounded_tick.py)
    ctrl = WholeBodyController(arm.desc, cfg)
    ctrl.reset(arm.state())
    good = None
    for _ in range(5):
        good = ctrl.step(arm.state(), 0.0)
        assert good.ok and not good.safe
        arm.apply(good.tau)
    # Speed limit ~0 with the arm falling under gravity against torque limits: no feasible acceleration.
    ctrl.joint_limits.v_max = np.full(arm.desc.nj, 1e-9)
    ctrl.formulation.tau_qp[:] = 1e-3
    cmd = ctrl.step(arm.state(), 0.025)
    assert not cmd.ok and cmd.safe
    assert cmd.qp_status != "solved" and ctrl.qp_failures == 1
    np.testing.assert_array_equal(cmd.tau, good.tau)  # documented: hold the last good torques
    np.testing.assert_array_equal(ctrl.integral.alpha_r, ctrl.dyn.v)  # integral reset
    # Non-finite measurements take the same path, without an exception.
    bad = arm.state()
    bad.v[0] = np.nan
    cmd = ctrl.step(bad, 0.03)
    assert not cmd.ok and cmd.safe and ctrl.qp_failures == 2
    np.testing.assert_array_equal(cmd.tau, good.tau)


def test_first_tick_failure_falls_back_to_gravity_torques(tmp_path):
    arm = FixedBaseRobot(tmp_path)
    arm.set_state(arm.halfsit, np.zeros(arm.desc.nj))
    cfg = arm_config()
    cfg.limits.velocity_limit = 1e-9
    cfg.limits.torque_limit_fraction = 1e-6
    ctrl = WholeBodyController(arm.desc, cfg)
    ctrl.reset(arm.state())
    cmd = ctrl.step(arm.state(), 0.0)
    assert not cmd.ok and cmd.safe
    g = ctrl.dyn.g[ctrl.act_v]
    np.testing.assert_allclose(cmd.tau, np.clip(g, -ctrl.torque_limits, ctrl.torque_limits))
    assert np.abs(g).max() > 1.0


def test_released_sole_force_ramps_to_zero(desc, config):
    cfg = copy.deepcopy(config)
    sim, ctrl, loop = standing(desc, cfg)
    rf = ctrl.current_value("right_foot").pos
    c0 = ctrl.current_value("com").pos
    release_at = 1.0
    ctrl.set_reference("com", Constant(pos=[rf[0], rf[1], c0[2]]))

    def hook(t, state, c):
        if abs(t - release_at) < 1e-9 or (t > release_at and c.contact_state("left") == "active"):
            c.set_contact("left", False)

    loop.run(release_at + cfg.contacts.release_duration + 0.3, hook=hook)
    log = loop.log
    fz = log.wrench_expected[:, log.sole_names.index("left"), 2]
    k0 = int(round(release_at / cfg.period))
    ramp_ticks = int(round(cfg.contacts.release_duration / cfg.period))
    f_start = fz[k0 - 1]
    assert f_start > 20.0  # the sole carried load when released
    steps = -np.diff(fz[k0 - 1 : k0 + ramp_ticks + 1])
    assert np.all(steps <= 1.5 * f_start / ramp_ticks)  # a ramp, no jump
    assert np.all(fz[k0 + ramp_ticks :] == 0.0)
    assert ctrl.contact_state("left") == "released" and ctrl.tasks["left_foot"].active
    assert not sim.fallen()
    # Touching down again anchors the sole, hands it back to the QP and resets the integral.
    ctrl.step(loop.robot_state(), log.t[-1] + cfg.period)
    assert np.any(ctrl.integral.alpha_r != ctrl.dyn.v)
    ctrl.set_contact("left", True)
    assert ctrl.contact_state("left") == "active" and not ctrl.tasks["left_foot"].active
    np.testing.assert_array_equal(ctrl.integral.alpha_r, ctrl.dyn.v)
