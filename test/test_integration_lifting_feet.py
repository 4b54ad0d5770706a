"""Issue 5 through the nodes over DDS: the lifting_feet scenario in passivity mode completes without
a fall, the left foot rises by the commanded height while the right sole keeps carrying the robot
(its measured wrench), and a foot goal that would lift the only support sole is rejected meanwhile."""

import numpy as np
import pytest
import yaml

from hrp_qp_control.cli.launch import node_commands
from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.tasking.task_manager import ConfigurationMeasure
from hrp_qp_control.runtime.resources import config_path
from hrp_qp_control.ros.state_input import JointMap

from launch_fixtures import ALL_EXITED_CLEANLY, Bringup

pytestmark = [pytest.mark.integration, pytest.mark.slow]


def _lift_height() -> float:
    phases = yaml.safe_load(config_path("scenarios/lifting_feet.yaml").read_text())["phases"]
    return next(p for p in phases if p["name"] == "lift_left")["targets"]["left_foot"]["offset"][2]


def test_lifting_feet_passivity_through_the_nodes():
    robot = RobotDescription.load()
    # the observer reads /joint_states too: the simulator waits for it as a third state subscriber
    b = Bringup(
        node_commands(
            scenario="lifting_feet", integral_mode="passivity", extra={"sim_bridge": ["-p", "wait_for_subscribers:=3"]}
        ),
        joints=True,
    ).start()
    try:
        single = b.wait_status(lambda s: s.get("active_contacts") == "right", 240.0, "the left sole released")
        assert single["phase"].endswith("lift_left")

        def lift_right(m):  # the right sole is now the only support
            m.header.frame_id = "world"
            m.pose.position.x, m.pose.position.y, m.pose.position.z = 0.0, -0.1, 0.2
            m.pose.orientation.w = 1.0

        b.publish("geometry_msgs/msg/PoseStamped", "/task_manager/right_foot/pose_goal", lift_right)
        rejected = b.wait_status(lambda s: s.get("rejections") == "1", 120.0, "rejection of lifting the only support")
        assert "only support" in rejected["last_rejection"]

        done = b.scenario_end(300.0)
        assert done["phase"] == "completed", done
        assert done["active_contacts"] == "left,right"
    finally:
        codes = b.stop()
    assert codes == ALL_EXITED_CLEANLY, b.log_text()
    b.assert_stood(robot)

    # left foot height from the recorded joint states and odometry (the exact model's kinematics)
    measure, order = ConfigurationMeasure(robot), JointMap(robot.joint_names)
    stamps = sorted(set(b.seen.joints) & set(b.seen.odom))[::4]
    left_z, right_fz = [], []
    for s in stamps:
        names, positions = b.seen.joints[s]
        (p, quat) = b.seen.odom[s]
        q = np.concatenate([p, quat, positions[order.permutation(names)]])
        left_z.append(measure(q)["left_foot"].pos[2])
        right_fz.append(b.seen.wrenches["right"].get(s, np.full(6, np.nan))[2])
    left_z, right_fz = np.array(left_z), np.array(right_fz)
    rise = left_z - left_z[0]
    assert abs(rise.max() - _lift_height()) < 0.01, rise.max()
    lifted = rise > 0.01
    assert lifted.sum() > 50  # 0.2 s of samples at 20 ms
    weight = robot_weight(robot)
    # while the left foot is up, the right sole carries the robot (its measured normal force)
    assert np.nanmin(right_fz[lifted]) > 0.5 * weight, np.nanmin(right_fz[lifted])


def robot_weight(robot) -> float:
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(robot.model_path))
    return float(m.body_mass.sum() * 9.81)
