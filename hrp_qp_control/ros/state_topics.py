"""The robot-state messages of the topic contract (docs/architecture.md section 3), to and from numpy.

sim_bridge -> controller, task_manager:
  /joint_states           sensor_msgs/JointState   name, position, velocity, effort (applied torque)
  /floating_base/odom     nav_msgs/Odometry        frame `world`, child `base_link`; twist in the child frame
  /imu/data               sensor_msgs/Imu          frame `base_link`: orientation, angular velocity, specific force
  /foot_wrenches/<sole>   geometry_msgs/WrenchStamped  wrench on the sole at its centre, frame = sole site
  /tf                     tf2_msgs/TFMessage       world -> base_link from the odometry, and every link of
                                                   the URDF (ros/view/robot_model.py; for RViz, Foxglove)
controller -> sim_bridge:
  /joint_commands         sensor_msgs/JointState   name + effort; header.stamp = the answered state's stamp
controller (state_source estimated), for comparison with /floating_base/odom:
  /controller/base_estimate  nav_msgs/Odometry     the estimated base, as the odometry

Every state message of one tick carries the same header.stamp (sim time), which pairs them.
Joint order on the wire is the robot description's; a receiver maps names once per name list.

Readers check and parse these messages in ros/state_input.py (the commands: ros/controller_output.py);
the simulator publishes them through `StateOutput`, the MCAP writer (ros/mcap_log.py) writes them
with the same fill helpers.
"""

from __future__ import annotations

import numpy as np

from .conversions import set_quat_xyzw, set_time_ns, set_xyz, to_sequence, xyz
from .middleware.profiles import QosSpec

JOINT_STATES = "/joint_states"
ODOM = "/floating_base/odom"
IMU = "/imu/data"
BASE_ESTIMATE = "/controller/base_estimate"
JOINT_COMMANDS = "/joint_commands"
EFFORT_COMMANDS = "/effort_controller/commands"
COM = "/controller/com"
CLOCK = "/clock"
TF = "/tf"
TF_QOS = QosSpec(reliable=True, depth=100)  # tf2's default for /tf
WORLD_FRAME = "world"
BASE_FRAME = "base_link"


# The state stream's writers and the readers that must see every tick (the task manager's updates
# are keyed to stamps): reliable and deep enough to ride out a reader busy publishing a long
# reference (a keep-last writer would otherwise overwrite samples not yet acknowledged).
STATE_STREAM_QOS = QosSpec(reliable=True, depth=200)


def foot_wrench_topic(sole: str) -> str:
    return f"/foot_wrenches/{sole}"


def fill_joint_state(msg, stamp_ns: int, names, position, velocity, effort):
    set_time_ns(msg.header.stamp, stamp_ns)
    msg.name = list(names)
    msg.position = to_sequence(position)
    msg.velocity = to_sequence(velocity)
    msg.effort = to_sequence(effort)
    return msg


def fill_odometry(msg, stamp_ns: int, base_pos, base_quat_xyzw, lin_vel_body, ang_vel_body):
    set_time_ns(msg.header.stamp, stamp_ns)
    msg.header.frame_id = WORLD_FRAME
    msg.child_frame_id = BASE_FRAME
    set_xyz(msg.pose.pose.position, base_pos)
    set_quat_xyzw(msg.pose.pose.orientation, base_quat_xyzw)
    set_xyz(msg.twist.twist.linear, lin_vel_body)
    set_xyz(msg.twist.twist.angular, ang_vel_body)
    return msg


def fill_imu(msg, stamp_ns: int, reading):
    """sensor_msgs/Imu from an ImuReading (estimation/imu.py), in the base link's frame; the
    covariances are left unknown (zeros: ROS's "not given")."""
    set_time_ns(msg.header.stamp, stamp_ns)
    msg.header.frame_id = BASE_FRAME
    set_quat_xyzw(msg.orientation, reading.orientation)
    set_xyz(msg.angular_velocity, reading.angular_velocity)
    set_xyz(msg.linear_acceleration, reading.linear_acceleration)
    return msg


def fill_tf_from_odometry(tf_msg, transform_cls, odom):
    """/tf as odometry sources publish it: one transform header.frame_id -> child_frame_id, the pose."""
    if not tf_msg.transforms:
        tf_msg.transforms = [transform_cls()]
    t = tf_msg.transforms[0]
    t.header.stamp.sec, t.header.stamp.nanosec = odom.header.stamp.sec, odom.header.stamp.nanosec
    t.header.frame_id, t.child_frame_id = odom.header.frame_id, odom.child_frame_id
    p, q = odom.pose.pose.position, odom.pose.pose.orientation
    t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = p.x, p.y, p.z
    t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z, t.transform.rotation.w = q.x, q.y, q.z, q.w
    return tf_msg


def fill_wrench(msg, stamp_ns: int, frame_id: str, wrench6):
    set_time_ns(msg.header.stamp, stamp_ns)
    msg.header.frame_id = frame_id
    set_xyz(msg.wrench.force, wrench6[:3])
    set_xyz(msg.wrench.torque, wrench6[3:])
    return msg


def wrench_of(msg) -> np.ndarray:
    return np.concatenate([xyz(msg.wrench.force), xyz(msg.wrench.torque)])


