"""Actuator model (docs/architecture.md section 6): torque scale, saturation, Table I friction, off switches.

Formula tests check Simscape's curve point by point; the pinned-base simulations check that the
simulator's implicit friction integration reaches the torques and velocities the formula predicts.
"""

from dataclasses import replace

import mujoco
import numpy as np
import pytest
import yaml

from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.runtime.resources import config_path
from sim_bridge.actuator import ActuatorModel, ActuatorParams, FrictionParams, motor_friction
from sim_bridge.params import SimParams
from sim_bridge.simulator import Simulator

TABLE_I = FrictionParams()
W_BRK = TABLE_I.breakaway_velocity


def only(**enabled):
    flags = {"enable_stribeck": False, "enable_coulomb": False, "enable_viscous": False}
    flags.update({f"enable_{k}": v for k, v in enabled.items()})
    return replace(TABLE_I, **flags)


# -- the friction curve -----------------------------------------------------------------------------
def test_breakaway_peak():
    w = np.linspace(0.0, 5 * W_BRK, 20001)
    f = motor_friction(w, TABLE_I)
    assert w[np.argmax(f)] == pytest.approx(W_BRK, rel=0.02)
    # at w_brk the Stribeck term is exactly T_brk - T_C; tanh(10) ~ 1
    expected = TABLE_I.breakaway_torque + TABLE_I.viscous_coefficient * W_BRK
    assert f.max() == pytest.approx(expected, rel=1e-4)
    assert motor_friction(np.array([W_BRK]), TABLE_I)[0] == pytest.approx(expected, rel=1e-8)


def test_coulomb_level_and_viscous_slope():
    w = np.array([20.0, 40.0])
    f = motor_friction(w, TABLE_I)
    assert f - TABLE_I.viscous_coefficient * w == pytest.approx([TABLE_I.coulomb_torque] * 2, abs=1e-12)
    assert (f[1] - f[0]) / (w[1] - w[0]) == pytest.approx(TABLE_I.viscous_coefficient, rel=1e-9)


def test_friction_is_odd_and_zero_at_rest():
    w = np.linspace(-3, 3, 101)
    assert np.allclose(motor_friction(-w, TABLE_I), -motor_friction(w, TABLE_I))
    assert motor_friction(np.zeros(1), TABLE_I)[0] == 0.0


def test_each_switch_removes_its_term():
    w = np.array([W_BRK, 20.0, 40.0])
    full = motor_friction(w, TABLE_I)
    no_stribeck = motor_friction(w, replace(TABLE_I, enable_stribeck=False))
    no_coulomb = motor_friction(w, replace(TABLE_I, enable_coulomb=False))
    no_viscous = motor_friction(w, replace(TABLE_I, enable_viscous=False))
    assert full[0] - no_stribeck[0] == pytest.approx(TABLE_I.breakaway_torque - TABLE_I.coulomb_torque, rel=1e-8)
    assert np.allclose(full[1:] - no_coulomb[1:], TABLE_I.coulomb_torque)
    assert np.allclose(full - no_viscous, TABLE_I.viscous_coefficient * w)
    assert np.all(motor_friction(w, only()) == 0.0)


def test_secant_damping_reproduces_friction():
    """The simulator's damping coefficient c times qdot is exactly N f(N qdot)."""
    desc = RobotDescription.load()
    act = ActuatorModel(ActuatorParams(), desc.gear_ratios, desc.torque_limits)
    qdot = np.random.default_rng(0).normal(scale=0.01, size=desc.nj)
    qdot[0] = 0.0
    expected = desc.gear_ratios * motor_friction(desc.gear_ratios * qdot, TABLE_I)
    assert np.allclose(act.friction_damping(qdot) * qdot, expected, rtol=1e-12, atol=1e-15)
    assert np.all(act.friction_damping(qdot) > 0)


