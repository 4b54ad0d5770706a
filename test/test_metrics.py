"""Scenario metrics on synthetic records with known answers, and the kinematic replay."""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from hrp_qp_control.experiments.closed_loop import integral_torque_stats
from hrp_qp_control.experiments.metrics import (
    bowing_metrics,
    lifting_feet_metrics,
    normal_force_gap_by_phase,
    pitch_deg,
    replay,
)
from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.robot.state import mujoco_to_pinocchio
from hrp_qp_control.tasking.task_manager import ConfigurationMeasure


def test_pitch_of_a_rotation_about_y():
    assert pitch_deg(pin.rpy.rpyToMatrix(0.1, np.radians(60), -0.2)) == pytest.approx(60.0)


def test_bowing_error_is_taken_over_the_end_of_the_peak_hold():
    t = np.arange(0, 10, 0.005)
    desired = np.where((t >= 1) & (t < 6), 60.0, 0.0)
    actual = desired - np.where(t >= 5.49, 0.4, 2.0) * (desired > 0)  # 0.4 deg short in the last 0.5 s
    actual[t > 6.2] = 0.0
    m = bowing_metrics(t, desired, actual)
    assert m["chest_pitch_final_error_deg"] == pytest.approx(0.4)
    assert m["chest_pitch_max_deg"] == pytest.approx(59.6)
    assert m["chest_pitch_hold_s"] == pytest.approx(5.0, abs=0.01)


def test_lifting_feet_metrics_on_known_errors():
    n = 1000
    t = np.arange(n) * 0.01
    z = np.zeros((n, 3))
    com_act = z.copy()
    com_act[:, 0], com_act[:, 2] = 0.003, 0.5  # 3 mm off in x; z is not part of the xy error
    hand_act = z.copy()
    hand_act[-1] = [0.0, 0.004, 0.003]
    lifted = (t >= 2) & (t < 4)
    foot_act = z.copy()
    foot_act[lifted, 2] = 0.002
    foot_act[~lifted, 2] = 0.5  # errors outside the lift do not count
    fz_exp = np.full((n, 2), 500.0)
    fz_meas = fz_exp.copy()
    fz_meas[10, 0] = 2000.0  # before settling: ignored
    fz_meas[500, 1] = 380.0
    m = lifting_feet_metrics(t, z, com_act, z, hand_act, z, foot_act, lifted, fz_exp, fz_meas, settle_time=1.0)
    assert m["com_xy_rms_m"] == pytest.approx(0.003)
    assert m["right_hand_final_error_m"] == pytest.approx(0.005)
    assert m["left_foot_rms_m"] == pytest.approx(0.002)
    assert m["left_foot_lifted_s"] == pytest.approx(2.0)
    assert m["normal_force_discrepancy_max_N"] == pytest.approx(120.0)
    assert m["normal_force_discrepancy_p99_N"] == pytest.approx(0.0)  # one tick in 1800 samples


def test_force_gap_by_phase_reads_each_phase_and_its_sustained_peak():
    t = np.arange(0, 6, 0.005)
    expected = np.full((t.size, 2), 500.0)
    measured = expected.copy()
    measured[(t >= 2.5) & (t < 3.1), 0] = 200.0  # a 0.6 s gap of 300 N on the first sole in phase b
    measured[t >= 4.0, 1] = 0.0  # phase c, still running: a 500 N gap on the second sole
    measured[100, 0] = 5000.0  # one tick's impact in phase a
    phases = [("a", 0.0, 2.0), ("b", 2.0, 4.0), ("c", 4.0, None), ("never", 9.0, 10.0)]
    g = normal_force_gap_by_phase(t, expected, measured, ("left", "right"), phases)
    assert set(g) == {"a", "b", "c"}  # a phase without ticks is left out
    b = g["b"]["left"]
    assert b["mean_N"] == pytest.approx(300.0 * 0.6 / 2.0, rel=1e-9)
    assert b["peak_avg_N"] == pytest.approx(300.0)  # the 0.5 s window fits inside the 0.6 s gap
    assert 2.99 <= b["peak_avg_end_s"] < 3.1  # the first full window: ticks 2.5 to 2.995 s
    assert b["p99_N"] == pytest.approx(300.0)
    assert b["expected_mean_N"] == pytest.approx(500.0) and b["measured_mean_N"] == pytest.approx(500.0 - b["mean_N"])
    assert g["b"]["right"]["peak_avg_N"] == 0.0
    assert g["c"]["right"]["mean_N"] == pytest.approx(500.0)
    # the impact dominates the max but not the 0.5 s average (one tick in 100)
    assert g["a"]["left"]["peak_avg_N"] == pytest.approx(4500.0 / 100)


def test_slow_integral_torque_sees_through_a_dither():
    n, period = 400, 0.005
    dither = np.where(np.arange(n) % 2 == 0, 30.0, -30.0)[:, None] * np.ones((1, 3))
    fast = integral_torque_stats(dither, period)
    assert fast["integral_torque_rms_Nm"] == pytest.approx(30.0)
    assert fast["integral_torque_slow_rms_Nm"] == pytest.approx(0.0, abs=1e-9)  # 20-tick windows: +-30 cancel
    steady = integral_torque_stats(np.full((n, 3), -12.0), period)
    assert steady["integral_torque_rms_Nm"] == pytest.approx(12.0)
    assert steady["integral_torque_slow_rms_Nm"] == pytest.approx(12.0)


def test_configuration_measure_matches_mujoco_at_a_random_configuration():
    desc = RobotDescription.load()
    m = mujoco.MjModel.from_xml_path(str(desc.model_path))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, desc.initial_keyframe))
    rng = np.random.default_rng(1)
    d.qpos[7:] += rng.uniform(-0.2, 0.2, m.nq - 7)
    d.qpos[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(0.1, -0.2, 0.3)).coeffs()[[3, 0, 1, 2]]
    mujoco.mj_forward(m, d)
    q, _ = mujoco_to_pinocchio(d.qpos.copy(), d.qvel.copy())
    # q from MuJoCo is in MJCF joint order; the log holds description (motor) order
    adr = [m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in desc.joint_names]
    q_log = np.concatenate([q[:7], d.qpos[adr]])[None]
    out = replay(ConfigurationMeasure(desc), q_log, ("com", "left_hand", "chest"))
    np.testing.assert_allclose(out["com"][0][0], d.subtree_com[0], atol=1e-9)
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, desc.frames["left_hand"])
    np.testing.assert_allclose(out["left_hand"][0][0], d.site_xpos[site], atol=1e-9)
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, desc.frames["chest"])
    np.testing.assert_allclose(out["chest"][1][0], d.xmat[body].reshape(3, 3), atol=1e-9)
