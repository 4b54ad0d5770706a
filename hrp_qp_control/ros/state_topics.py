"""The robot-state messages of the topic contract (docs/architecture.md section 3), to and from numpy.

sim_bridge -> controller, task_manager:
  /joint_states           sensor_msgs/JointState   name, position, velocity, effort (applied torque)
  /floating_base/odom     nav_msgs/Odometry        frame `world`, child `base_link`; twist in the child frame
  /foot_wrenches/<sole>   geometry_msgs/WrenchStamped  wrench on the sole at its centre, frame = sole site
  /tf                     tf2_msgs/TFMessage       world -> base_link from the odometry (for RViz, Foxglove)
controller -> sim_bridge:
  /joint_commands         sensor_msgs/JointState   name + effort; header.stamp = the answered state's stamp

Every state message of one tick carries the same header.stamp (sim time), which pairs them.
Joint order on the wire is the robot description's; a receiver maps names once per name list.

Readers check and parse these messages in ros/state_input.py (the commands: ros/controller_output.py).
"""

from __future__ import annotations

import numpy as np

from .conversions import set_quat_xyzw, set_time_ns, set_xyz, to_sequence, xyz
from .middleware.profiles import QosSpec

JOINT_STATES = "/joint_states"
ODOM = "/floating_base/odom"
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
