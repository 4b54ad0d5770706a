"""The node-level message contract without middleware: state and reference encodings round-trip
through the generated DDS message classes (CDR bytes included), sampled references reproduce the
planned trajectories on the controller's grid, the delay derating bound is right for the error
recursion, and every node answers --help."""

import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from hrp_qp_control.controller.reference import Constant
from hrp_qp_control.tasking.trajectory import LSPB, PoseLSPB
from hrp_qp_control.nodes.controller_node import tolerated_lambda
from hrp_qp_control.ros.middleware import dds_messages
from hrp_qp_control.ros import reference_topics as rt
from hrp_qp_control.ros import state_topics as st

T_NS = 5_000_000
get = dds_messages.get
MULTI = (
    get("trajectory_msgs/msg/MultiDOFJointTrajectory"),
    get("trajectory_msgs/msg/MultiDOFJointTrajectoryPoint"),
    get("geometry_msgs/msg/Transform"),
    get("geometry_msgs/msg/Twist"),
)
JT = (get("trajectory_msgs/msg/JointTrajectory"), get("trajectory_msgs/msg/JointTrajectoryPoint"))
DIAG = (
    get("diagnostic_msgs/msg/DiagnosticArray"),
    get("diagnostic_msgs/msg/DiagnosticStatus"),
    get("diagnostic_msgs/msg/KeyValue"),
)


def wire(msg):
    """Through CDR bytes, as the other process receives it."""
    return type(msg).deserialize(msg.serialize())


def test_pose_reference_round_trip_matches_the_trajectory_on_the_grid():
    rng = np.random.default_rng(3)
    R0, R1 = pin.exp3(rng.normal(size=3)), pin.exp3(rng.normal(size=3))
    t0_ns = 1_234 * T_NS
    ref = PoseLSPB(
        (np.zeros(3), R0),
        (np.array([0.1, -0.2, 0.05]), R1),
        1.0,
        t0=t0_ns * 1e-9,
        vmax=1.0,
        amax=4.0,
        wmax=4.0,
        dwmax=20.0,
    )
    task, got = rt.decode_cartesian_reference(wire(rt.cartesian_reference_msg(MULTI, "chest", ref, t0_ns, T_NS)), T_NS)
    assert task == "chest" and len(got) == 201
    for k in range(0, 201, 7):
        t = (t0_ns + k * T_NS) * 1e-9
        want, have = ref.sample(t), got.sample(t)
        np.testing.assert_allclose(have.pos, want.pos, atol=1e-12)
        np.testing.assert_allclose(have.vel, want.vel, atol=1e-12)
        np.testing.assert_allclose(have.acc, want.acc, atol=1e-12)
        np.testing.assert_allclose(have.rot, want.rot, atol=1e-12)
        np.testing.assert_allclose(have.omega, want.omega, atol=1e-12)
        np.testing.assert_allclose(have.domega, want.domega, atol=1e-12)
    after = got.sample(ref.t_end + 3.0)  # held at rest after the end
    np.testing.assert_allclose(after.pos, [0.1, -0.2, 0.05], atol=1e-12)
    np.testing.assert_allclose(after.rot, R1, atol=1e-12)
    assert not after.vel.any() and not after.omega.any() and not after.acc.any()


def test_constant_reference_is_one_sample_held():
    msg = rt.cartesian_reference_msg(MULTI, "com", Constant(pos=[0.01, 0.02, 0.8]), 7 * T_NS, T_NS)
    assert len(msg.points) == 1
    _, got = rt.decode_cartesian_reference(wire(msg), T_NS)
    np.testing.assert_array_equal(got.sample(100.0).pos, [0.01, 0.02, 0.8])