def test_command_scale_and_saturation():
    desc = RobotDescription.load()
    cmd = 2.0 * desc.torque_limits * np.where(np.arange(desc.nj) % 2, 1, -1)
    cmd[0] = 0.5 * desc.torque_limits[0]
    full = ActuatorModel(ActuatorParams(), desc.gear_ratios, desc.torque_limits)
    out = full.motor_torque_command(cmd)
    assert out[0] == pytest.approx(0.9 * cmd[0])
    assert np.allclose(np.abs(out[1:]), 0.9 * desc.torque_limits[1:])
    no_sat = ActuatorModel(ActuatorParams(enable_saturation=False), desc.gear_ratios, desc.torque_limits)
    assert np.allclose(no_sat.motor_torque_command(cmd), 0.9 * cmd)
    ideal = ActuatorModel(ActuatorParams.ideal(), desc.gear_ratios, desc.torque_limits)
    assert np.allclose(ideal.motor_torque_command(cmd), cmd)


# -- pinned-base simulations --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def pinned(tmp_path_factory):
    """pinned(joint): the robot with its base welded to the world and every joint but `joint`
    locked (so no other joint's motion couples into it), no gravity, no contacts."""
    desc = RobotDescription.load()
    with open(config_path("robots/hrp5p_like.yaml")) as f:
        raw = yaml.safe_load(f)
    cache = {}

    def make(joint):
        if joint in cache:
            return cache[joint]
        spec = mujoco.MjSpec.from_file(str(desc.model_path))
        key = np.array(spec.key(desc.initial_keyframe).qpos)
        # the weld holds the base where the model places it: put it at the keyframe's base pose
        spec.body(desc.floating_base_body).pos = key[:3]
        spec.body(desc.floating_base_body).quat = key[3:7]
        weld = spec.add_equality()
        weld.type = mujoco.mjtEq.mjEQ_WELD
        weld.objtype = mujoco.mjtObj.mjOBJ_BODY
        weld.name1 = desc.floating_base_body
        m = mujoco.MjModel.from_xml_path(str(desc.model_path))
        for name in desc.joint_names:
            if name != joint:
                lock = spec.add_equality()
                lock.type = mujoco.mjtEq.mjEQ_JOINT
                lock.objtype = mujoco.mjtObj.mjOBJ_JOINT
                lock.name1 = name
                poly = np.zeros(len(lock.data))
                poly[0] = key[m.jnt_qposadr[m.joint(name).id]]  # joint = qpos0 (0) + poly[0]
                lock.data = poly
        spec.option.gravity = [0.0, 0.0, 0.0]
        spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
        path = tmp_path_factory.mktemp("pinned") / f"pinned_{joint}.xml"
        path.write_text(spec.to_xml())
        cache[joint] = RobotDescription.from_dict({**raw, "model": str(path)})
        return cache[joint]

    return make


def run_pinned(pinned, actuator, joint, tau, duration, start=None):
    desc = pinned(joint)
    sim = Simulator(desc, SimParams(actuator=actuator))
    j = desc.joint_names.index(joint)
    if start is not None:
        sim.mj_data.qpos[sim.mj_model.jnt_qposadr[sim.mj_model.joint(joint).id]] = start
        mujoco.mj_forward(sim.mj_model, sim.mj_data)
    cmd = np.zeros(desc.nj)
    cmd[j] = tau
    for _ in range(int(round(duration / 0.005))):
        sim.step(cmd, 5)
    return sim, j


NO_FRICTION = only()


