"""The node-level message contract without middleware: state and reference encodings round-trip
through the generated DDS message classes (CDR bytes included), sampled references reproduce the
planned trajectories on the controller's grid, the delay derating bound is right for the error
recursion, and every node answers --help."""

import subprocess
import sys
from types import SimpleNamespace as NS

import numpy as np
import pinocchio as pin
import pytest

from hrp_qp_control.controller.reference import Constant
from hrp_qp_control.tasking.trajectory import LSPB, PoseLSPB
from hrp_qp_control.controller.integral import tolerated_lambda
from hrp_qp_control.ros.middleware import dds_messages
from hrp_qp_control.ros import reference_topics as rt
from hrp_qp_control.ros import state_topics as st
from hrp_qp_control.ros.state_input import JointMap, JointSetMismatch, StateInput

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
    task, got = rt.decode_cartesian_reference(rt.cartesian_reference_bytes("chest", ref, t0_ns, T_NS), T_NS)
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
    data = rt.cartesian_reference_bytes("com", Constant(pos=[0.01, 0.02, 0.8]), 7 * T_NS, T_NS)
    assert len(MULTI[0].deserialize(data).points) == 1
    _, got = rt.decode_cartesian_reference(data, T_NS)
    assert len(got) == 1
    np.testing.assert_array_equal(got.sample(100.0).pos, [0.01, 0.02, 0.8])