def test_posture_reference_round_trip_in_description_order():
    names = ["a", "b", "c"]
    ref = LSPB([0.0, 0.1, -0.2], [0.5, 0.1, 0.3], 0.5, t0=0.0)
    msg = rt.posture_reference_msg(JT, names, ref, 0, T_NS)
    # the receiver's description lists the joints in another order
    got = rt.decode_posture_reference(wire(msg), st.JointOrder(["c", "a", "b"]), T_NS)
    s = got.sample(0.25)
    want = ref.sample(0.25)
    np.testing.assert_allclose(s.pos, want.pos[[2, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(s.vel, want.vel[[2, 0, 1]], atol=1e-12)


def test_reference_on_another_grid_or_malformed_is_refused():
    ref = LSPB([0.0, 0.0, 0.0], [0.1, 0.0, 0.0], 0.1)
    with pytest.raises(ValueError, match="controller runs every"):
        rt.decode_cartesian_reference(rt.cartesian_reference_msg(MULTI, "com", ref, 0, 2 * T_NS), T_NS)
    msg = rt.cartesian_reference_msg(MULTI, "com", ref, 0, T_NS)
    msg.points[3].transforms[0].translation.x = float("nan")
    with pytest.raises(ValueError, match="non-finite"):
        rt.decode_cartesian_reference(msg, T_NS)
    msg.joint_names = ["com", "chest"]
    with pytest.raises(ValueError, match="one task name"):
        rt.decode_cartesian_reference(msg, T_NS)


def test_settings_round_trip_and_bad_settings():
    sent = [
        rt.Setting("contact", "left", 10 * T_NS, (("active", False),)),
        rt.Setting("gains", "chest", 3 * T_NS, (("kp", 100.0), ("kv", 20.0))),
        rt.Setting("weight", "com", 0, (("weight", 1000.0),)),
    ]
    sync = rt.Sync(final_until_ns=12 * T_NS - 1, cartesian_references=4, posture_references=1)
    got, got_sync = rt.decode_settings(wire(rt.settings_msg(DIAG, sent, 10 * T_NS, sync)))
    assert sorted(got, key=lambda s: s.key) == sorted(sent, key=lambda s: s.key)
    assert got_sync == sync
    assert rt.decode_settings(rt.settings_msg(DIAG, sent, 0))[1] is None
    bad = rt.settings_msg(DIAG, [rt.Setting("gains", "chest", 0, (("kp", float("inf")), ("kv", 1.0)))], 0)
    with pytest.raises(ValueError, match="non-finite"):
        rt.decode_settings(bad)
    bad.status[0].name = "mystery/chest"
    with pytest.raises(ValueError, match="unknown setting"):
        rt.decode_settings(bad)


def test_state_messages_round_trip_and_pairing():
    names = ["j0", "j1", "j2"]
    js = st.fill_joint_state(
        get("sensor_msgs/msg/JointState")(), 42 * T_NS, names, [0.1, 0.2, 0.3], [1.0, 2.0, 3.0], [5.0, 6.0, 7.0]
    )
    quat = np.array([0.1, -0.2, 0.3, 0.9])
    quat /= np.linalg.norm(quat)
    od = st.fill_odometry(get("nav_msgs/msg/Odometry")(), 42 * T_NS, [1.0, 2.0, 0.8], quat, [0.1, 0, 0], [0, 0, 0.2])
    pairing = st.StatePairing()
    older = st.fill_odometry(get("nav_msgs/msg/Odometry")(), 41 * T_NS, [0, 0, 0], [0, 0, 0, 1], [0] * 3, [0] * 3)
    assert pairing.add_odom(wire(older)) is None
    assert pairing.add_joints(wire(js)) is None
    pair = pairing.add_odom(wire(od))
    assert pair is not None and pairing.dropped == 1  # the unmatched older half
    state = st.robot_state(*pair, st.JointOrder(["j2", "j0", "j1"]))
    assert state.stamp == 42 * T_NS
    np.testing.assert_allclose(state.q, [1.0, 2.0, 0.8, *quat, 0.3, 0.1, 0.2])
    np.testing.assert_allclose(state.v, [0.1, 0, 0, 0, 0, 0.2, 3.0, 1.0, 2.0])
    np.testing.assert_allclose(state.tau_measured, [7.0, 5.0, 6.0])
    assert od.header.frame_id == "world" and od.child_frame_id == "base_link"
    with pytest.raises(KeyError, match="j3"):
        st.JointOrder(["j0", "j3"]).permutation(names)


@pytest.mark.parametrize("joints_first", [True, False])
def test_pairing_drops_a_dead_streams_halves_when_a_new_stream_starts(joints_first):
    """A simulator killed mid-publish leaves half a state; its restart's states must never pair with it."""
    JS, Od = get("sensor_msgs/msg/JointState"), get("nav_msgs/msg/Odometry")
    joints = lambda k, v: wire(st.fill_joint_state(JS(), k * T_NS, ["j0"], [v], [0.0], [0.0]))
    odom = lambda k: wire(st.fill_odometry(Od(), k * T_NS, [0, 0, 0.8], [0, 0, 0, 1], [0] * 3, [0] * 3))
    pairing = st.StatePairing()
    for k in range(1, 5):  # the old simulation, ticks 1..4 paired
        pairing.add_joints(joints(k, 0.0))
        assert pairing.add_odom(odom(k)) is not None
    assert pairing.add_joints(joints(5, 0.0)) is None  # then it died: tick 5's odometry never came
    dropped = pairing.dropped
    for k in range(0, 5):  # the new simulation, from t = 0
        pairing.add_joints(joints(k, 1.0))
        assert pairing.add_odom(odom(k)) is not None
    assert pairing.dropped == dropped + 1  # the dead stream's half went with the new stream's first pair
    if joints_first:
        pairing.add_joints(joints(5, 1.0))
        pair = pairing.add_odom(odom(5))
    else:  # the dead stream's joints half would complete this odometry
        pairing.add_odom(odom(5))
        pair = pairing.add_joints(joints(5, 1.0))
    assert pair is not None and list(pair[0].position) == [1.0]  # tick 5 is the new simulation's


def _decays(lam: float, delay: int, period: float, ticks: int = 400) -> bool:
    """s_{k+1} = s_k - lambda T s_{k-d}: the velocity error with d ticks between state and torque."""
    s = [1.0] * (delay + 1)
    for _ in range(ticks):
        s.append(s[-1] - lam * period * s[-1 - delay])
    return abs(s[-1]) < 1e-3 and max(abs(x) for x in s[-50:]) < 1e-3


@pytest.mark.parametrize("delay", [0, 1, 2, 3])
def test_tolerated_lambda_keeps_the_delayed_error_recursion_stable(delay):
    T = 0.005
    lam = tolerated_lambda(delay, T)
    assert _decays(lam, delay, T)
    # twice the derated value is the stability limit: just above it the error grows
    assert not _decays(2.0 * lam * 1.02, delay, T, ticks=2000)
    assert tolerated_lambda(0, T) == pytest.approx(200.0)  # the paper's lambda T = 1 without delay
    assert tolerated_lambda(1, T) == pytest.approx(100.0)
    # the paper's lambda = 200 with one tick of delay does not decay
    assert not _decays(200.0, 1, T, ticks=2000)


@pytest.mark.parametrize(
    "module",
    ["sim_bridge.bridge_node", "hrp_qp_control.nodes.controller_node", "hrp_qp_control.nodes.task_manager_node"],
)
def test_nodes_answer_help_with_their_parameters(module):
    out = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "--ros-args" in out.stdout and "use_sim_time" in out.stdout
    expected = {
        "sim_bridge.bridge_node": ["mode", "command_timeout", "actuator.torque_scale"],
        "hrp_qp_control.nodes.controller_node": ["integral.mode", "mass_error", "tasks.com.weight"],
        "hrp_qp_control.nodes.task_manager_node": ["reference_lead", "limits.com.max_velocity", "support.com_margin"],
    }[module]
    for name in expected:
        assert name in out.stdout


def test_node_refuses_a_bad_parameter_with_exit_code_2():
    from hrp_qp_control.ros.launch_support import child_env

    out = subprocess.run(
        [sys.executable, "-m", "hrp_qp_control.nodes.controller_node", "--ros-args", "-p", "integral.mode:=bogus"],
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2
    assert "integral.mode" in out.stderr and "bogus" in out.stderr
