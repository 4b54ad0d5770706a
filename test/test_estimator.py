"""The kinematic-inertial estimator (estimation/kinematic_inertial.py) against closed forms and
against the simulator's truth: a free fall integrates gravity, a constant gyro bias is found, a
zero-noise IMU gives the simulated base back, and a noisy one stays within a few mrad and mm while
the robot bows (where the accelerometer alone would mistake the motion for tilt)."""

import json
from dataclasses import asdict, replace

import numpy as np
import pinocchio as pin
import pytest

from hrp_qp_control.cli import main as hrpqp
from hrp_qp_control.controller.config import ControllerConfig
from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.estimation.errors import estimation_errors
from hrp_qp_control.estimation.imu import ImuReading
from hrp_qp_control.estimation.kinematic_inertial import EstimatorSettings, KinematicInertialEstimator
from hrp_qp_control.experiments.closed_loop import ClosedLoop
from hrp_qp_control.experiments.scenario_runner import ScenarioHook
from hrp_qp_control.robot.model import build_controller_model, start_configuration
from hrp_qp_control.robot.state import RobotState
from sim_bridge.params import load_sim_params
from sim_bridge.sensors import ImuParams
from sim_bridge.simulator import Simulator

T = 0.005
UPRIGHT = np.array([0.0, 0.0, 0.0, 1.0])


@pytest.fixture(scope="module")
def model(desc):
    return build_controller_model(desc)


def _joints(desc, model):
    q0 = start_configuration(desc, model)
    return RobotState(t=0.0, q=q0, v=np.zeros(model.nv))


def test_free_fall_integrates_gravity(desc, model):
    est = KinematicInertialEstimator(desc, model)
    est.reset(0.0, UPRIGHT, [0.0, 0.0, 1.0])
    state = _joints(desc, model)
    n = 100
    for k in range(n + 1):
        imu = ImuReading(k * T, UPRIGHT, np.zeros(3), np.zeros(3))  # falling: no specific force
        out = est.update(replace(state, t=k * T), imu, contacts=())
    t = n * T
    assert out.v[:3] == pytest.approx([0.0, 0.0, -9.81 * t], abs=1e-9)
    # the explicit Euler sum of v: -g T^2 n (n + 1) / 2, against -g t^2 / 2 for the exact fall
    assert out.q[2] == pytest.approx(1.0 - 9.81 * T * T * n * (n + 1) / 2, abs=1e-9)
    assert out.q[3:7] == pytest.approx(UPRIGHT)


def test_a_constant_gyro_bias_is_found_from_gravity_and_the_soles(desc, model):
    est = KinematicInertialEstimator(desc, model)
    R = pin.utils.rpyToMatrix(0.02, -0.03, 0.4)
    quat = pin.Quaternion(R).coeffs()
    est.reset(0.0, quat, [0.0, 0.0, 0.8])
    bias = np.array([0.004, -0.006, 0.003])
    state = _joints(desc, model)
    soles = tuple(desc.soles)
    for k in range(int(60.0 / T)):
        imu = ImuReading(k * T, quat, bias, R.T @ [0.0, 0.0, 9.81])
        out = est.update(replace(state, t=k * T), imu, soles)
    assert est.gyro_bias == pytest.approx(bias, abs=2e-5)
    errors = estimation_errors(
        np.array([np.concatenate([[0, 0, 0.8], quat])]), np.zeros((1, 6)), out.q[None, :7], out.v[None, :6]
    )
    assert errors["tilt_rad"]["max"] < 1e-4 and errors["yaw_rad"]["max"] < 1e-3
    assert np.abs(out.v[:6]).max() < 1e-4  # at rest: no velocity, the gyro's bias removed


def test_estimation_errors_closed_forms():
    q = np.zeros((2, 7))
    q[:, 6] = 1.0
    q_hat = q.copy()
    q_hat[:, 2] = [0.01, -0.02]
    q_hat[:, 3:7] = pin.Quaternion(pin.utils.rpyToMatrix(0.0, 0.03, 0.2)).coeffs()
    v, v_hat = np.zeros((2, 6)), np.zeros((2, 6))
    v_hat[:, 0] = 0.1  # base axes: yawed 0.2 rad, pitched 0.03
    err = estimation_errors(q, v, q_hat, v_hat)
    assert err["tilt_rad"]["max"] == pytest.approx(0.03, rel=1e-9)
    assert err["height_m"] == pytest.approx({"rms": np.sqrt((0.01**2 + 0.02**2) / 2), "max": 0.02})
    assert err["linear_velocity_m_s"]["max"] == pytest.approx(0.1)
    assert err["yaw_rad"]["max"] == pytest.approx(0.2, rel=1e-9)


