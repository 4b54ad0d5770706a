"""The sign of L s in (32)-(34): with an ideal actuator and the exact model, the acceleration MuJoCo
computes for the commanded torques equals eq. (31), alpha_dot_r + M^-1 L s, and the unactuated
rows of u (30) vanish. The robot is in the air (no contact forces to model), with a non-zero s.
"""

import copy

import mujoco
import numpy as np
import pytest

from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.controller.config import ControllerConfig
from hrp_qp_control.robot.state import RobotState, mujoco_to_pinocchio


@pytest.fixture(scope="module")
def base_config():
    cfg = ControllerConfig.load()
    cfg.contacts.soles = []  # in the air
    return cfg


@pytest.fixture(scope="module")
def mj(desc):
    m = mujoco.MjModel.from_xml_path(str(desc.model_path))
    d = mujoco.MjData(m)
    dofs = np.array([m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in desc.joint_names])
    return m, d, dofs


def airborne_state(mj, seed):
    m, d, _ = mj
    rng = np.random.default_rng(seed)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    d.qpos[2] = 3.0
    d.qvel[:] = rng.normal(0, 0.5, m.nv)
    mujoco.mj_forward(m, d)
    q, v = mujoco_to_pinocchio(d.qpos, d.qvel)
    return RobotState(t=0.0, q=q, v=v)


def mujoco_acceleration(mj, tau):
    """MuJoCo's qacc for joint torques tau, in pinocchio's velocity coordinates."""
    m, d, dofs = mj
    d.qfrc_applied[:] = 0.0
    d.qfrc_applied[dofs] = tau
    d.ctrl[:] = 0.0
    mujoco.mj_forward(m, d)
    R = d.xmat[1].reshape(3, 3)
    omega = d.qvel[3:6]
    v_lin = R.T @ d.qvel[:3]
    a = d.qacc.copy()
    a[:3] = R.T @ d.qacc[:3] - np.cross(omega, v_lin)
    return a


def command_with_integral_error(desc, cfg, mj, seed=0):
    ctrl = WholeBodyController(desc, cfg)
    state = airborne_state(mj, seed)
    ctrl.reset(state)
    rng = np.random.default_rng(100 + seed)
    ctrl.integral.alpha_r += rng.normal(0, 0.02, ctrl.nv)  # a velocity error s to act on
    cmd = ctrl.step(state, 0.0)
    return ctrl, cmd


CASES = [
    ("none", "mass", True),
    ("decoupled", "mass", False),  # the paper's baseline: torque only (its unactuated rows are 0)
    ("decoupled", "mass", True),
    ("passivity", "mass", True),
    ("passivity", "identity", True),
]


@pytest.mark.parametrize("contact_model", ["pyramid", "wrench"])
@pytest.mark.parametrize("mode,gain,aware", CASES)
def test_simulated_acceleration_is_eq31(desc, base_config, mj, mode, gain, aware, contact_model):
    cfg = copy.deepcopy(base_config)
    cfg.contacts.model = contact_model
    cfg.integral.mode, cfg.integral.gain = mode, gain
    cfg.integral.aware_passivity = cfg.integral.aware_decoupled = aware
    ctrl, cmd = command_with_integral_error(desc, cfg, mj)
    assert cmd.ok and cmd.clipped == 0
    if mode != "none":
        assert np.abs(cmd.integral_term).max() > 1.0  # L s is not negligible
    a_sim = mujoco_acceleration(mj, cmd.tau)
    scale = np.abs(a_sim).max()
    np.testing.assert_allclose(a_sim, cmd.predicted_acc, atol=1e-4 * scale)
    assert np.abs(cmd.u_unactuated).max() < 1e-4 * np.abs(cmd.tau).max()


def test_unaware_passivity_breaks_eq31(desc, base_config, mj):
    """The test above can fail: passivity with the QP unaware of L s leaves (L s)_B unapplied."""
    cfg = copy.deepcopy(base_config)
    cfg.integral.mode, cfg.integral.aware_passivity = "passivity", False
    ctrl, cmd = command_with_integral_error(desc, cfg, mj)
    a_sim = mujoco_acceleration(mj, cmd.tau)
    assert np.abs(cmd.u_unactuated).max() > 1.0
    assert np.abs(a_sim - cmd.predicted_acc).max() > 1e-2 * np.abs(a_sim).max()


def test_anti_windup_bounds_the_term_and_keeps_its_direction(desc, base_config, mj):
    cfg = copy.deepcopy(base_config)
    cfg.integral.mode = "passivity"
    ctrl = WholeBodyController(desc, cfg)
    state = airborne_state(mj, 3)
    ctrl.reset(state)
    s0 = np.zeros(ctrl.nv)
    s0[ctrl.act_v] = 5.0  # far beyond what the torque limits allow
    ctrl.integral.alpha_r += s0
    unbounded = ctrl.dyn.C @ s0 + cfg.integral.lambda_passivity * ctrl.dyn.M @ s0
    ctrl.step(state, 0.0)
    Ls = ctrl.integral.Ls
    ratio = np.abs(Ls[ctrl.act_v]) / ctrl.torque_limits
    assert ratio.max() == pytest.approx(cfg.integral.windup_fraction, rel=1e-9)
    cos = Ls @ unbounded / (np.linalg.norm(Ls) * np.linalg.norm(unbounded))
    assert cos == pytest.approx(1.0, abs=1e-12)
    assert ctrl.integral.windup_ticks == 1
    # alpha_r was pulled back: the stored error is the applied one (plus this tick's T * alpha_dot_r)
    s_stored = ctrl.integral.alpha_r - ctrl.period * ctrl.qp.x[: ctrl.nv] - ctrl.dyn.v
    np.testing.assert_allclose(s_stored, ctrl.integral.s, atol=1e-12)
    assert np.linalg.norm(s_stored) < np.linalg.norm(s0)


