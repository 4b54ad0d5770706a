"""The simulator bridge's decisions apart from the node: the realtime pacing, the stale-command
watchdog (sim_bridge/realtime.py) and the command intake (sim_bridge/commands.py), driven with
handed-in times and messages."""

import numpy as np
import pytest

from hrp_qp_control.controller.safety import SafeHold
from hrp_qp_control.ros.mcap_log import new
from hrp_qp_control.ros.conversions import set_time_ns
from sim_bridge import commands as cm
from sim_bridge.commands import CommandIntake
from sim_bridge.realtime import Pacer, StaleWatchdog

MS = 1_000_000


def test_the_pacer_spaces_the_steps_and_drops_a_lag_beyond_its_bound():
    p = Pacer(step_wall_s=0.001, max_lag_s=0.005, now=10.0)
    assert p.advance(10.0004) is None and p.wait(10.0004) == pytest.approx(0.0006)
    assert p.advance(10.0015) is None and p.wait(10.0025) == 0.0  # late: no sleep, no overrun
    assert p.deadline == pytest.approx(10.002)
    assert p.advance(10.0079) is None  # 4.9 ms behind the deadline 10.003: within the bound, kept
    lag = p.advance(10.0141)  # 10.1 ms behind 10.004: re-anchored at now
    assert lag == pytest.approx(0.0101) and p.overruns == 1 and p.deadline == 10.0141
    assert p.advance(10.0145) is None and p.wait(10.0145) == pytest.approx(0.0006)
    p.restart(20.0)
    assert p.advance(20.0) is None and p.wait(20.0) == pytest.approx(0.001) and p.overruns == 1


class _Joints:
    """The simulator's joints as the watchdog reads them, counting the reads."""

    def __init__(self, q, qdot):
        self.q, self.qdot, self.reads = np.asarray(q, float), np.asarray(qdot, float), 0

    def __call__(self):
        self.reads += 1
        return self.q, self.qdot


def test_the_watchdog_holds_the_posture_once_per_stale_episode_on_the_last_command():
    hold = SafeHold([100.0, 100.0], full_torque_error=0.1, damping_time=0.01)  # kp 1000, kd 10
    w = StaleWatchdog(stale_ns=20 * MS, hold=hold)
    joints = _Joints([0.2, -0.1], [1.0, 0.0])
    # no command yet: held from the first step, with zero feed-forward; not a stale episode
    tau, event = w.torque(0, None, np.zeros(2), joints)
    assert event == "waiting" and w.episodes == 0 and np.allclose(tau, [-10.0, 0.0])
    tau, event = w.torque(1 * MS, None, np.zeros(2), joints)
    assert event is None and w.episodes == 0 and w.waiting_steps == 2 and w.first_command_ns is None
    # a command: applied as it is, the joints not read
    command = np.array([5.0, -7.0])
    reads = joints.reads
    for now in (5 * MS, 25 * MS):  # 20 ms old at 25 ms: still fresh
        tau, event = w.torque(now, 5 * MS, command, joints)
        assert tau is command and event == ("fresh" if now == 5 * MS else None)
    assert joints.reads == reads and w.first_command_ns == 5 * MS and w.waiting_steps == 2
    # older than 20 ms: the hold engages where the joints are now, on the last command
    joints.q, joints.qdot = np.array([0.25, -0.1]), np.zeros(2)
    tau, event = w.torque(25 * MS + 1, 5 * MS, command, joints)
    assert event == "stale" and w.episodes == 1 and np.allclose(hold.q_hold, [0.25, -0.1])
    assert np.allclose(tau, command)  # at the held posture, at rest: the last command
    joints.q = np.array([0.26, -0.1])  # it sags 10 mrad: the impedance pushes back, torque-limited
    tau, event = w.torque(26 * MS, 5 * MS, command, joints)
    assert event is None and w.episodes == 1 and np.allclose(tau, [5.0 - 10.0, -7.0])
    joints.q = np.array([0.5, -0.1])
    assert w.torque(27 * MS, 5 * MS, command, joints)[0][0] == -100.0
    tau, event = w.torque(30 * MS, 28 * MS, command, joints)
    assert event == "fresh" and tau is command and not w.stale and w.waiting_steps == 2


def _command(names, efforts, stamp_ns):
    msg = new("sensor_msgs/msg/JointState", name=list(names), effort=list(efforts))
    set_time_ns(msg.header.stamp, stamp_ns)
    return msg