def _run(desc, scenario, duration, imu: ImuParams, mass_error=0.0):
    """The controller on the truth, the estimator beside it fed with the simulator's IMU; returns
    the truth's and the estimate's (q, v) and the raw accelerometer's tilt error per tick."""
    model = build_controller_model(desc, mass_error, 0)
    cfg = ControllerConfig.load()
    ctrl = WholeBodyController(desc, cfg, model)
    sim = Simulator(desc, replace(load_sim_params(), imu=imu))
    loop = ClosedLoop(sim, ctrl)
    est = KinematicInertialEstimator(desc, model, cfg.estimator)
    first = sim.imu_reading()
    est.reset(0.0, first.orientation, start_configuration(desc, model)[:3], first.linear_acceleration)
    inner = ScenarioHook(loop, scenario) if scenario != "stand" else None
    rows: list = []

    def hook(t, state, c):
        reading = sim.imu_reading()
        contacts = [n for n, s in c.soles.items() if s.state != "released"]
        out = est.update(state, reading, contacts)
        R = pin.Quaternion(state.q[3:7]).toRotationMatrix()
        f = reading.linear_acceleration
        raw_tilt = np.arccos(np.clip(f @ R.T[:, 2] / np.linalg.norm(f), -1, 1))
        rows.append((state.q, state.v, out.q, out.v, raw_tilt))
        if inner is not None:
            inner(t, state, c)

    summary = loop.run(duration, hook=hook)
    assert summary["completed"]
    q, v, q_hat, v_hat, raw = (np.array(x) for x in zip(*rows))
    return estimation_errors(q, v, q_hat, v_hat), raw


def test_zero_noise_imu_gives_the_simulated_base_back(desc):
    err, _ = _run(desc, "stand", 1.0, ImuParams.exact())
    assert err["tilt_rad"]["max"] < 1e-5 and err["yaw_rad"]["max"] < 1e-4
    assert err["height_m"]["max"] < 1e-5 and err["horizontal_position_m"]["max"] < 1e-5
    assert err["linear_velocity_m_s"]["max"] < 1e-4


@pytest.mark.slow
def test_noisy_imu_while_bowing_and_the_accelerometer_alone(desc):
    # The bow's start shakes the soles on their soft contact (they are not still for ~0.5 s):
    # measured 2.0 mrad of tilt, 1.6 mm of height at most, while the accelerometer's direction
    # was 0.8 rad off the truth.
    exact, raw = _run(desc, "bowing", 4.0, ImuParams.exact(), mass_error=0.10)
    assert exact["tilt_rad"]["max"] < 5e-3 and exact["tilt_rad"]["rms"] < 1e-3
    assert exact["height_m"]["max"] < 5e-3 and exact["linear_velocity_m_s"]["rms"] < 1e-2
    assert raw.max() > 50 * exact["tilt_rad"]["max"]  # the motion, read by the accelerometer as tilt
    noisy, _ = _run(desc, "bowing", 4.0, load_sim_params().imu, mass_error=0.10)
    assert noisy["tilt_rad"]["rms"] < 5e-3 and noisy["height_m"]["rms"] < 2e-3
    assert noisy["linear_velocity_m_s"]["rms"] < 1e-2


def test_settings_are_the_parameters():
    cfg = ControllerConfig.from_dict({"state_source": "estimated", "estimator": {"yaw_gain": 0.5}})
    assert cfg.state_source == "estimated"
    assert cfg.estimator == replace(EstimatorSettings(), yaw_gain=0.5)
    with pytest.raises(Exception, match="state_source"):
        ControllerConfig.from_dict({"state_source": "odometry"})


