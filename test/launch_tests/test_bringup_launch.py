"""Rostest-style launch tests of `bringup.launch.py` (launch_testing): what a user of the package
cares about, asserted from a ROS node of the test's own.

Run by `launch_test` and by `colcon test` (this file is a pytest module that launch_testing's
plugin collects), in a workspace where the package is built and sourced:

    launch_test src/hrp_qp_control/test/launch_tests/test_bringup_launch.py
    colcon test --packages-select hrp_qp_control --pytest-args -m launch && colcon test-result --verbose

Each backend (the nodes on rclpy, and on the DDS backend; `HRP_LAUNCH_TEST_BACKENDS=rclpy` for one)
is one launch: the three nodes come up,
the robot stands, a CoM goal moves the CoM there, a malformed goal is rejected while the robot
keeps obeying (a second goal is followed), and every process exits 0 at shutdown.
Copy it for your own robot or scenario: `launch_arguments` takes bringup's arguments
(`robot:=my_robot.yaml`, `scenario:=...`), and the checks are plain topic reads.
"""

from __future__ import annotations

import math
import os
import time
import unittest

import pytest

pytest.importorskip("launch_testing", reason="launch tests need a sourced ROS 2 (launch_testing)")

import launch_testing  # noqa: E402
import launch_testing.actions  # noqa: E402
import launch_testing.asserts  # noqa: E402
from ament_index_python.packages import PackageNotFoundError, get_package_share_directory  # noqa: E402
from launch import LaunchDescription  # noqa: E402
from launch.actions import IncludeLaunchDescription, SetEnvironmentVariable  # noqa: E402
from launch.launch_description_sources import PythonLaunchDescriptionSource  # noqa: E402

from hrp_qp_control.ros.launch_support import unique_domain_id  # noqa: E402

PACKAGE = "hrp_qp_control"
NODES = {"sim_bridge", "controller", "task_manager"}
COM_OFFSET = (0.02, -0.03)  # a CoM goal this far from where it stands (x, y), within the support polygon
BACKENDS = [b for b in os.environ.get("HRP_LAUNCH_TEST_BACKENDS", "rclpy,dds").split(",") if b]
TIMEOUT = 180.0  # s of wall time for each wait: the lockstep simulation runs at what the machine gives


def share_directory() -> str | None:
    try:
        return get_package_share_directory(PACKAGE)
    except PackageNotFoundError:
        return None


@pytest.mark.rostest
@pytest.mark.launch
@pytest.mark.integration
@pytest.mark.skipif(
    share_directory() is None, reason=f"{PACKAGE} is not installed in a sourced colcon workspace (colcon build)"
)
@launch_testing.parametrize("backend", BACKENDS)
def generate_test_description(backend):
    bringup = os.path.join(share_directory(), "launch", "bringup.launch.py")
    domain = unique_domain_id()  # of this launch alone: tests may run beside other ROS processes
    return LaunchDescription(
        [
            SetEnvironmentVariable("ROS_DOMAIN_ID", str(domain)),
            SetEnvironmentVariable("HRP_ROS_BACKEND", backend),
            SetEnvironmentVariable("PYTHONUNBUFFERED", "1"),
            IncludeLaunchDescription(
                PythonLaunchDescriptionSource(bringup), launch_arguments={"mode": "passivity"}.items()
            ),
            launch_testing.actions.ReadyToTest(),
        ]
    ), {"domain": domain}


