"""The three nodes over real DDS on loopback (own ROS_DOMAIN_ID), lockstep, one bring-up shared by
the tests of this file in order: hold half-sitting 5 s, a CoM goal 5 cm to the side, every kind
of bad goal rejected while the robot stays up and a good goal still works, clean exit on SIGINT."""

import math

import numpy as np
import pytest

from hrp_qp_control.cli.launch import node_commands

from launch_fixtures import Bringup

pytestmark = pytest.mark.integration
START_TIMEOUT = 90.0  # wall s for the processes to import, discover each other and run the first tick
COM_TOLERANCE = 0.01


@pytest.fixture(scope="module")
def bringup():
    b = Bringup(node_commands()).start()
    yield b
    b.stop()


def _standing(b, robot, z0):
    z = b.base_heights()
    return z.min() > robot.min_base_height and z.min() > z0 - 0.05


def _com_goal(b, xyz, frame="world"):
    def fill(m):
        m.header.frame_id = frame
        m.point.x, m.point.y, m.point.z = (float(v) for v in xyz)

    b.publish("geometry_msgs/msg/PointStamped", "/task_manager/com_goal", fill)


def _reach(b, goal_xy, t_from, timeout):
    """Wait until the measured CoM is within tolerance of goal_xy (after sim time t_from)."""

    def reached():
        stamps = [s for s in b.seen.com if s * 1e-9 >= t_from]
        return stamps and np.linalg.norm(b.seen.com[max(stamps)][:2] - goal_xy) < COM_TOLERANCE

    b.wait_until(reached, timeout, f"CoM at {goal_xy}")


def test_holds_half_sitting_for_5_s(bringup, robot):
    b = bringup
    b.wait_sim_time(5.0, START_TIMEOUT)
    z0 = b.seen.odom[min(b.seen.odom)][0][2]
    assert _standing(b, robot, z0)
    assert b.alive()
    status = b.wait_status(lambda s: s.get("phase") == "idle", 120.0, "task manager idle")
    assert status["active_contacts"] == "left,right" and status["rejections"] == "0"
    diag = b.wait_until(lambda: b.seen.diagnostics and b.seen.diagnostics[-1], 120.0, "controller diagnostics")
    assert diag["integral_mode"] == "passivity" and diag["qp_failures"] == "0"


def test_com_goal_5_cm_to_the_side(bringup, robot):
    b = bringup
    z0 = b.seen.odom[min(b.seen.odom)][0][2]
    t_sent = b.seen.latest_time()
    com0 = b.com_at_latest()
    goal = com0 + np.array([0.0, 0.05, 0.0])
    _com_goal(b, goal)
    # default duration 2 s, 0.2 s lead: settled within 4 s of sim time
    _reach(b, goal[:2], t_sent + 2.2, 60.0)
    assert _standing(b, robot, z0)
    status = b.last_status()
    assert status["rejections"] == "0" and status["accepted_goals"] == "1"


def _pose_goal(task, xyz, quat):
    def fill(m):
        m.header.frame_id = "world"
        p, q = m.pose.position, m.pose.orientation
        p.x, p.y, p.z = xyz
        q.x, q.y, q.z, q.w = quat

    return "geometry_msgs/msg/PoseStamped", f"/task_manager/{task}/pose_goal", fill


BAD_GOALS = {
    "nan": ("com", (math.nan, 0.0, 0.8), "NaN or inf"),
    "inf": ("com", (0.0, math.inf, 0.8), "NaN or inf"),
    "unknown frame": ("com_frame", (0.0, 0.0, 0.8), "frame_id 'map'"),
    "unnormalised quaternion": ("pose", (0.0, 0.0, 0.0, 2.0), "quaternion norm"),
    "CoM outside the support polygon": ("com", (0.5, 0.0, 0.8), "outside the support polygon"),
    "out-of-range joint": ("posture", 10.0, "is outside"),
    "non-monotonic trajectory times": ("trajectory", (1.0, 0.5), "increase strictly"),
}


def _send_bad(b, kind, value, joint):
    msg = b.ros.msgs.get
    if kind == "com":
        return _com_goal(b, value)
    if kind == "com_frame":
        return _com_goal(b, value, frame="map")
    if kind == "pose":
        return b.publish(*_pose_goal("chest", (0.0, 0.0, 1.2), value))
    if kind == "posture":

        def fill(m):
            m.joint_names = [joint]
            point = msg("trajectory_msgs/msg/JointTrajectoryPoint")(positions=[value])
            point.time_from_start.sec = 2
            m.points = [point]

        return b.publish("trajectory_msgs/msg/JointTrajectory", "/task_manager/posture_goal", fill)

    def fill(m):
        m.header.frame_id = "world"
        m.joint_names = ["left_hand"]
        points = []
        for t in value:
            tf = msg("geometry_msgs/msg/Transform")()
            tf.translation.x, tf.translation.y, tf.translation.z = 0.3, 0.3, 1.0
            tf.rotation.w = 1.0
            p = msg("trajectory_msgs/msg/MultiDOFJointTrajectoryPoint")(transforms=[tf])
            p.time_from_start.sec, p.time_from_start.nanosec = int(t), int(round((t % 1) * 1e9))
            points.append(p)
        m.points = points

    b.publish("trajectory_msgs/msg/MultiDOFJointTrajectory", "/task_manager/left_hand/trajectory", fill)


def test_bad_goals_rejected_robot_up_good_goal_after(bringup, robot):
    b = bringup
    z0 = b.seen.odom[min(b.seen.odom)][0][2]
    com_before = b.com_at_latest()
    for i, (label, (kind, value, reason)) in enumerate(BAD_GOALS.items(), start=1):
        _send_bad(b, kind, value, robot.joint_names[0])
        status = b.wait_status(lambda s, i=i: int(s.get("rejections", 0)) >= i, 120.0, f"rejection of the {label} goal")
        assert reason in status["last_rejection"], (label, status["last_rejection"])
    t_after = b.seen.latest_time()
    b.wait_sim_time(t_after + 0.5, 120.0)
    assert np.linalg.norm(b.com_at_latest()[:2] - com_before[:2]) < COM_TOLERANCE  # references kept
    assert _standing(b, robot, z0)
    # a good goal afterwards: back 5 cm to the middle
    goal = com_before - np.array([0.0, 0.05, 0.0])
    t_sent = b.seen.latest_time()
    _com_goal(b, goal)
    _reach(b, goal[:2], t_sent + 2.2, 60.0)
    assert _standing(b, robot, z0)
    assert int(b.last_status()["rejections"]) == len(BAD_GOALS)


def test_every_process_exits_0_on_sigint(bringup):
    assert bringup.alive()
    codes = bringup.stop()
    assert codes == {"task_manager": 0, "controller": 0, "sim_bridge": 0}, bringup.log_text()
    controller_summary = [l for l in bringup.log_lines("controller") if "stopped after" in l]
    assert controller_summary and "late references 0" in controller_summary[-1]
