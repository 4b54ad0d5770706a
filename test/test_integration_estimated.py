"""Issue 24 through the nodes over DDS: the controller with state_source estimated reads the joints
and the simulator's IMU, never /floating_base/odom (the discovered graph says which topics its
participant reads), publishes its estimate, and the lifting_feet scenario completes on it."""

import numpy as np
import pytest

from hrp_qp_control.cli.launch import node_commands
from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.ros import state_topics as st
from hrp_qp_control.ros.conversions import quat_xyzw, time_to_ns, xyz
from hrp_qp_control.ros.middleware.graph_probe import discover

from launch_fixtures import ALL_EXITED_CLEANLY, Bringup

pytestmark = [pytest.mark.integration, pytest.mark.slow]


def _controller_reads(b) -> set[str]:
    """The topics the controller's participant subscribes to (it alone writes /joint_commands)."""

    def found():
        rows = discover(1.0, b.env)
        writers = {r["participant"] for r in rows if r.get("topic") == "rt" + st.JOINT_COMMANDS and r["kind"] == "pub"}
        if len(writers) != 1:
            return None
        reads = {r["topic"][2:] for r in rows if r["kind"] == "sub" and r["participant"] in writers}
        return reads if st.JOINT_STATES in reads else None

    return b.wait_until(found, 60.0, "the controller's subscriptions in the graph")


def _up(quat_xyzw) -> np.ndarray:
    """The world's up axis in the base's axes, R^T e_z, of a quaternion x, y, z, w."""
    x, y, z, w = quat_xyzw
    return np.array([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])


def test_lifting_feet_on_the_estimated_base_through_the_nodes():
    robot = RobotDescription.load()
    b = Bringup(
        node_commands(
            scenario="lifting_feet", integral_mode="passivity", extra={"controller": ["-p", "state_source:=estimated"]}
        )
    ).start()
    estimates: dict = {}
    b.node.create_subscription(
        b.ros.msgs.get("nav_msgs/msg/Odometry"),
        st.BASE_ESTIMATE,
        lambda m: estimates.__setitem__(
            time_to_ns(m.header.stamp), (xyz(m.pose.pose.position), quat_xyzw(m.pose.pose.orientation))
        ),
        b.ros.qos_of(st.STATE_STREAM_QOS),
    )
    try:
        reads = _controller_reads(b)
        assert st.IMU in reads and st.ODOM not in reads, reads
        diag = b.wait_until(lambda: b.seen.diagnostics and b.seen.diagnostics[-1], 120.0, "controller diagnostics")
        assert diag["state_source"] == "estimated"
        done = b.scenario_end(400.0)
        assert done["phase"] == "completed", done
    finally:
        codes = b.stop()
    assert codes == ALL_EXITED_CLEANLY, b.log_text()
    b.assert_stood(robot)
    # the estimate the controller used, against the truth of the same ticks
    common = sorted(set(estimates) & set(b.seen.odom))
    assert len(common) > 1000
    height = np.array([estimates[s][0][2] - b.seen.odom[s][0][2] for s in common])
    tilt = []
    for s in common:
        up = [_up(q) for q in (estimates[s][1], b.seen.odom[s][1])]
        tilt.append(np.arccos(np.clip(up[0] @ up[1], -1.0, 1.0)))
    assert np.sqrt(np.mean(height**2)) < 5e-3 and np.sqrt(np.mean(np.square(tilt))) < 1e-2
    assert np.abs(height).max() > 0  # an estimate, not the odometry forwarded