class Probe:
    """The test's own ROS node on the launch's domain: the topics a user watches, and the goal topic."""

    def __init__(self, domain: int):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticStatus
        from geometry_msgs.msg import PointStamped
        from nav_msgs.msg import Odometry
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("test_bringup", context=self.context)
        self.com: list[tuple[float, float, float, float]] = []  # (stamp s, x, y, z)
        self.base_z: list[float] = []
        self.status: list[dict[str, str]] = []
        latched = QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        n = self.node
        n.create_subscription(PointStamped, "/controller/com", self._on_com, 10)
        n.create_subscription(Odometry, "/floating_base/odom", lambda m: self.base_z.append(m.pose.pose.position.z), 10)
        n.create_subscription(
            DiagnosticStatus,
            "/task_manager/status",
            lambda m: self.status.append({v.key: v.value for v in m.values}),
            latched,
        )
        self.goals = n.create_publisher(PointStamped, "/task_manager/com_goal", 10)

    def close(self):
        import rclpy

        self.node.destroy_node()
        rclpy.shutdown(context=self.context)

    def _on_com(self, msg):
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        self.com.append((stamp, msg.point.x, msg.point.y, msg.point.z))

    def spin_until(self, condition, what: str, timeout: float = TIMEOUT):
        import rclpy

        deadline = time.monotonic() + timeout
        executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        executor.add_node(self.node)
        try:
            while not condition():
                if time.monotonic() > deadline:
                    raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
                executor.spin_once(timeout_sec=0.1)
        finally:
            executor.remove_node(self.node)

    def node_names(self) -> set[str]:
        return {name for name, _ in self.node.get_node_names_and_namespaces()}

    def last_status(self) -> dict[str, str]:
        return self.status[-1] if self.status else {}

    def count(self, key: str) -> int:
        return int(self.last_status().get(key, "0"))

    def send_com_goal(self, x: float, y: float, z: float, frame: str = "world"):
        from geometry_msgs.msg import PointStamped

        goal = PointStamped()
        goal.header.frame_id = frame
        goal.point.x, goal.point.y, goal.point.z = x, y, z
        self.spin_until(lambda: self.goals.get_subscription_count() > 0, "the task manager's goal subscription")
        self.goals.publish(goal)

    def com_at(self, x: float, y: float, after: float, tol: float = 0.01) -> bool:
        late = [c for c in self.com if c[0] >= after]
        return bool(late) and math.hypot(late[-1][1] - x, late[-1][2] - y) < tol


class TestBringup(unittest.TestCase):
    """One test method: its checks build on each other (a goal, then a bad one, then another)."""

    def test_stands_follows_a_com_goal_and_rejects_a_bad_one(self, domain):
        import rclpy.executors  # noqa: F401 (Probe.spin_until)

        p = Probe(domain)
        try:
            p.spin_until(lambda: NODES <= p.node_names(), "the three nodes in the ROS graph")
            # standing: two simulated seconds with the base up and the task manager idle
            p.spin_until(lambda: p.com and p.com[-1][0] >= 2.0, "2 s of simulated time")
            p.spin_until(lambda: p.last_status().get("phase") == "idle", "the task manager idle")
            self.assertGreater(min(p.base_z[-50:]), 0.6, "the base sank: the robot is not standing")
            _, x0, y0, z0 = p.com[-1]
            x1, y1 = x0 + COM_OFFSET[0], y0 + COM_OFFSET[1]

            sent_at = p.com[-1][0]
            p.send_com_goal(x1, y1, z0)
            p.spin_until(lambda: p.count("accepted_goals") == 1, "the CoM goal accepted")
            p.spin_until(lambda: p.com_at(x1, y1, sent_at + 1.0), "the CoM at its goal")

            # a goal in another frame: rejected with its reason; the robot keeps its task, then obeys again
            rejections = p.count("rejections")
            p.send_com_goal(x0, y0, z0, frame="map")
            p.spin_until(lambda: p.count("rejections") == rejections + 1, "the rejection")
            self.assertIn("frame_id 'map'", p.last_status()["last_rejection"])
            self.assertTrue(p.com_at(x1, y1, 0.0), "the CoM left its goal after a rejected one")
            sent_at = p.com[-1][0]
            p.send_com_goal(x0, y0, z0)
            p.spin_until(lambda: p.count("accepted_goals") == 2, "the second goal accepted")
            p.spin_until(lambda: p.com_at(x0, y0, sent_at + 1.0), "the CoM back at its start")
            self.assertGreater(min(p.base_z[-50:]), 0.6, "the robot fell")
        finally:
            p.close()


@launch_testing.post_shutdown_test()
class TestShutdown(unittest.TestCase):
    def test_every_process_exits_cleanly(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info)
