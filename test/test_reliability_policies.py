"""The safety policies (controller/safety.py) and the messages' checks (ros/state_input.py,
ros/controller_output.py) alone."""

import math
from types import SimpleNamespace as NS

import numpy as np
import pytest

from hrp_qp_control.controller.safety import FallLatch, SafeHold, StateWatch
from hrp_qp_control.ros import state_input as v
from hrp_qp_control.ros.controller_output import joint_command
from sim_bridge.params import load_sim_params
from sim_bridge.simulator import Simulator


def test_safe_hold_starts_at_the_last_command_and_is_torque_limited():
    hold = SafeHold([10.0, 100.0], full_torque_error=0.1, damping_time=0.01)
    hold.engage([0.2, -0.1], tau_last=[3.0, -250.0])
    # at the held posture, at rest: the last command (clipped to the limits), no jump
    np.testing.assert_array_equal(hold([0.2, -0.1], [0.0, 0.0]), [3.0, -100.0])
    # stiffness: full torque at 0.1 rad; damping: stiffness * 0.01 s
    np.testing.assert_allclose(hold([0.15, -0.1], [0.0, 0.0]), [3.0 + 5.0, -100.0])
    np.testing.assert_allclose(hold([0.2, -0.1], [1.0, 0.0]), [3.0 - 1.0, -100.0])
    assert np.all(np.abs(hold([5.0, -5.0], [100.0, -100.0])) <= [10.0, 100.0])


def test_safe_hold_keeps_the_simulated_robot_standing_where_damping_alone_does_not(desc):
    heights = {}
    for law in ("damping", "hold"):
        sim = Simulator(desc, load_sim_params())
        hold = SafeHold(desc.torque_limits)
        hold.engage(sim.state().q[7:])  # nothing to hold on to: zero feed-forward
        for _ in range(1500):
            s = sim.state()
            sim.step(-50.0 * s.v[6:] if law == "damping" else hold(s.q[7:], s.v[6:]), 1)
        heights[law] = (sim.state().q[2], sim.fallen())
    assert heights["damping"][1]
    assert not heights["hold"][1] and heights["hold"][0] > 0.78


def test_state_watch_distrusts_once_per_episode_and_resumes_after_valid_states():
    w = StateWatch(period_ns=5, stale_periods=4, resume_states=3)
    assert not w.stale(100, 120) and w.stale(100, 121) and w.stale(None, 0)
    assert w.distrust("stale") and not w.distrust("still stale")
    assert w.episodes == 1 and not w.trusted and w.reason == "still stale"
    assert not w.valid() and not w.valid()
    w.distrust("bad again")  # an invalid state restarts the count
    assert [w.valid() for _ in range(3)] == [False, False, True] and w.trusted


def test_fall_latch_says_it_once():
    f = FallLatch(min_height=0.45, max_tilt_deg=45.0)
    upright = np.array([0.0, 0.0, 0.0, 1.0])
    assert not f.check([0, 0, 0.8], upright)
    tilted = np.array([math.sin(math.radians(25)), 0.0, 0.0, math.cos(math.radians(25))])  # 50 deg about x
    assert f.check([0, 0, 0.8], tilted) and "tilt 50.0 deg" in f.why
    assert not f.check([0, 0, 0.1], upright) and f.fallen  # latched: reported once
    f.reset()
    assert f.check([0, 0, 0.3], upright) and "height 0.300 m" in f.why


def _limits(desc):
    return v.StateLimits(desc.position_limits, joint_range_tolerance=0.2, max_joint_speed=50.0)


def _joint_state(desc, **over):
    nj = desc.nj
    m = NS(
        header=NS(stamp=NS(sec=1, nanosec=5)),
        name=list(desc.joint_names),
        position=list(np.clip(np.zeros(nj), desc.position_limits[:, 0], desc.position_limits[:, 1])),
        velocity=[0.0] * nj,
        effort=[],
    )
    for k, val in over.items():
        setattr(m, k, val)
    return m


