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
"""

from __future__ import annotations

import numpy as np

from hrp_qp_control.robot.state import RobotState
from .conversions import as_array, quat_xyzw, set_quat_xyzw, set_time_ns, set_xyz, time_to_ns, to_sequence, xyz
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


class JointOrder:
    """Maps a message's joint name list to the description order (cached per name list)."""

    CACHE = 64  # name lists remembered: a stream of ever-new lists (hostile input) must not grow it

    def __init__(self, joint_names):
        self.joint_names = tuple(joint_names)
        self._known = frozenset(self.joint_names)
        self._cache: dict[tuple, np.ndarray] = {}

    def permutation(self, names) -> np.ndarray:
        """idx such that values_in_description_order = values[idx]."""
        key = tuple(names)
        perm = self._cache.get(key)
        if perm is None:
            perm = self._map(key)
            if len(self._cache) < self.CACHE:
                self._cache[key] = perm
        return perm

    def _map(self, key: tuple) -> np.ndarray:
        """KeyError naming the joints the list lacks (extra names are ignored)."""
        where = {n: i for i, n in enumerate(key)}
        missing = [n for n in self.joint_names if n not in where]
        if missing:
            raise KeyError(f"joints missing from the message: {missing}")
        return np.array([where[n] for n in self.joint_names], dtype=int)

    def efforts(self, msg) -> np.ndarray:
        return as_array(msg.effort)[self.permutation(msg.name)]


def robot_state(joints_msg, odom_msg, order: JointOrder) -> RobotState:
    """RobotState (pinocchio convention, description joint order) from one tick's messages."""
    perm = order.permutation(joints_msg.name)
    pose, twist = odom_msg.pose.pose, odom_msg.twist.twist
    q = np.concatenate([xyz(pose.position), quat_xyzw(pose.orientation), as_array(joints_msg.position)[perm]])
    v = np.concatenate([xyz(twist.linear), xyz(twist.angular), as_array(joints_msg.velocity)[perm]])
    stamp = time_to_ns(joints_msg.header.stamp)
    effort = as_array(joints_msg.effort)
    return RobotState(t=stamp * 1e-9, q=q, v=v, tau_measured=effort[perm] if effort.size else None, stamp=stamp)


class StatePairing:
    """Pairs /joint_states and /floating_base/odom messages by header stamp.

    `add_joints` / `add_odom` return (joints, odom) once both halves of a stamp are in, else None.
    Halves older than a completed pair are dropped (counted): the state stream is in order. A pair
    older than the last one starts a new stream: the old stream's leftover halves are dropped too.
    """

    def __init__(self, keep: int = 50):
        self._joints: dict[int, object] = {}
        self._odom: dict[int, object] = {}
        self.keep = keep
        self.dropped = 0
        self.last_stamp: int | None = None

    def add_joints(self, msg):
        return self._add(time_to_ns(msg.header.stamp), msg, self._joints, self._odom, first=True)

    def add_odom(self, msg):
        return self._add(time_to_ns(msg.header.stamp), msg, self._odom, self._joints, first=False)

    def _add(self, stamp, msg, mine, other, first):
        partner = other.pop(stamp, None)
        if partner is None:
            mine[stamp] = msg
            if len(mine) > self.keep:
                mine.pop(min(mine))
                self.dropped += 1
            return None
        # a pair older than the last one is a new stream (a restarted simulator): the old stream's
        # unpaired halves, stamped after its last pair, would pair with the new one's later
        last = self.last_stamp
        dead_after = last if last is not None and stamp < last else None
        self.last_stamp = stamp
        for pending in (self._joints, self._odom):
            for s in [s for s in pending if s < stamp or (dead_after is not None and s > dead_after)]:
                del pending[s]
                self.dropped += 1
        return (msg, partner) if first else (partner, msg)
