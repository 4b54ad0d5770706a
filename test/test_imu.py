"""The robot's sensors (sim_bridge/sensors.py): a zero-noise IMU reads what MuJoCo's own gyro,
accelerometer and frame-orientation sensors read at the base link, and the noise has the
statistics of its parameters; the encoders quantise and add noise as told."""

from dataclasses import replace

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from hrp_qp_control.robot.state import mujoco_to_pinocchio
from sim_bridge.params import load_sim_params
from sim_bridge.sensors import EncoderParams, Encoders, Imu, ImuParams
from sim_bridge.simulator import Simulator

DT = 0.005


def _with_sensors(desc):
    """The robot's MJCF with MuJoCo's gyro, accelerometer and frame orientation at a site on the
    base body's origin, the Euler integrator and no joint damping (so each step's velocity change
    is its acceleration times dt, which the accelerometer reads)."""
    spec = mujoco.MjSpec.from_file(str(desc.model_path))
    base = spec.body(desc.floating_base_body)
    base.add_site(name="test_imu", pos=[0, 0, 0])
    for name, kind in (("gyro", "GYRO"), ("acc", "ACCELEROMETER"), ("quat", "FRAMEQUAT")):
        kind = getattr(mujoco.mjtSensor, f"mjSENS_{kind}")
        spec.add_sensor(name=f"test_{name}", type=kind, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="test_imu")
    m = spec.compile()
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    m.dof_damping[:] = 0.0
    return m


def _base(m, d):
    q, v = mujoco_to_pinocchio(d.qpos[:7], d.qvel[:6])
    return q, v


def test_zero_noise_imu_reads_mujocos_sensors(desc):
    m = _with_sensors(desc)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, desc.initial_keyframe))
    mujoco.mj_forward(m, d)
    imu = Imu(ImuParams.exact(), m.opt.gravity)
    rng = np.random.default_rng(1)
    steps = int(round(DT / m.opt.timestep))
    imu.read(d.time, *_base(m, d))
    worst = {"gyro": 0.0, "quat": 0.0, "acc": 0.0}
    for _ in range(60):  # 0.3 s of random joint torques: the base tumbles and the soles slide
        d.qfrc_applied[6:] = rng.normal(0.0, 40.0, m.nv - 6)
        acc_world = np.zeros(3)
        for _ in range(steps):
            mujoco.mj_step(m, d)  # its sensors are those of the state before the step
            R = pin.Quaternion(*d.sensor("test_quat").data).toRotationMatrix()  # w, x, y, z
            acc_world += (R @ d.sensor("test_acc").data + m.opt.gravity) / steps
        mujoco.mj_forward(m, d)  # the sensors at the state reached
        r = imu.read(d.time, *_base(m, d))
        R = pin.Quaternion(np.asarray(r.orientation)).toRotationMatrix()
        worst["gyro"] = max(worst["gyro"], np.abs(r.angular_velocity - d.sensor("test_gyro").data).max())
        R_mj = pin.Quaternion(*d.sensor("test_quat").data).toRotationMatrix()
        worst["quat"] = max(worst["quat"], np.abs(R - R_mj).max())
        # the accelerometer's mean over the tick, in world axes, against the steps' own readings
        worst["acc"] = max(worst["acc"], np.abs(R @ r.linear_acceleration + m.opt.gravity - acc_world).max())
    assert np.abs(d.qvel[3:6]).max() > 0.1, "the base hardly moved: the test would not test"
    assert worst["gyro"] < 1e-12 and worst["quat"] < 1e-12
    assert worst["acc"] < 1e-10


def test_simulator_imu_at_rest_reads_gravity_and_the_base_pose(desc):
    params = replace(load_sim_params(), imu=ImuParams.exact())
    sim = Simulator(desc, params)
    s = sim.state()
    r = sim.imu_reading()
    R = pin.Quaternion(s.base_quat).toRotationMatrix()
    assert np.allclose(r.orientation, s.base_quat) or np.allclose(r.orientation, -s.base_quat)
    assert np.allclose(r.linear_acceleration, R.T @ [0.0, 0.0, 9.81], atol=1e-9)
    assert sim.imu_reading() is r  # the same tick read twice: the same sample
    sim.step(np.zeros(desc.nj), 5)
    s = sim.state()
    r = sim.imu_reading()
    assert np.array_equal(r.angular_velocity, s.base_ang_vel)


def _still(imu, n, dt=DT):
    """n samples of a base at rest at the origin, upright."""
    q, v = np.array([0, 0, 1.0, 0, 0, 0, 1.0]), np.zeros(6)
    out = [imu.read(k * dt, q, v) for k in range(n)]
    return np.array([r.angular_velocity for r in out]), np.array([r.linear_acceleration for r in out]), out


def test_white_noise_has_its_density():
    p = replace(ImuParams.exact(), gyro_noise_density=2e-4, accel_noise_density=1.5e-3, seed=3)
    gyro, acc, _ = _still(Imu(p, (0, 0, -9.81)), 20001)
    gyro, acc = gyro[1:], acc[1:]  # the first sample has no white noise
    for x, density in ((gyro, 2e-4), (acc - [0, 0, 9.81], 1.5e-3)):
        assert np.allclose(x.std(axis=0), density / np.sqrt(DT), rtol=0.03)
        assert np.abs(x.mean(axis=0)).max() < 4 * density / np.sqrt(DT) / np.sqrt(len(x))
        lag1 = (x[1:] * x[:-1]).mean(axis=0) / x.var(axis=0)
        assert np.abs(lag1).max() < 0.05  # white