@pytest.mark.parametrize(
    "field,value,reason",
    [
        ("name", "unknown", "unknown joint"),
        ("name", "dup", "repeated joint"),
        ("name", "short", "missing"),
        ("position", "nan", "non-finite value at index 3"),
        ("velocity", "short", "34 values for 35 joints"),
        ("effort", "inf", "effort: non-finite"),
        ("position", "huge", "outside its range"),
        ("velocity", "huge", "above 50 rad/s"),
        ("header", "stamp", "bad stamp"),
    ],
)
def test_joint_state_rejections_name_the_problem(desc, field, value, reason):
    names = v.JointMap(desc.joint_names)
    limits = _limits(desc)
    m = _joint_state(desc)
    r = v.joint_state(m, names, limits)
    assert r.stamp == 1_000_000_005 and r.effort is None and r.position.shape == (desc.nj,)
    nj = desc.nj
    if field == "name":
        m.name = {
            "dup": list(desc.joint_names[:-1]) + [desc.joint_names[0]],
            "short": list(desc.joint_names[:-1]),
            "unknown": list(desc.joint_names[:-1]) + ["nope"],
        }[value]
    elif field == "header":
        m.header.stamp.nanosec = 2_000_000_000
    else:
        arr = {
            "nan": [0.0] * 3 + [math.nan] + [0.0] * (nj - 4),
            "short": [0.0] * (nj - 1),
            "inf": [math.inf] * nj,
            "huge": [1e300] * nj,
        }[value]
        setattr(m, field, arr)
    with pytest.raises(v.Invalid, match=reason):
        v.joint_state(m, names, limits)


def test_joint_order_is_taken_from_the_names(desc):
    names = v.JointMap(desc.joint_names)
    m = _joint_state(desc)
    order = np.arange(desc.nj)[::-1]
    m.name = [desc.joint_names[i] for i in order]
    m.velocity = [float(i) for i in order]
    np.testing.assert_array_equal(v.joint_state(m, names, _limits(desc)).velocity, np.arange(desc.nj))


def _odom(**over):
    pose = NS(position=NS(x=0.0, y=0.0, z=0.8), orientation=NS(x=0.0, y=0.0, z=0.0, w=1.0))
    twist = NS(linear=NS(x=0.0, y=0.0, z=0.0), angular=NS(x=0.0, y=0.0, z=0.0))
    m = NS(
        header=NS(stamp=NS(sec=0, nanosec=0), frame_id="world"),
        child_frame_id="base_link",
        pose=NS(pose=pose),
        twist=NS(twist=twist),
    )
    for path, val in over.items():
        obj = m
        *parents, leaf = path.split(".")
        for p in parents:
            obj = getattr(obj, p)
        setattr(obj, leaf, val)
    return m


@pytest.mark.parametrize(
    "path,value,reason",
    [
        ("header.frame_id", "map", "expected 'world'"),
        ("child_frame_id", "", "expected 'world' -> 'base_link'"),
        ("pose.pose.position.z", math.nan, "base position: non-finite"),
        ("pose.pose.orientation.w", 2.0, "unit quaternion"),
        ("twist.twist.angular.y", 1e9, "base velocity above"),
        ("twist.twist.linear.x", -math.inf, "linear velocity: non-finite"),
    ],
)
def test_odometry_rejections(desc, path, value, reason):
    limits = _limits(desc)
    assert v.odometry(_odom(), limits).position[2] == 0.8
    with pytest.raises(v.Invalid, match=reason):
        v.odometry(_odom(**{path: value}), limits)


def test_command_effort_beyond_the_factor_is_rejected(desc):
    names = v.JointMap(desc.joint_names)
    lim = np.asarray(desc.torque_limits)
    m = NS(header=NS(stamp=NS(sec=0, nanosec=0)), name=list(desc.joint_names), effort=list(1.9 * lim))
    np.testing.assert_array_equal(joint_command(m, names, lim, 2.0)[1], 1.9 * lim)
    m.effort = list(2.1 * lim)
    with pytest.raises(v.Invalid, match="beyond 2 times its limit"):
        joint_command(m, names, lim, 2.0)
    r = v.Rejects()
    r.add("/joint_commands", "x")
    r.add("/joint_states", "y")
    assert r.total == 2 and r.last == "/joint_states: y"