def test_posture_reference_round_trip_in_description_order():
    names = ["a", "b", "c"]
    ref = LSPB([0.0, 0.1, -0.2], [0.5, 0.1, 0.3], 0.5, t0=0.0)
    data = rt.posture_reference_bytes(names, ref, 0, T_NS)
    # the receiver's description lists the joints in another order
    got = rt.decode_posture_reference(data, JointMap(["c", "a", "b"]), T_NS)
    s = got.sample(0.25)
    want = ref.sample(0.25)
    np.testing.assert_allclose(s.pos, want.pos[[2, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(s.vel, want.vel[[2, 0, 1]], atol=1e-12)


def test_reference_on_another_grid_or_malformed_is_refused():
    ref = LSPB([0.0, 0.0, 0.0], [0.1, 0.0, 0.0], 0.1)
    with pytest.raises(ValueError, match="controller runs every"):
        rt.decode_cartesian_reference(rt.cartesian_reference_bytes("com", ref, 0, 2 * T_NS), T_NS)
    msg = MULTI[0].deserialize(rt.cartesian_reference_bytes("com", ref, 0, T_NS))
    msg.points[3].transforms[0].translation.x = float("nan")
    with pytest.raises(ValueError, match="non-finite"):
        rt.decode_cartesian_reference(msg.serialize(), T_NS)
    msg.joint_names = ["com", "chest"]
    with pytest.raises(ValueError, match="one task name"):
        rt.decode_cartesian_reference(msg.serialize(), T_NS)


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


def _state_input(names, robot="robot test"):
    nj = len(names)
    desc = NS(joint_names=tuple(names), position_limits=np.full((nj, 2), [-np.inf, np.inf]), summary=lambda: robot)
    return StateInput(desc, joint_range_tolerance=0.2, max_joint_speed=50.0)


def test_state_messages_round_trip_and_pairing():
    names = ["j0", "j1", "j2"]
    js = st.fill_joint_state(
        get("sensor_msgs/msg/JointState")(), 42 * T_NS, names, [0.1, 0.2, 0.3], [1.0, 2.0, 3.0], [5.0, 6.0, 7.0]
    )
    quat = np.array([0.1, -0.2, 0.3, 0.9])
    quat /= np.linalg.norm(quat)
    od = st.fill_odometry(get("nav_msgs/msg/Odometry")(), 42 * T_NS, [1.0, 2.0, 0.8], quat, [0.1, 0, 0], [0, 0, 0.2])
    states = _state_input(["j2", "j0", "j1"])  # the receiver's robot lists the joints in another order
    older = st.fill_odometry(get("nav_msgs/msg/Odometry")(), 41 * T_NS, [0, 0, 0], [0, 0, 0, 1], [0] * 3, [0] * 3)
    assert states.odometry(wire(older)).state is None
    assert states.joint_state(wire(js)).state is None
    arrival = states.odometry(wire(od))
    assert arrival.state is not None and not arrival.new_simulation
    assert states.pairing.dropped == 1  # the unmatched older half
    state = arrival.state
    assert state.stamp == 42 * T_NS and state.t == pytest.approx(0.21)
    np.testing.assert_array_equal(state.q, [1.0, 2.0, 0.8, *quat, 0.3, 0.1, 0.2])
    np.testing.assert_array_equal(state.v, [0.1, 0, 0, 0, 0, 0.2, 3.0, 1.0, 2.0])
    np.testing.assert_array_equal(state.tau_measured, [7.0, 5.0, 6.0])
    assert od.header.frame_id == "world" and od.child_frame_id == "base_link"
    with pytest.raises(JointSetMismatch, match="missing: 'j3'"):
        JointMap(["j0", "j1", "j2", "j3"]).permutation(names)


def test_state_input_rejects_once_counts_and_sees_a_new_simulation():
    JS, Od = get("sensor_msgs/msg/JointState"), get("nav_msgs/msg/Odometry")
    joints = lambda k, names=("j0",): wire(
        st.fill_joint_state(JS(), k * T_NS, names, [0.0] * len(names), [0.0] * len(names), [])
    )
    odom = lambda k: wire(st.fill_odometry(Od(), k * T_NS, [0, 0, 0.8], [0, 0, 0, 1], [0] * 3, [0] * 3))
    states = _state_input(["j0"], robot="robot one")
    for k in (1, 2):
        states.joint_state(joints(k))
        assert states.odometry(odom(k)).state.stamp == k * T_NS
    bad = odom(3)
    bad.twist.twist.angular.x = float("nan")
    arrival = states.odometry(bad)
    assert arrival.state is None and arrival.stamp == 3 * T_NS and "non-finite" in arrival.rejected
    assert states.rejects.total == 1 and states.rejects.by_topic[st.ODOM] == 1
    states.joint_state(joints(0))  # a restarted simulator: its first state is before the last one
    arrival = states.odometry(odom(0))
    assert arrival.state.stamp == 0 and arrival.new_simulation
    states.joint_state(joints(1))
    assert not states.odometry(odom(1)).new_simulation
    # another robot's joint states are only rejections while the robot's have arrived
    assert not any(states.joint_state(joints(2, ("x0",))).robot_mismatch for _ in range(5))
    assert states.robot_mismatch is None and states.rejects.by_topic[st.JOINT_STATES] == 5


def test_another_robots_joint_states_are_said_once():
    JS = get("sensor_msgs/msg/JointState")
    states = _state_input(["j0", "j1"], robot="robot one")
    other = wire(st.fill_joint_state(JS(), 0, ["x0", "x1"], [0.0] * 2, [0.0] * 2, []))
    said = [states.joint_state(other).robot_mismatch for _ in range(5)]
    assert said == [False, False, True, False, False]
    assert states.robot_mismatch.startswith("the simulator's joints are not those of robot one: unknown joint(s)")


@pytest.mark.parametrize("joints_first", [True, False])
def test_pairing_drops_a_dead_streams_halves_when_a_new_stream_starts(joints_first):
    """A simulator killed mid-publish leaves half a state; its restart's states must never pair with it."""
    JS, Od = get("sensor_msgs/msg/JointState"), get("nav_msgs/msg/Odometry")
    joints = lambda k, v: wire(st.fill_joint_state(JS(), k * T_NS, ["j0"], [v], [0.0], [0.0]))
    odom = lambda k: wire(st.fill_odometry(Od(), k * T_NS, [0, 0, 0.8], [0, 0, 0, 1], [0] * 3, [0] * 3))
    states = _state_input(["j0"])
    for k in range(1, 5):  # the old simulation, ticks 1..4 paired
        states.joint_state(joints(k, 0.0))
        assert states.odometry(odom(k)).state is not None
    assert states.joint_state(joints(5, 0.0)).state is None  # then it died: tick 5's odometry never came
    dropped = states.pairing.dropped
    for k in range(0, 5):  # the new simulation, from t = 0
        states.joint_state(joints(k, 1.0))
        assert states.odometry(odom(k)).state is not None
    assert states.pairing.dropped == dropped + 1  # the dead stream's half went with the new stream's first pair
    if joints_first:
        states.joint_state(joints(5, 1.0))
        state = states.odometry(odom(5)).state
    else:  # the dead stream's joints half would complete this odometry
        states.odometry(odom(5))
        state = states.joint_state(joints(5, 1.0)).state
    assert state is not None and list(state.q[7:]) == [1.0]  # tick 5 is the new simulation's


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


def test_stamp_queue_orders_by_stamp_then_settings_then_arrival():
    from hrp_qp_control.ros.reference_input import StampQueue

    q, done = StampQueue(), []
    for stamp, what, setting in (
        (20, "ref a", False),
        (10, "ref b", False),
        (20, "set c", True),
        (20, "ref d", False),
        (5, "set e", True),
    ):
        q.push(stamp, what, lambda w=what: done.append(w), setting=setting)
    assert len(q) == 5 and q.arrivals == 5
    assert [(due, what) for due, what, _ in q.pop_due(10)] == [(5, "set e"), (10, "ref b")]
    for _, _, apply in q.pop_due(20):
        apply()
    assert done == ["set c", "ref a", "ref d"] and len(q) == 0  # settings first at one stamp, then arrival order


def test_diagnostics_carry_every_key_in_one_order():
    from hrp_qp_control.ros.controller_output import DIAGNOSTIC_KEYS, diagnostics_msg

    Array, Status, KeyValue = (
        get(t)
        for t in (
            "diagnostic_msgs/msg/DiagnosticArray",
            "diagnostic_msgs/msg/DiagnosticStatus",
            "diagnostic_msgs/msg/KeyValue",
        )
    )
    types = (Array, Status, KeyValue)
    msg = wire(diagnostics_msg(types, 7, {"qp_status": "solved", "clipped_joints": 2}, {"com": 0.5}, ok=True))
    s = msg.status[0]
    assert [kv.key for kv in s.values] == [*DIAGNOSTIC_KEYS, "task_error.com"] and s.values[-1].value == "0.500000"
    assert (s.level, s.message) == (Status.WARN, "solved")  # clipped torques
    s = diagnostics_msg(types, 7, {"qp_status": "solved"}, {}, ok=True, condition="fallen: low").status[0]
    assert (s.level, s.message) == (Status.ERROR, "fallen: low")
    assert diagnostics_msg(types, 7, {"qp_status": "max_iter"}, {}, ok=False).status[0].level == Status.ERROR
    with pytest.raises(KeyError, match="step_time_ms"):
        diagnostics_msg(types, 7, {"step_time_ms": 1.0}, {}, ok=True)


def test_the_mcap_logs_diagnostics_have_the_nodes_keys(tmp_path):
    from mcap.reader import make_reader

    from hrp_qp_control.experiments.closed_loop import TickLog
    from hrp_qp_control.ros.controller_output import DIAGNOSTIC_KEYS
    from hrp_qp_control.ros.mcap_log import typestore, write_closed_loop

    log = TickLog.allocate(3, 8, 7, 1, ("left",), ("com", "posture"))
    log.n, log.t[:] = 3, [0.0, 0.005, 0.01]
    log.q[:, 6] = 1.0
    log.ok[:] = [True, False, True]
    log.task_errors[:, 0] = 0.25
    log.cycle_s[:] = [1e-3, 3e-3, 2e-3]
    path = tmp_path / "run.mcap"
    write_closed_loop(
        path,
        log,
        joint_names=["j"],
        sole_frames={"left": "left_sole"},
        tau_measured=np.zeros((3, 1)),
        mode="passivity",
        period=0.005,
    )
    with open(path, "rb") as f:
        diags = [
            typestore().deserialize_cdr(m.data, s.name)
            for s, _, m in make_reader(f).iter_messages(topics=["/diagnostics"])
        ]
    assert len(diags) == 1
    values = {kv.key: kv.value for kv in diags[0].status[0].values}
    assert list(values) == [*DIAGNOSTIC_KEYS, "task_error.com"]
    assert values["integral_mode"] == "passivity" and values["cycle_time_ms_max"] == "1.000" and values["safety"] == ""


def test_delay_derating_lowers_lambda_to_the_measured_delays_bound_once():
    from hrp_qp_control.controller.integral import DelayDerating, IntegralSettings

    settings = IntegralSettings()  # passivity, lambda 200
    ctrl = NS(mode="passivity", integral=NS(settings=settings))
    ctrl.set_integral_lambda = lambda lam: setattr(settings, "lambda_passivity", lam)
    d = DelayDerating(T_NS)
    assert d.derate(ctrl) is None and d.values(200.0) == {"delay_ms_p99": "", "delay_ticks": "", "lambda_derated": "no"}
    for _ in range(100):
        d.add(int(1.5 * T_NS))  # 7.5 ms: the command first acts two ticks after its state
    assert d.delay_ticks() == 2
    said = d.derate(ctrl)
    assert settings.lambda_passivity == pytest.approx(tolerated_lambda(2, 0.005)) and "from 200 to" in said
    assert d.derate(ctrl) is None  # already within the bound
    assert d.values(200.0)["lambda_derated"] == "from 200 for a 2-tick delay"


def test_diagnostics_every_period_of_sim_time_and_at_once_on_a_new_simulation():
    from hrp_qp_control.ros.controller_output import DiagnosticsOutput

    ros = NS(msgs=NS(get=get), QOS_STATE=None)
    node = NS(create_publisher=lambda *args: NS(publish=lambda msg: None))
    out = DiagnosticsOutput(ros, node, 100 * T_NS)
    stamps = [k * T_NS for k in range(0, 250, 10)]  # one state in ten
    assert [s for s in stamps if out.due(s)] == [0, 100 * T_NS, 200 * T_NS]
    assert out.due(5 * T_NS) and not out.due(50 * T_NS) and out.due(105 * T_NS)  # a new simulation, from 5 ticks
