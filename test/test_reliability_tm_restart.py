"""A restarted simulator under the three nodes, realtime, real processes over DDS: the simulator is
killed mid-run and a new one starts, its time at 0 again; the task manager says so once, follows
the new timeline (its status counts the restart), the robot stands, and a CoM goal sent after the
restart is followed on time (not once the new timeline passes the old one)."""

import signal

import numpy as np
import pytest

from hrp_qp_control.cli.launch import node_commands
from hrp_qp_control.robot.description import RobotDescription

from launch_fixtures import Bringup
from reliability_harness import start_process

pytestmark = pytest.mark.integration
START = 90.0  # wall s for a process to start and reach its first tick
WAIT = 120.0  # wall s for what takes a few on a quiet machine (only a failure waits it out)
# sim s of the old simulation's goal: the new goal, sent at about 1 s of the new timeline, must be
# reached (1.7 s later) before the old goal's time, whatever this process's delay in sending it
OLD_GOAL = 6.0
OLD_RUN = OLD_GOAL + 3.0  # sim s of the old simulation
COM_TOLERANCE = 0.01
RESTARTED = "state stamp went back"


def _count(b, name, text):
    return sum(text in line for line in b.log_lines(name))


def _standing(b, robot, z0):
    z = b.base_heights()
    return z.size > 0 and z.min() > robot.min_base_height and z.min() > z0 - 0.05


def _com_goal(b, xyz):
    def fill(m):
        m.header.frame_id = "world"
        m.point.x, m.point.y, m.point.z = (float(v) for v in xyz)

    b.publish("geometry_msgs/msg/PointStamped", "/task_manager/com_goal", fill)


def _reach(b, goal, t_from: float) -> float:
    """Send a CoM goal; the first sim time (s) after t_from with the CoM within COM_TOLERANCE of it."""
    _com_goal(b, goal)
    near = lambda s: s * 1e-9 >= t_from and np.linalg.norm(b.seen.com[s][:2] - goal[:2]) < COM_TOLERANCE
    reached = b.wait_until(
        lambda: min((s for s in list(b.seen.com) if near(s)), default=None), WAIT, f"CoM at {goal[:2]}"
    )
    return reached * 1e-9


def test_task_manager_follows_a_restarted_simulator():
    robot = RobotDescription.load()
    nodes = node_commands(realtime=True)
    b = Bringup(nodes)
    # Nodes on the DDS backend, as in test_reliability_restarts.py: the timeline logic is the same on
    # both, and the test times the CoM's move in realtime; on rclpy (slower ticks, docs/ros2.md "Known
    # limits") the move once took 4.1 s of the 0.5 s slack beyond its 1.7 s (CI dry run).
    b.env["HRP_ROS_BACKEND"] = "dds"
    b.start()
    try:
        # the old simulation: a late goal, so that references and settings went out late on its timeline
        b.wait_sim_time(OLD_GOAL, START)
        t_old = b.seen.latest_time()
        _reach(b, b.com_at_latest() + np.array([0.0, 0.02, 0.0]), t_old)
        b.wait_sim_time(OLD_RUN, WAIT)
        b.wait_status(lambda s: s.get("phase") == "idle" and s.get("restarts") == "0", WAIT, "the task manager idle")

        b.procs["sim_bridge"].send_signal(signal.SIGKILL)
        b.procs["sim_bridge"].wait(timeout=10)
        b.procs.pop("sim_bridge")
        # meanwhile the observer takes what the old simulator sent before it died
        lost = lambda: _count(b, "controller", "state stream lost: no valid state") == 1
        b.wait_until(lost, WAIT, "the controller's lost stream report")
        # what the observer's readers still hold of the old timeline (this process may take it late,
        # on a loaded machine) is not the new one's
        b.seen.new_timeline()
        start_process(b, "sim_bridge", nodes["sim_bridge"])
        b.wait_until(lambda: _count(b, "task_manager", RESTARTED) == 1, START, "the task manager's restart")
        status = b.wait_status(lambda s: s.get("restarts") == "1", WAIT, "a status after the restart")
        assert status["phase"] == "idle" and status["active_contacts"] == "left,right", status
        b.wait_sim_time(1.0, WAIT)
        z0 = b.seen.odom[min(b.seen.odom)][0][2]
        assert _standing(b, robot, z0), b.base_heights().min()

        # within 1 cm about 1.7 s after the goal (0.2 s lead, 2 s default duration); a task manager or
        # controller still on the old timeline would send or take the new reference only once the new
        # timeline passes the old one's (after t_old + 0.2 s)
        goal = b.com_at_latest() + np.array([0.0, 0.05, 0.0])
        t_new = b.seen.latest_time()
        assert t_new < t_old - 2.0, (t_new, t_old)  # the test's premise: the new goal is early enough
        reached = _reach(b, goal, t_new)
        assert reached < t_old + 0.5, (t_new, reached, t_old)
        b.wait_sim_time(reached + 1.0, WAIT)
        assert np.linalg.norm(b.com_at_latest()[:2] - goal[:2]) < COM_TOLERANCE
        assert _standing(b, robot, z0), b.base_heights().min()
        status = b.last_status()
        assert (status["accepted_goals"], status["rejections"], status["restarts"]) == ("2", "0", "1"), status
        assert _count(b, "task_manager", RESTARTED) == 1 and _count(b, "controller", RESTARTED) == 1
        assert b.alive()
    finally:
        codes = b.stop()
    assert codes == {"sim_bridge": 0, "controller": 0, "task_manager": 0}, b.log_text()