class StateOutput:
    """The simulator's state publishers (the state stream's QoS; /clock best effort): every tick
    /joint_states, /floating_base/odom, /imu/data, /foot_wrenches/<sole>, /tf and /clock under one stamp, each
    message built once and refilled. With `robot_model` also the robot for ROS tools (ros/view/
    robot_model.py): its URDF on /robot_description and the fixed joints on /tf_static, latched once,
    and every link on /tf while /tf has a reader (the tree costs ~0.2 ms a tick to fill and send);
    else, and without, /tf holds world -> base_link only (robot_state_publisher adds the links)."""

    def __init__(self, ros, node, desc, log, robot_model: bool = True):
        """`desc`: the robot description (joint order, soles: each wrench is given in its centre site)."""
        msg = ros.msgs.get
        stream = ros.qos_of(STATE_STREAM_QOS)
        self.joint_names = tuple(desc.joint_names)
        self.sole_frames = {n: sole.center_site for n, sole in desc.soles.items()}

        # the per-tick topics through the package's codec (rclpy's conversion of each message
        # costs more than serialising it: ros/middleware/rclpy_backend.py)
        def codec(ros_type: str, topic: str, qos=stream):
            return ros.create_codec_publisher(node, ros_type, topic, qos), ros.codec_message(ros_type)()

        self.joints, self._joints_msg = codec("sensor_msgs/msg/JointState", JOINT_STATES)
        self.odom, self._odom_msg = codec("nav_msgs/msg/Odometry", ODOM)
        self.imu, self._imu_msg = codec("sensor_msgs/msg/Imu", IMU)
        self._wrenches = {s: codec("geometry_msgs/msg/WrenchStamped", foot_wrench_topic(s)) for s in self.sole_frames}
        self._clock, self._clock_msg = codec("rosgraph_msgs/msg/Clock", CLOCK, ros.QOS_CLOCK)
        self.tree, self.urdf = None, None
        if robot_model:
            from hrp_qp_control.robot.urdf import UrdfTree

            from .view import robot_model as rm

            self.urdf = UrdfTree(desc, BASE_FRAME)
            self._description = node.create_publisher(
                msg("std_msgs/msg/String"), rm.ROBOT_DESCRIPTION, ros.qos_of(rm.ROBOT_DESCRIPTION_QOS)
            )
            self._description.publish(rm.description_msg(msg("std_msgs/msg/String"), self.urdf.xml()))
        try:
            TFMessage, self._Transform = msg("tf2_msgs/msg/TFMessage"), msg("geometry_msgs/msg/TransformStamped")
        except ImportError:  # a minimal ROS 2 without tf2_msgs: the rest of the contract is unaffected
            self._tf = None
            log.info("tf2_msgs is not installed: /tf and /tf_static are not published")
            return
        self._tf, self._tf_msg = node.create_publisher(TFMessage, TF, ros.qos_of(TF_QOS)), TFMessage()
        if robot_model:
            assert self.urdf is not None  # made above, with the robot model
            self.tree = rm.TfTree(self.urdf, self.joint_names, self._Transform, TFMessage)
            self._static = node.create_publisher(TFMessage, rm.TF_STATIC, ros.qos_of(rm.TF_STATIC_QOS))
            self._static.publish(self.tree.fill_static(0))

    def publish(self, stamp_ns: int, q, v, tau, wrenches: dict, joint_positions=None, imu=None) -> None:
        """One tick's state: `q`, `v` in pinocchio's convention (robot joint order), `tau` the applied
        joint torques, `wrenches` sole -> (6,) in its frame; `joint_positions` what /joint_states
        carries (the encoders'; default q[7:]), `imu` the IMU sample (estimation/imu.py ImuReading)."""
        positions = q[7:] if joint_positions is None else joint_positions
        fill_joint_state(self._joints_msg, stamp_ns, self.joint_names, positions, v[6:], tau)
        fill_odometry(self._odom_msg, stamp_ns, q[:3], q[3:7], v[:3], v[3:6])
        for sole, (pub, msg) in self._wrenches.items():
            pub.publish(fill_wrench(msg, stamp_ns, self.sole_frames[sole], wrenches[sole]))
        self.joints.publish(self._joints_msg)
        self.odom.publish(self._odom_msg)
        if imu is not None:
            self.imu.publish(fill_imu(self._imu_msg, stamp_ns, imu))
        if self._tf is not None:
            if self.tree is not None and self._tf.get_subscription_count():  # the tree only while read
                self._tf.publish(self.tree.fill(stamp_ns, q[:3], q[3:7], q[7:]))
            else:
                self._tf.publish(fill_tf_from_odometry(self._tf_msg, self._Transform, self._odom_msg))
        set_time_ns(self._clock_msg.clock, stamp_ns)
        self._clock.publish(self._clock_msg)

    def readers(self) -> int:
        """State subscribers matched on /joint_states and on the base's topic: each takes the base
        from /floating_base/odom or (a controller on the estimated base) from /imu/data."""
        base = self.odom.get_subscription_count() + self.imu.get_subscription_count()
        return min(self.joints.get_subscription_count(), base)