def test_bias_walks_at_its_rate_from_its_turn_on_spread():
    p = replace(ImuParams.exact(), gyro_bias_random_walk=3e-5, accel_bias_random_walk=2e-4, seed=5)
    gyro, acc, _ = _still(Imu(p, (0, 0, -9.81)), 20001)
    for x, walk in ((gyro, 3e-5), (acc, 2e-4)):
        steps = np.diff(x, axis=0)
        assert np.allclose(steps.std(axis=0), walk * np.sqrt(DT), rtol=0.03)
    turn_on = replace(ImuParams.exact(), gyro_bias_initial=1e-3, accel_bias_initial=0.02)
    first = np.array([_still(Imu(replace(turn_on, seed=s), (0, 0, -9.81)), 1)[0][0] for s in range(2000)])
    assert np.allclose(first.std(axis=0), 1e-3, rtol=0.06)


def test_orientation_noise_and_seeding():
    p = replace(ImuParams.exact(), orientation_noise=0.004, gyro_noise_density=1e-4, seed=7)
    *_, a = _still(Imu(p, (0, 0, -9.81)), 5000)
    angles = np.array([pin.log3(pin.Quaternion(r.orientation).toRotationMatrix()) for r in a])
    assert np.allclose(angles.std(axis=0), 0.004, rtol=0.05)
    *_, b = _still(Imu(p, (0, 0, -9.81)), 50)
    assert all(np.array_equal(x.orientation, y.orientation) for x, y in zip(a, b))  # same seed, same samples
    imu = Imu(p, (0, 0, -9.81))
    first = _still(imu, 10)[0]
    imu.reset()
    assert np.array_equal(_still(imu, 10)[0], first)


def test_encoders_quantise_and_add_noise():
    truth = np.random.default_rng(0).uniform(-1, 1, 5000)
    step = 1e-3
    q = Encoders(EncoderParams(noise=0.0, resolution=step, seed=0)).read(0.0, truth)
    assert np.allclose(np.round(q / step) * step, q)
    assert np.abs(q - truth).max() <= step / 2 + 1e-15
    noisy = Encoders(EncoderParams(noise=2e-4, resolution=0.0, seed=1))
    err = noisy.read(0.0, truth) - truth
    assert err.std() == pytest.approx(2e-4, rel=0.05)
    assert np.array_equal(noisy.read(0.0, truth) - truth, err)  # the same tick: the same reading
    exact = Encoders(EncoderParams(noise=0.0, resolution=0.0, seed=0))
    assert np.array_equal(exact.read(0.0, truth), truth)


def test_imu_message_round_trip_pairs_with_the_joints_and_bad_samples_are_refused():
    from types import SimpleNamespace as NS

    from hrp_qp_control.estimation.imu import ImuReading
    from hrp_qp_control.ros import state_topics as st
    from hrp_qp_control.ros.middleware import dds_messages
    from hrp_qp_control.ros.state_input import IMU_EXTRA, StateInput

    get = dds_messages.get
    wire = lambda m: type(m).deserialize(m.serialize())
    desc = NS(joint_names=("j0", "j1"), position_limits=np.full((2, 2), [-np.inf, np.inf]), summary=lambda: "test")
    states = StateInput(desc, joint_range_tolerance=0.2, max_joint_speed=50.0, base="imu")
    quat = np.array([0.1, -0.2, 0.3, 0.9]) / np.linalg.norm([0.1, -0.2, 0.3, 0.9])
    sent = ImuReading(0.21, quat, np.array([0.1, -0.2, 0.3]), np.array([0.5, 0.0, 9.8]))
    stamp = 210_000_000
    imu_msg = st.fill_imu(get("sensor_msgs/msg/Imu")(), stamp, sent)
    assert states.imu(wire(imu_msg)).state is None  # half a tick
    js = st.fill_joint_state(get("sensor_msgs/msg/JointState")(), stamp, ("j1", "j0"), [0.2, 0.1], [2.0, 1.0], [])
    state = states.joint_state(wire(js)).state
    got = state.extras[IMU_EXTRA]
    assert got.t == pytest.approx(0.21)
    for field in ("orientation", "angular_velocity", "linear_acceleration"):
        np.testing.assert_allclose(getattr(got, field), getattr(sent, field), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(state.q, [0, 0, 0, 0, 0, 0, 1, 0.1, 0.2])  # the base left to the estimator
    np.testing.assert_array_equal(state.v[6:], [1.0, 2.0])
    bad = wire(imu_msg)
    bad.header.frame_id = "world"
    assert "frame 'world'" in states.imu(bad).rejected
    bad = wire(imu_msg)
    bad.orientation.w = 2.0
    assert "not a unit quaternion" in states.imu(bad).rejected
    bad = wire(imu_msg)
    bad.linear_acceleration.z = float("nan")
    assert "non-finite" in states.imu(bad).rejected
    with pytest.raises(ValueError, match="base must be one of"):
        StateInput(desc, 0.2, 50.0, base="gps")