def test_the_command_intake_keeps_the_newest_valid_command_and_times_its_round_trip():
    intake = CommandIntake(("a", "b"), [10.0, 20.0], effort_limit_factor=2.0)
    intake.sent(5 * MS, now=1.0)
    intake.sent(10 * MS, now=1.004)
    # names in another order are mapped to the robot's
    assert intake.take(_command(("b", "a"), (3.0, 1.0), 10 * MS), now=1.007) is None
    assert intake.stamp == 10 * MS and list(intake.tau) == [1.0, 3.0]
    # an answer to the older state: timed, not applied
    assert intake.take(_command(("a", "b"), (9.0, 9.0), 5 * MS), now=1.008) is None
    assert intake.stamp == 10 * MS and list(intake.tau) == [1.0, 3.0]
    assert intake.round_trips == pytest.approx([0.003, 0.008])
    assert intake.round_trip_note(0.005) == (
        "round trip state -> command median 5.500 ms p99 7.950 ms max 8.000 ms, 1 beyond the period (2 ticks)"
    )
    # rejected whole, counted, the previous command stays
    for msg, why in (
        (_command(("a", "c"), (1.0, 1.0), 15 * MS), "c"),
        (_command(("a", "b"), (1.0, 41.0), 15 * MS), "effort of b 41 N m beyond 2 times its limit"),
        (_command(("a", "b"), (1.0, float("nan")), 15 * MS), "effort"),
    ):
        error = intake.take(msg, now=1.01)
        assert error is not None and why in str(error)
        assert intake.stamp == 10 * MS and list(intake.tau) == [1.0, 3.0]
    assert intake.rejects.by_topic[cm.TOPIC] == 3 and "effort" in intake.rejects.last


def test_the_command_intake_remembers_a_bounded_number_of_unanswered_states():
    intake = CommandIntake(("a",), [1.0], effort_limit_factor=2.0)
    for k in range(cm.MAX_UNANSWERED + 5):
        intake.sent(k, now=float(k))
    assert intake.take(_command(("a",), (0.0,), 4), now=100.0) is None and intake.round_trips == []  # forgotten
    assert intake.take(_command(("a",), (0.0,), 5), now=100.0) is None and intake.round_trips == [95.0]
    assert CommandIntake(("a",), [1.0], 2.0).round_trip_note(0.005) == "no command round trips"


class _Publisher:
    def __init__(self, topic):
        self.topic, self.sent, self.readers = topic, [], 0

    def publish(self, msg):
        self.sent.append(msg)

    def get_subscription_count(self):
        return self.readers


def test_the_state_output_sends_the_whole_tree_only_while_tf_is_read():
    """StateOutput (ros/state_topics.py) with the MCAP writer's message classes and recording
    publishers: the URDF and /tf_static once; /tf every tick, every link while /tf has a reader,
    world -> base_link alone otherwise; with robot_model false never the tree."""
    from types import SimpleNamespace as NS

    from hrp_qp_control.robot.description import RobotDescription
    from hrp_qp_control.ros import state_topics as st
    from hrp_qp_control.ros.mcap_log import _factory

    desc = RobotDescription.load("h1")
    q, v = np.zeros(7 + desc.nj), np.zeros(6 + desc.nj)
    q[6] = 1.0
    wrenches = {s: np.zeros(6) for s in desc.soles}
    for robot_model in (True, False):
        pubs = {}
        node = NS(create_publisher=lambda cls, topic, qos, pubs=pubs: pubs.setdefault(topic, _Publisher(topic)))
        ros = NS(
            msgs=NS(get=_factory),
            codec_message=_factory,
            create_codec_publisher=lambda node, ros_type, topic, qos: node.create_publisher(
                _factory(ros_type), topic, qos
            ),
            qos_of=lambda spec: spec,
            QOS_CLOCK=None,
        )
        out = st.StateOutput(ros, node, desc, log=None, robot_model=robot_model)
        out.publish(0, q, v, np.zeros(desc.nj), wrenches)
        pubs[st.TF].readers = 1
        out.publish(5 * MS, q, v, np.zeros(desc.nj), wrenches)
        sizes = [len(m.transforms) for m in pubs[st.TF].sent]
        if robot_model:
            assert len(pubs["/robot_description"].sent) == len(pubs["/tf_static"].sent) == 1
            assert sizes == [1, len(out.urdf.movable) + 1]
        else:
            assert "/robot_description" not in pubs and "/tf_static" not in pubs and sizes == [1, 1]


def test_the_watchdog_says_the_first_command_once_when_it_is_there_from_the_start():
    """The simulator's realtime clock starts on the first command: nothing held, the first step fresh."""
    w = StaleWatchdog(stale_ns=20 * MS, hold=SafeHold([100.0, 100.0], full_torque_error=0.1, damping_time=0.01))
    joints, command = _Joints([0.2, -0.1], [0.0, 0.0]), np.array([5.0, -7.0])
    tau, event = w.torque(0, 0, command, joints)
    assert event == "fresh" and tau is command and w.first_command_ns == 0 and w.waiting_steps == 0
    tau, event = w.torque(1 * MS, 0, command, joints)
    assert event is None and w.episodes == 0 and joints.reads == 0