@pytest.mark.parametrize(
    "actuator, expected_scale",
    [
        (ActuatorParams(friction=NO_FRICTION), 0.9),
        (ActuatorParams(friction=NO_FRICTION, torque_scale=0.7), 0.7),
        (ActuatorParams(friction=NO_FRICTION, enable_torque_scale=False), 1.0),
    ],
)
def test_steady_joint_torque_against_a_joint_limit(pinned, actuator, expected_scale):
    """Elbow held on its upper limit by a constant command: at rest the limit's reaction
    balances the applied joint torque, scale * command. (Friction is off here: with it, the
    continuous model's stiction holds the joint wherever it stops, and the tests below cover it.)"""
    desc = RobotDescription.load()
    upper = desc.position_limits[desc.joint_names.index("REP"), 1]
    sim, j = run_pinned(pinned, actuator, "REP", 100.0, 0.3, start=upper)
    dof = sim.mj_model.jnt_dofadr[sim.mj_model.joint("REP").id]
    assert abs(sim.mj_data.qvel[dof]) < 1e-4
    assert sim.mj_data.qfrc_constraint[dof] == pytest.approx(-expected_scale * 100.0, rel=1e-3)
    assert sim.state().tau_applied[j] == pytest.approx(expected_scale * 100.0, rel=1e-12)


def test_saturation_caps_the_steady_torque(pinned):
    desc = RobotDescription.load()
    j = desc.joint_names.index("REP")
    limit, upper = desc.torque_limits[j], desc.position_limits[j, 1]
    for saturate, expected in [(True, 0.9 * limit), (False, 0.9 * 2 * limit)]:
        actuator = ActuatorParams(friction=NO_FRICTION, enable_saturation=saturate)
        sim, _ = run_pinned(pinned, actuator, "REP", 2 * limit, 0.3, start=upper)
        dof = sim.mj_model.jnt_dofadr[sim.mj_model.joint("REP").id]
        assert -sim.mj_data.qfrc_constraint[dof] == pytest.approx(expected, rel=1e-3)


def steady_velocity(tau_joint, gear, friction, upper):
    """qdot with N f(N qdot) = tau_joint, by bisection on [0, upper] (f increasing there)."""
    lo, hi = 0.0, upper
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if gear * motor_friction(np.array([gear * mid]), friction)[0] < tau_joint:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@pytest.mark.parametrize(
    "friction",
    [TABLE_I, replace(TABLE_I, enable_stribeck=False), replace(TABLE_I, enable_coulomb=False), only(viscous=True)],
    ids=["table_I", "no_stribeck", "no_coulomb", "viscous_only"],
)
def test_sliding_velocity_matches_the_friction_curve(pinned, friction):
    """Above breakaway the joint slides at the velocity where friction balances the torque."""
    joint, cmd = "RSY", 10.0  # 9 N m after the scale; breakaway at the joint is N * 0.05 = 6 N m
    desc = RobotDescription.load()
    gear = desc.gear_ratios[desc.joint_names.index(joint)]
    sim, j = run_pinned(pinned, ActuatorParams(friction=friction), joint, cmd, 1.0)
    expected = steady_velocity(0.9 * cmd, gear, friction, upper=10.0)
    assert sim.state().v[6 + j] == pytest.approx(expected, rel=1e-2)


def test_creep_below_breakaway(pinned):
    """Below breakaway the continuous model creeps on the rising branch (w < w_brk at the motor)."""
    joint, cmd = "RSY", 5.0  # 4.5 N m < 6 N m breakaway
    desc = RobotDescription.load()
    gear = desc.gear_ratios[desc.joint_names.index(joint)]
    sim, j = run_pinned(pinned, ActuatorParams(), joint, cmd, 0.3)
    expected = steady_velocity(0.9 * cmd, gear, TABLE_I, upper=W_BRK / gear)
    assert expected < W_BRK / gear
    assert sim.state().v[6 + j] == pytest.approx(expected, rel=1e-2)


def test_without_friction_the_joint_keeps_accelerating(pinned):
    sim, j = run_pinned(pinned, ActuatorParams(friction=NO_FRICTION), "RSY", 5.0, 0.1)
    v1 = sim.state().v[6 + j]
    for _ in range(20):
        sim.step(np.eye(sim.desc.nj)[j] * 5.0, 5)
    assert sim.state().v[6 + j] > 1.5 * v1 > 0