def _beyond_the_bound(desc, cfg, mj, anti_windup, mode, gain="mass"):
    """A controller whose s0 puts (L s) far beyond the bound on a few joints and well inside it on
    the others, after one tick with `anti_windup`; the unbounded L s0 and where it was beyond."""
    cfg = copy.deepcopy(cfg)
    cfg.integral.mode, cfg.integral.gain, cfg.integral.anti_windup = mode, gain, anti_windup
    ctrl = WholeBodyController(desc, cfg)
    state = airborne_state(mj, 3)
    ctrl.reset(state)
    s0 = np.zeros(ctrl.nv)
    s0[ctrl.act_v] = 1e-3
    s0[ctrl.act_v[:3]] = 5.0
    lam = cfg.integral.lambda_passivity if mode == "passivity" else cfg.integral.lambda_decoupled
    if mode == "decoupled":
        unbounded = lam * np.diagonal(ctrl.dyn.M) * s0
        unbounded[ctrl.unact_v] = 0.0
    else:
        K = ctrl.dyn.M if gain == "mass" else np.eye(ctrl.nv)
        unbounded = ctrl.dyn.C @ s0 + lam * K @ s0
    ctrl.integral.alpha_r += s0
    bound = cfg.integral.windup_fraction * ctrl.torque_limits
    beyond = np.abs(unbounded[ctrl.act_v]) > bound
    assert 0 < beyond.sum() < len(beyond)  # some joints beyond, most within
    assert ctrl.step(state, 0.0).ok
    return ctrl, unbounded, beyond, bound


@pytest.mark.parametrize("mode,gain", [("decoupled", "mass"), ("passivity", "mass"), ("passivity", "identity")])
def test_per_joint_anti_windup_clamps_only_the_joints_beyond_the_bound(desc, base_config, mj, mode, gain):
    ctrl, unbounded, beyond, bound = _beyond_the_bound(desc, base_config, mj, "per_joint", mode, gain)
    integral = ctrl.integral
    Ls = integral.Ls[ctrl.act_v]
    np.testing.assert_allclose(np.abs(Ls[beyond]), bound[beyond], rtol=1e-12)
    np.testing.assert_array_equal(np.sign(Ls[beyond]), np.sign(unbounded[ctrl.act_v][beyond]))
    np.testing.assert_allclose(Ls[~beyond], unbounded[ctrl.act_v][~beyond], rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(integral.s[ctrl.unact_v], 0.0)  # the base's error kept (it was 0)
    # s back-calculated: the stored error gives the clamped term through the same gain
    if mode == "decoupled":
        again = ctrl.config.integral.lambda_decoupled * np.diagonal(ctrl.dyn.M) * integral.s
        again[ctrl.unact_v] = 0.0
    else:
        K = ctrl.dyn.M if gain == "mass" else np.eye(ctrl.nv)
        again = ctrl.dyn.C @ integral.s + ctrl.config.integral.lambda_passivity * K @ integral.s
    np.testing.assert_allclose(again, integral.Ls, atol=1e-9 * np.abs(integral.Ls).max())
    s_stored = integral.alpha_r - ctrl.period * ctrl.qp.x[: ctrl.nv] - ctrl.dyn.v
    np.testing.assert_allclose(s_stored, integral.s, atol=1e-12)
    assert integral.windup_ticks == integral.over_bound_ticks == 1


def test_vector_anti_windup_shrinks_every_joint_and_none_leaves_the_term_unbounded(desc, base_config, mj):
    ctrl, unbounded, beyond, bound = _beyond_the_bound(desc, base_config, mj, "vector", "decoupled")
    Ls = ctrl.integral.Ls[ctrl.act_v]
    ratio = np.max(np.abs(unbounded[ctrl.act_v]) / bound)
    np.testing.assert_allclose(Ls, unbounded[ctrl.act_v] / ratio, rtol=1e-12)  # the joints within shrink too
    ctrl, unbounded, beyond, bound = _beyond_the_bound(desc, base_config, mj, "none", "decoupled")
    np.testing.assert_allclose(ctrl.integral.Ls, unbounded, rtol=1e-12)
    assert ctrl.integral.windup_ticks == 0 and ctrl.integral.over_bound_ticks == 1 and not ctrl.integral.saturated


def test_mode_switch_resets_the_integral(desc, base_config, mj):
    cfg = copy.deepcopy(base_config)
    ctrl, _ = command_with_integral_error(desc, cfg, mj)
    ctrl.set_mode("decoupled")
    np.testing.assert_array_equal(ctrl.integral.alpha_r, ctrl.dyn.v)
    with pytest.raises(ValueError):
        ctrl.set_mode("bogus")
