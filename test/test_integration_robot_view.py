"""The simulator bridge as ROS viewing tools see it, over DDS: its URDF latched on /robot_description
(a reader joining late gets it; pinocchio's URDF loader parses it, with the robot's joints), every
link on /tf and /tf_static, and the tree composed from the wire matching pinocchio's forward
kinematics of that URDF at the published joint states within 1e-9. For the packaged HRP-5P-like and
TALOS and a robot given as a file; and with `robot_model:=false` (robot_state_publisher's set-up)
world -> base_link only."""

from __future__ import annotations

import sys

import numpy as np
import pinocchio as pin
import pytest

from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.runtime.resources import config_path
from hrp_qp_control.ros import state_topics as st
from hrp_qp_control.ros.conversions import as_array, time_to_ns
from hrp_qp_control.ros.view import robot_model as rm

from launch_fixtures import Bringup, here_or_on_dds
from small_humanoid import write_small_humanoid

pytestmark = pytest.mark.integration


class _Run:
    """The bridge alone, a stand-in controller answering zeros once `answering` is set, and readers
    of /tf and /joint_states."""

    def __init__(self, *params):
        argv = [sys.executable, "-m", "sim_bridge.bridge_node", "--ros-args"]
        argv += ["--params-file", str(config_path("sim_bridge.yaml")), "-p", "max_sim_time:=0.05"]
        for p in params:
            argv += ["-p", p]
        b = self.b = Bringup({"sim_bridge": argv}).start()
        self.answering, self.last_state = False, None
        self.tf: dict[int, dict] = {}  # stamp -> child -> (parent, SE3)
        self.joints: dict[int, tuple] = {}  # stamp -> (names, positions)
        self.latched: dict[str, object] = {}
        msg = b.ros.msgs.get
        self.JointState = msg("sensor_msgs/msg/JointState")
        self.commands = b.node.create_publisher(self.JointState, st.JOINT_COMMANDS, b.ros.QOS_STATE)
        b.node.create_subscription(self.JointState, st.JOINT_STATES, self._state, b.ros.qos_of(st.STATE_STREAM_QOS))
        b.node.create_subscription(msg("tf2_msgs/msg/TFMessage"), st.TF, self._tf, b.ros.qos_of(st.TF_QOS))

    def _state(self, m):
        self.joints[time_to_ns(m.header.stamp)] = (tuple(m.name), as_array(m.position))
        self.last_state = m
        if self.answering:
            self.answer(m)

    def answer(self, m):
        reply = self.JointState(name=list(m.name), effort=[0.0] * len(m.name))
        reply.header.stamp = m.header.stamp
        self.commands.publish(reply)

    def _tf(self, m):
        for t in m.transforms:
            self.tf.setdefault(time_to_ns(t.header.stamp), {})[t.child_frame_id] = (t.header.frame_id, _pose(t))

    def join_late(self):
        """Readers of the latched topics created after the bridge published them."""
        b, msg = self.b, self.b.ros.msgs.get
        for topic, kind, qos in (
            (rm.ROBOT_DESCRIPTION, "std_msgs/msg/String", rm.ROBOT_DESCRIPTION_QOS),
            (rm.TF_STATIC, "tf2_msgs/msg/TFMessage", rm.TF_STATIC_QOS),
        ):
            b.node.create_subscription(
                msg(kind), topic, lambda m, t=topic: self.latched.__setitem__(t, m), b.ros.qos_of(qos)
            )

    def run(self) -> None:
        """Answer from now on (the state held meanwhile first), to the end of the run."""
        self.answering = True
        self.answer(self.last_state)
        codes = self.b.run_to_end("sim_bridge", 120.0)
        assert codes == {"sim_bridge": 0}, self.b.log_text()


def _pose(t) -> pin.SE3:
    r, p = t.transform.rotation, t.transform.translation
    return pin.SE3(pin.Quaternion(r.w, r.x, r.y, r.z).toRotationMatrix(), np.array([p.x, p.y, p.z]))


@pytest.mark.parametrize("robot", ["hrp5p_like", "talos", "file"])
def test_the_urdf_is_latched_and_every_link_on_tf_is_pinocchios_kinematics(request, robot, tmp_path):
    if not here_or_on_dds(request):  # the sourced ROS 2 lacks the viewers' messages
        return
    robot = str(write_small_humanoid(tmp_path)) if robot == "file" else robot
    desc = RobotDescription.load(robot)
    r = _Run(f"robot:={robot}")
    r.b.wait_until(lambda: r.last_state is not None, 60.0, "the first state")  # long after the latched ones
    r.join_late()
    r.b.wait_until(lambda: len(r.latched) == 2, 120.0, "/robot_description and /tf_static to a late reader")
    r.run()

    urdf = r.latched[rm.ROBOT_DESCRIPTION].data
    model = pin.buildModelFromXML(urdf, pin.JointModelFreeFlyer())
    data = model.createData()
    assert {model.names[i] for i in range(2, model.njoints)} == set(desc.joint_names)
    links = {f.name for f in model.frames if f.type == pin.FrameType.BODY}
    static = {t.child_frame_id: (t.header.frame_id, _pose(t)) for t in r.latched[rm.TF_STATIC].transforms}
    assert r.tf and set(r.tf) == set(r.joints)  # one /tf per state, the state's stamp
    for stamp, moving in r.tf.items():
        tree = {**moving, **static}
        assert set(tree) == links, set(tree) ^ links  # every link of the URDF, once
        names, positions = r.joints[stamp]
        q = pin.neutral(model)
        q[:7] = pin.SE3ToXYZQUAT(moving[st.BASE_FRAME][1])
        for name, value in zip(names, positions):
            q[model.joints[model.getJointId(name)].idx_q] = value
        pin.framesForwardKinematics(model, data, q)
        for link in links:
            pose, frame = pin.SE3.Identity(), link
            while frame != st.WORLD_FRAME:
                frame, step = tree[frame]
                pose = step * pose
            f = data.oMf[model.getFrameId(link)]
            assert np.abs(pose.homogeneous - f.homogeneous).max() < 1e-9, (stamp, link)


def test_without_the_robot_model_only_the_base_is_on_tf(request):
    if not here_or_on_dds(request):  # the sourced ROS 2 lacks the viewers' messages
        return
    r = _Run("robot_model:=false")
    r.join_late()
    r.b.wait_until(lambda: r.last_state is not None, 60.0, "the first state")
    r.run()
    assert r.tf and all(set(children) == {st.BASE_FRAME} for children in r.tf.values())
    assert r.latched == {}  # no /robot_description, no /tf_static: robot_state_publisher publishes them