def test_reset_takes_the_tilt_from_the_accelerometer_and_the_heading_from_the_orientation(desc, model):
    est = KinematicInertialEstimator(desc, model)
    R_true = pin.utils.rpyToMatrix(0.05, -0.02, 0.7)
    R_imu = R_true @ pin.exp3(np.array([0.01, -0.008, 0.0]))  # its orientation output tilted off
    est.reset(0.0, pin.Quaternion(R_imu).coeffs(), [0, 0, 0.8], R_true.T @ [0.0, 0.0, 9.81])
    assert est.R.T @ [0, 0, 1] == pytest.approx(R_true.T @ [0, 0, 1], abs=1e-12)
    assert np.arctan2(est.R[1, 0], est.R[0, 0]) == pytest.approx(0.7, abs=2e-3)


def test_the_closed_loop_on_the_estimate_feeds_it_and_logs_the_truth(desc):
    cfg = ControllerConfig.load()
    cfg.state_source = "estimated"
    model = build_controller_model(desc, 0.10, 0)
    ctrl = WholeBodyController(desc, cfg, model)
    sim = Simulator(desc, load_sim_params())  # the default IMU noise
    loop = ClosedLoop(sim, ctrl)
    fed: list = []
    step = ctrl.step
    ctrl.step = lambda state, t: (fed.append((state.q.copy(), sim.state().q.copy())), step(state, t))[1]
    summary = loop.run(1.0)
    assert summary["completed"] and summary["state_source"] == "estimated"
    read, truth = (np.array(x) for x in zip(*fed))
    assert np.array_equal(read[:, :7], loop.log.base_estimate[:, :7])  # the controller read the estimate
    assert np.abs(read[:, :7] - truth[:, :7]).max() > 1e-4  # which is not the truth
    assert np.array_equal(loop.log.q, truth)  # the log keeps the true configuration
    err = summary["estimation_error"]
    assert set(err) >= {"tilt_rad", "height_m", "linear_velocity_m_s"}
    assert 0 < err["tilt_rad"]["rms"] < 5e-3 and 0 < err["height_m"]["max"] < 2e-3
    assert summary["imu"] == asdict(sim.params.imu)
    with pytest.raises(ValueError, match="state source"):
        ClosedLoop(sim, ctrl, state_source="odometry")


def test_simulate_runs_on_the_estimate(tmp_path, capsys):
    out = tmp_path / "stand.json"
    args = ["simulate", "stand", "--duration", "0.5", "--state-source", "estimated", "--no-progress"]
    assert hrpqp([*args, "--json", str(out)]) == 0
    summary = json.loads(out.read_text())
    assert summary["state_source"] == "estimated" and summary["completed"]
    assert summary["estimation_error"]["height_m"]["rms"] > 0
    assert "estimated base: tilt RMS" in capsys.readouterr().err


def test_the_estimated_set_up_is_table2_fd_on_the_estimate(tmp_path):
    from hrp_qp_control.experiments.setups import SETUPS

    fd, est = SETUPS["table2_fd"], SETUPS["table2_fd_estimated"]
    assert (est.contact_model, est.physics_dt, est.velocity) == (fd.contact_model, fd.physics_dt, fd.velocity)
    assert (fd.state_source, est.state_source) == ("ground_truth", "estimated")
    out = tmp_path / "s.json"
    assert (
        hrpqp(
            [
                "simulate",
                "stand",
                "--duration",
                "0.3",
                "--setup",
                "table2_fd_estimated",
                "--no-progress",
                "--json",
                str(out),
            ]
        )
        == 0
    )
    summary = json.loads(out.read_text())
    assert summary["setup"] == "table2_fd_estimated" and summary["state_source"] == "estimated"


def test_the_reports_estimation_section():
    from hrp_qp_control.experiments.report.estimation_table import estimation_section

    assert estimation_section([{"name": "a"}]) == []
    e = {k: {"rms": 0.001, "max": 0.002} for k in ("tilt_rad", "height_m", "linear_velocity_m_s", "yaw_rad")}
    lines = estimation_section([{"name": "a"}, {"name": "b", "estimation_error": e, "imu": asdict(ImuParams())}])
    assert "| b | 1.00 / 2.00 | 1.00 / 2.00 | 1.0 / 2.0 | 1.00 / 2.00 |" in lines
    assert not any(line.startswith("| a |") for line in lines)
    assert any(line.startswith("IMU: gyro 0.00017 rad/s/sqrt(Hz)") for line in lines)
