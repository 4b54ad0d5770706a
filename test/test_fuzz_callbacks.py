"""Hostile messages of the right types (NaN, inf, huge values, empty and oversized arrays, odd strings,
random frame ids and stamps) fed by hypothesis to every subscription callback of every node, the
node objects built in this process on the DDS backend with a private ROS_DOMAIN_ID: no exception
escapes (none reaches a node's last-resort guard), every reject is counted, and each node still does
its job afterwards."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as S

from hrp_qp_control.ros import reference_topics as rt
from hrp_qp_control.ros import state_topics as st

from reliability_harness import InProcess, Loop, callbacks

pytestmark = [pytest.mark.integration, pytest.mark.slow]

CASES = 700  # per fuzzing test (7 of them, 1-2 messages per case)
FUZZ = settings(
    max_examples=CASES,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

odd_floats = S.one_of(
    S.floats(allow_nan=True, allow_infinity=True),
    S.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, 0.0]),
)
odd_text = S.one_of(
    S.text(max_size=40),
    S.sampled_from(
        ["", "world", "map", "base_link", "\u202e", "a" * 300, "../../etc/passwd", "bowing", "lifting_feet:z"]
    ),
)


def sizes(n):
    return S.sampled_from([0, 1, n - 1, n, n + 1, 1000])


@pytest.fixture(scope="module")
def nodes():
    """The controller and the simulator bridge (the task manager runs alone: a controller that sees
    its settings publisher waits for its sync heartbeat before stepping a lockstep state)."""
    h = InProcess()
    ctrl = h.controller()
    sim = h.sim_bridge()
    loop = Loop(h, ctrl)
    loop.run(0.02)  # the controller has started: a rejected state is answered with the safe command
    yield h, ctrl, sim, None, loop
    h.close()


@pytest.fixture(scope="module")
def tm_nodes(nodes):
    h, _, _, _, loop = nodes
    h.close()  # one DDS context per process: the controller's is done by now
    h = InProcess()
    tm = h.task_manager()
    tm.subscribe_state()
    yield h, None, None, tm, loop
    h.close()


def _stamp(msg, sec, nanosec):
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec


stamps = S.tuples(S.integers(-(2**31), 2**31 - 1), S.integers(0, 2**32 - 1))


@S.composite
def hostile_joint_states(draw, names, spoil=True):
    """JointState with at least one fatal problem (spoil) among random contents."""
    n = len(names)
    arr = lambda: draw(S.lists(odd_floats, min_size=n, max_size=n))
    name = list(draw(S.permutations(names)))
    fields = {"position": [0.0] * n, "velocity": [0.0] * n, "effort": []}
    for f in fields:
        if draw(S.booleans()):
            fields[f] = arr() if draw(S.booleans()) else [draw(odd_floats)] * draw(sizes(n))
    problem = draw(S.sampled_from(["nan", "size", "unknown", "duplicate", "huge", "stamp"])) if spoil else None
    if problem == "nan":
        f = draw(S.sampled_from(["position", "velocity"]))
        fields[f] = list(fields[f]) + [0.0] * (n - len(fields[f])) if len(fields[f]) < n else list(fields[f])
        fields[f][draw(S.integers(0, n - 1))] = draw(S.sampled_from([math.nan, math.inf, -math.inf]))
    elif problem == "size":
        fields[draw(S.sampled_from(["position", "velocity"]))] = [0.0] * draw(
            S.sampled_from([0, 1, n - 1, n + 1, 1000])
        )
    elif problem == "unknown":
        name[draw(S.integers(0, n - 1))] = draw(odd_text.filter(lambda t: t not in names))
    elif problem == "duplicate":
        name[0] = name[1]
    elif problem == "huge":
        fields["velocity"] = [draw(S.sampled_from([1e6, -1e300, 1e308]))] * n
    sec, nanosec = draw(stamps)
    if problem == "stamp":
        sec, nanosec = draw(S.sampled_from([(-1, 0), (0, 10**9), (5, 2**32 - 1)]))
    return name, fields, (sec, nanosec)


def _joint_state(ros, name, fields, stamp):
    m = ros.msgs.get("sensor_msgs/msg/JointState")(name=name, **fields)
    _stamp(m, *stamp)
    return m


@S.composite
def hostile_odometry(draw):
    problem = draw(S.sampled_from(["frame", "child", "nan", "quaternion", "speed", "stamp"]))
    v = lambda: [draw(odd_floats) if draw(S.booleans()) else 0.0 for _ in range(3)]
    pos, lin, ang = [0.0, 0.0, 0.8], [0.0] * 3, [0.0] * 3
    quat = [0.0, 0.0, 0.0, 1.0]
    frame, child = "world", "base_link"
    stamp = draw(stamps)
    if problem == "frame":
        frame = draw(odd_text.filter(lambda t: t != "world"))
    elif problem == "child":
        child = draw(odd_text.filter(lambda t: t != "base_link"))
    elif problem == "nan":
        pos, lin = v(), v()
        pos[draw(S.integers(0, 2))] = math.nan
    elif problem == "quaternion":
        quat = [draw(odd_floats) for _ in range(4)]
        if all(math.isfinite(x) for x in quat) and abs(math.sqrt(sum(x * x for x in quat)) - 1.0) <= 0.01:
            quat = [0.0, 0.0, 0.0, 2.0]
    elif problem == "speed":
        ang = [draw(S.sampled_from([1e3, -1e9, 1e308])), 0.0, 0.0]
    else:
        stamp = draw(S.sampled_from([(-5, 0), (0, 10**9)]))
    return frame, child, pos, quat, lin, ang, stamp


def test_controller_state_callbacks_reject_and_count_every_hostile_state(nodes):
    h, ctrl, _, _, loop = nodes
    cb = callbacks(ctrl)
    names = list(loop.desc.joint_names)

    @FUZZ
    @given(joint=hostile_joint_states(names), odom=hostile_odometry())
    def run(joint, odom):
        before = ctrl.states.rejects.total
        cb[st.JOINT_STATES](_joint_state(h.ros, *joint))
        assert ctrl.states.rejects.total == before + 1
        frame, child, pos, quat, lin, ang, stamp = odom
        m = h.ros.msgs.get("nav_msgs/msg/Odometry")()
        m.header.frame_id, m.child_frame_id = frame, child
        st.set_xyz(m.pose.pose.position, pos)
        st.set_quat_xyzw(m.pose.pose.orientation, quat)
        st.set_xyz(m.twist.twist.linear, lin)
        st.set_xyz(m.twist.twist.angular, ang)
        _stamp(m, *stamp)
        cb[st.ODOM](m)
        assert ctrl.states.rejects.total == before + 2
        assert ctrl.callback_errors == 0, ctrl.last_error

    run()
    assert not ctrl.safety.watch.trusted and ctrl.safety.safe_commands > 0
    # every published answer was a finite, torque-limited safe command
    assert all(np.all(np.isfinite(t)) and np.all(np.abs(t) <= ctrl.safety.hold.limits) for _, t in ctrl.published)


@S.composite
def trajectories(draw, names_strategy, n_values):
    """JointTrajectory contents: names, points of random sizes and times."""
    names = draw(names_strategy)
    pts = []
    for _ in range(draw(S.sampled_from([0, 1, 2, 3, 50]))):
        k = draw(S.sampled_from([0, len(names), n_values, 1000]))
        pts.append(
            (
                [draw(odd_floats)] * k,
                [draw(odd_floats)] * draw(S.sampled_from([0, k])),
                draw(S.integers(-(2**31), 2**31 - 1)),
                draw(S.integers(0, 2**32 - 1)),
            )
        )
    return names, pts, draw(stamps)


def _joint_trajectory(ros, names, pts, stamp):
    Traj, Point = (
        ros.msgs.get("trajectory_msgs/msg/JointTrajectory"),
        ros.msgs.get("trajectory_msgs/msg/JointTrajectoryPoint"),
    )
    m = Traj(joint_names=list(names))
    m.points = []
    for pos, vel, sec, nsec in pts:
        p = Point(positions=pos, velocities=vel, accelerations=list(vel))
        p.time_from_start.sec, p.time_from_start.nanosec = sec, nsec
        m.points.append(p)
    _stamp(m, *stamp)
    return m


@S.composite
def multi_dof(draw, task_names):
    names = draw(S.one_of(S.lists(odd_text, max_size=3), S.sampled_from(task_names).map(lambda t: [t])))
    pts = []
    for _ in range(draw(S.sampled_from([0, 1, 2, 3, 20]))):
        pts.append(
            (
                [draw(odd_floats) for _ in range(7)],
                draw(S.sampled_from([0, 1, 2])),
                draw(S.sampled_from([0, 1, 2])),
                (draw(S.integers(-(2**31), 2**31 - 1)), draw(S.integers(0, 2**32 - 1))),
            )
        )
    return names, pts, draw(odd_text), draw(stamps)


def _multi_dof(ros, names, pts, frame, stamp):
    g = ros.msgs.get
    Traj, Point = (
        g("trajectory_msgs/msg/MultiDOFJointTrajectory"),
        g("trajectory_msgs/msg/MultiDOFJointTrajectoryPoint"),
    )
    Transform, Twist = g("geometry_msgs/msg/Transform"), g("geometry_msgs/msg/Twist")
    m = Traj(joint_names=list(names))
    m.header.frame_id = frame
    m.points = []
    for v, n_tf, n_tw, (sec, nsec) in pts:
        tf = Transform()
        st.set_xyz(tf.translation, v[:3])
        st.set_quat_xyzw(tf.rotation, v[3:])
        tw = Twist()
        st.set_xyz(tw.linear, v[:3])
        p = Point(transforms=[tf] * n_tf, velocities=[tw] * n_tw, accelerations=[tw] * n_tw)
        p.time_from_start.sec, p.time_from_start.nanosec = sec, nsec
        m.points.append(p)
    _stamp(m, *stamp)
    return m


def _counted(ctrl, fn):
    """Feed one reference/settings message: rejected (counted) or scheduled, nothing escapes."""
    rejected, seq = ctrl.refs.rejected, ctrl.refs.pending.arrivals
    fn()
    assert ctrl.callback_errors == 0, ctrl.last_error
    return ctrl.refs.rejected - rejected, ctrl.refs.pending.arrivals - seq


def test_controller_reference_callbacks(nodes):
    h, ctrl, _, _, loop = nodes
    cb = callbacks(ctrl)
    names = list(loop.desc.joint_names)
    name_lists = S.one_of(
        S.permutations(names).map(list), S.lists(odd_text, max_size=40), S.just(names[:-1]), S.just(names + names[:1])
    )

    @FUZZ
    @given(posture=trajectories(name_lists, len(names)), cart=multi_dof(list(ctrl.ctrl.tasks)))
    def run(posture, cart):
        rejected, scheduled = _counted(ctrl, lambda: cb[rt.POSTURE_REFERENCE](_joint_trajectory(h.ros, *posture)))
        assert (rejected, scheduled) in ((1, 0), (0, 1))
        rejected, scheduled = _counted(ctrl, lambda: cb[rt.CARTESIAN_REFERENCE](_multi_dof(h.ros, *cart)))
        assert (rejected, scheduled) in ((1, 0), (0, 1))

    run()
    ctrl.refs.pending.clear()


@S.composite
def settings_messages(draw):
    kinds = S.sampled_from(
        ["contact/left", "contact/nope", "gains/com", "weight/chest", "sync/task_manager", "gains/", "x/y", ""]
    )
    statuses = []
    for _ in range(draw(S.integers(0, 4))):
        keys = draw(
            S.lists(
                S.sampled_from(
                    [
                        "active",
                        "kp",
                        "kv",
                        "weight",
                        "stamp_ns",
                        "final_until_ns",
                        "cartesian_references",
                        "posture_references",
                    ]
                )
                | odd_text,
                max_size=5,
            )
        )
        values = [
            (k, draw(S.sampled_from(["true", "false", "nan", "inf", "-1", "1e308", "12", ""]) | odd_text)) for k in keys
        ]
        statuses.append((draw(kinds | odd_text), values))
    return statuses, draw(stamps)


def test_controller_settings_callback(nodes):
    h, ctrl, _, _, _ = nodes
    cb = callbacks(ctrl)
    g = h.ros.msgs.get
    Array, Status, KeyValue = (
        g("diagnostic_msgs/msg/DiagnosticArray"),
        g("diagnostic_msgs/msg/DiagnosticStatus"),
        g("diagnostic_msgs/msg/KeyValue"),
    )

    @FUZZ
    @given(content=settings_messages())
    def run(content):
        statuses, stamp = content
        m = Array(status=[Status(name=n, values=[KeyValue(key=k, value=v) for k, v in vals]) for n, vals in statuses])
        _stamp(m, *stamp)
        try:
            rt.decode_settings(m)
            valid = True
        except ValueError:
            valid = False
        rejected, _ = _counted(ctrl, lambda: cb[rt.TASK_SETTINGS](m))
        assert rejected == (0 if valid else 1)

    run()
    ctrl.refs.pending.clear()


def test_sim_bridge_command_callback_rejects_and_counts(nodes):
    h, _, sim, _, loop = nodes
    cb = callbacks(sim)
    names = list(loop.desc.joint_names)

    @FUZZ
    @given(cmd=hostile_joint_states(names), valid=S.booleans())
    def run(cmd, valid):
        name, fields, stamp = cmd
        before, tau_before = sim.commands.rejects.total, sim.commands.tau
        if valid:
            name, stamp = list(names), (0, 0)
            fields = {"effort": list(np.asarray(loop.desc.torque_limits) * 0.5)}
        else:
            # the effort array carries the hostile contents of a command
            fields = {
                "effort": fields["velocity"]
                if len(fields["velocity"]) != len(names) or not np.all(np.isfinite(fields["velocity"]))
                else [math.nan] * len(names)
            }
        cb[st.JOINT_COMMANDS](_joint_state(h.ros, name, fields, stamp))
        if valid:
            assert sim.commands.rejects.total == before and np.array_equal(sim.commands.tau, fields["effort"])
        else:
            assert sim.commands.rejects.total == before + 1 and sim.commands.tau is tau_before  # the previous one stays

    run()
    assert sim.commands.rejects.by_topic["/joint_commands"] == sim.commands.rejects.total


def test_controller_and_sim_bridge_still_work_after_the_fuzzing(nodes):
    h, ctrl, sim, _, loop = nodes
    # the controller: valid states make it trust the stream again and the QP drive
    taus = loop.run(0.1)
    assert ctrl.safety.watch.trusted and ctrl.safety.last_cmd.ok and not ctrl.safety.last_cmd.safe
    assert all(np.all(np.isfinite(t)) for t in taus) and loop.sim.state().q[2] > loop.desc.min_base_height
    assert ctrl.callback_errors == 0
    # the simulator bridge takes a valid command
    m = h.ros.msgs.get("sensor_msgs/msg/JointState")(name=list(loop.desc.joint_names), effort=[1.0] * loop.desc.nj)
    _stamp(m, 10, 0)
    callbacks(sim)[st.JOINT_COMMANDS](m)
    assert sim.commands.stamp == 10_000_000_000 and np.all(sim.commands.tau == 1.0)


def _goal_counts(tm):
    s = tm.status()
    return int(s["accepted_goals"]) + int(s["rejections"])


def test_task_manager_goal_callbacks_count_every_goal(tm_nodes):
    h, _, _, tm, loop = tm_nodes
    cb = callbacks(tm)
    g = h.ros.msgs.get
    names = list(loop.desc.joint_names)
    goal_topics = sorted(t for t in cb if t.startswith("/task_manager/"))
    assert "/task_manager/com_goal" in goal_topics and "/task_manager/scenario" in goal_topics

    @S.composite
    def goal(draw):
        topic = draw(S.sampled_from(goal_topics))
        if topic.endswith("com_goal"):
            m = g("geometry_msgs/msg/PointStamped")()
            st.set_xyz(m.point, [draw(odd_floats) for _ in range(3)])
        elif topic.endswith("pose_goal"):
            m = g("geometry_msgs/msg/PoseStamped")()
            st.set_xyz(m.pose.position, [draw(odd_floats) for _ in range(3)])
            st.set_quat_xyzw(m.pose.orientation, [draw(odd_floats) for _ in range(4)])
        elif topic.endswith("posture_goal"):
            name_lists = S.one_of(S.lists(S.sampled_from(names), max_size=5), S.lists(odd_text, max_size=5))
            return topic, _joint_trajectory(h.ros, *draw(trajectories(name_lists, 3)))
        elif topic.endswith("trajectory"):
            return topic, _multi_dof(h.ros, *draw(multi_dof(["x"])))
        else:
            m = g("std_msgs/msg/String")(data=draw(odd_text))
            return topic, m
        m.header.frame_id = draw(odd_text)
        _stamp(m, *draw(stamps))
        return topic, m

    @FUZZ
    @given(item=goal())
    def run(item):
        topic, m = item
        before = _goal_counts(tm)
        cb[topic](m)
        assert _goal_counts(tm) == before + 1, (topic, tm.status())
        # a rejection's reason is the validation's, not a bug's exception caught by the last-resort guard
        last = tm.status()["last_rejection"]
        assert not any(
            f"{e}:" in last
            for e in ("TypeError", "IndexError", "KeyError", "AttributeError", "OverflowError", "ZeroDivisionError")
        ), last

    run()


def test_task_manager_state_callbacks_skip_and_count_hostile_states(tm_nodes):
    h, _, _, tm, loop = tm_nodes
    cb = callbacks(tm)
    names = list(loop.desc.joint_names)

    @FUZZ
    @given(joint=hostile_joint_states(names))
    def run(joint):
        # off its update grid a state is not read (nor checked): either way it is counted
        before, unread, goals = tm.states.rejects.total, tm.unread_states, _goal_counts(tm)
        cb[st.JOINT_STATES](_joint_state(h.ros, *joint))
        counted = (tm.states.rejects.total - before, tm.unread_states - unread)
        assert counted in ((1, 0), (0, 1)) and _goal_counts(tm) == goals

    run()
    # one on the grid is read, and a hostile one rejected
    for k in (0, 1, 2):
        stamp = (tm.next_update or 0) + k * tm.update_ns
        before = tm.states.rejects.total
        fields = {"position": [math.nan] * len(names), "velocity": [0.0] * len(names), "effort": []}
        cb[st.JOINT_STATES](_joint_state(h.ros, names, fields, divmod(stamp, 1_000_000_000)))
        assert tm.states.rejects.total == before + 1


def test_task_manager_still_works_after_the_fuzzing(tm_nodes):
    h, _, _, tm, _ = tm_nodes
    # the task manager takes a good CoM goal
    before = int(tm.status()["accepted_goals"])
    g = h.ros.msgs.get("geometry_msgs/msg/PointStamped")()
    g.header.frame_id = "world"
    st.set_xyz(g.point, [0.0, 0.0, 0.8])
    callbacks(tm)["/task_manager/com_goal"](g)
    assert int(tm.status()["accepted_goals"]) == before + 1
