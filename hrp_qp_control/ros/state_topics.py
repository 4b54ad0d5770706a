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

To: `fill_*`. From: the messages a node acts on are used whole or rejected with a reason; each
check parses what it checks and returns it (a `JointReading`, an `OdometryReading`, a command's
efforts), so a message is read once and what was checked is what is used (ros/state_input.py).
`Invalid(reason)` names the first problem found. Checks (same on both backends):
- header stamps: nanosec below 1e9, sec >= 0;
- joint name lists: exactly the robot's joints, each once (unknown, missing or repeated names reject);
- arrays: the length of the name list, finite;
- states: joint positions within their range +- `joint_range_tolerance`, joint speeds below
  `max_joint_speed`, odometry in the contract frames (`world` -> `base_link`), a unit quaternion
  (+- `quaternion_tolerance`), base speeds below `max_base_speed`;
- commands (sim_bridge): |effort| at most `effort_limit_factor` times the joint's torque limit
  (a larger finite value is not a torque any actuator was asked for: it is a bug upstream).
`Rejects` counts what was rejected per topic and keeps the latest reason.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from .conversions import set_quat_xyzw, set_time_ns, set_xyz, time_to_ns, to_sequence, xyz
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


# -- from the wire, checked ------------------------------------------------------------------------
_NS = 1_000_000_000


class Invalid(ValueError):
    """A message that must not be used; str() is the reason."""


class JointSetMismatch(Invalid):
    """The message names other joints than the robot's (unknown or missing ones)."""


class Rejects:
    def __init__(self):
        self.by_topic: Counter = Counter()
        self.last = ""

    @property
    def total(self) -> int:
        return sum(self.by_topic.values())

    def add(self, topic: str, reason) -> str:
        self.by_topic[topic] += 1
        self.last = f"{topic}: {reason}"
        return self.last


def stamp_ns(header) -> int:
    sec, nanosec = int(header.stamp.sec), int(header.stamp.nanosec)
    if sec < 0 or not 0 <= nanosec < _NS:
        raise Invalid(f"bad stamp ({sec} s, {nanosec} ns)")
    return time_to_ns(header.stamp)


class JointMap:
    """A message's joint name list mapped to the robot's joint order: exactly the robot's joints, each
    once, in any order (cached per name list)."""

    CACHE = 64  # name lists remembered: a stream of ever-new lists (hostile input) must not grow it

    def __init__(self, joint_names):
        self.joint_names = tuple(joint_names)
        self._known = frozenset(self.joint_names)
        self._cache: dict[tuple, np.ndarray] = {}

    def permutation(self, names) -> np.ndarray:
        """idx such that values_in_robot_order = values[idx]; Invalid (JointSetMismatch: other joints)."""
        key = tuple(names)
        perm = self._cache.get(key)
        if perm is None:
            perm = self._map(key)
            if len(self._cache) < self.CACHE:
                self._cache[key] = perm
        return perm

    def _map(self, key: tuple) -> np.ndarray:
        unknown = [n for n in key if n not in self._known]
        if unknown:
            raise JointSetMismatch(f"unknown joint(s) {_short(unknown)}")
        if len(set(key)) != len(key):
            raise Invalid(f"repeated joint name(s) {_short(sorted({n for n in key if key.count(n) > 1}))}")
        where = {n: i for i, n in enumerate(key)}
        missing = [n for n in self.joint_names if n not in where]
        if missing:
            raise JointSetMismatch(f"joint(s) missing: {_short(missing)}")
        return np.array([where[n] for n in self.joint_names], dtype=int)


def _short(items, n: int = 4) -> str:
    items = [repr(str(i)[:40]) for i in items]
    return ", ".join(items[:n]) + (f" (+{len(items) - n} more)" if len(items) > n else "")


def finite(values, n: int, what: str) -> np.ndarray:
    try:
        a = np.asarray(values, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise Invalid(f"{what}: not numbers") from None
    if a.ndim != 1 or a.size != n:
        raise Invalid(f"{what}: {a.size} values for {n} joints")
    if not np.all(np.isfinite(a)):
        raise Invalid(f"{what}: non-finite value at index {int(np.flatnonzero(~np.isfinite(a))[0])}")
    return a


def _vec(v, what: str) -> np.ndarray:
    a = np.array([v.x, v.y, v.z], dtype=float)
    if not np.all(np.isfinite(a)):
        raise Invalid(f"{what}: non-finite value")
    return a


@dataclass(frozen=True)
class StateLimits:
    """What a state may be (params/common.py defines the two that are parameters)."""

    position_limits: np.ndarray  # (nj, 2), robot order
    joint_range_tolerance: float  # rad
    max_joint_speed: float  # rad/s
    max_base_speed: float = 50.0  # m/s and rad/s
    quaternion_tolerance: float = 0.01


@dataclass(frozen=True)
class JointReading:
    """A valid /joint_states message, in robot joint order."""

    stamp: int
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray | None  # None: the message has no efforts


@dataclass(frozen=True)
class OdometryReading:
    """A valid /floating_base/odom message (twist in the base frame)."""

    stamp: int
    position: np.ndarray
    quaternion_xyzw: np.ndarray  # as sent: a unit quaternion within quaternion_tolerance
    linear: np.ndarray
    angular: np.ndarray


def joint_state(msg, joints: JointMap, limits: StateLimits) -> JointReading:
    """The message's reading, or Invalid."""
    stamp = stamp_ns(msg.header)
    perm = joints.permutation(msg.name)
    n = len(perm)
    q = finite(msg.position, n, "position")[perm]
    qd = finite(msg.velocity, n, "velocity")[perm]
    effort = finite(msg.effort, n, "effort")[perm] if len(msg.effort) else None
    tol = limits.joint_range_tolerance
    lo, hi = limits.position_limits[:, 0] - tol, limits.position_limits[:, 1] + tol
    out = np.flatnonzero((q < lo) | (q > hi))
    if out.size:
        j = int(out[0])
        raise Invalid(f"position of {joints.joint_names[j]} {q[j]:.4g} rad outside its range")
    fast = np.flatnonzero(np.abs(qd) > limits.max_joint_speed)
    if fast.size:
        raise Invalid(f"velocity of {joints.joint_names[int(fast[0])]} above {limits.max_joint_speed:g} rad/s")
    return JointReading(stamp, q, qd, effort)


def odometry(msg, limits: StateLimits) -> OdometryReading:
    """The message's reading, or Invalid."""
    stamp = stamp_ns(msg.header)
    if msg.header.frame_id != WORLD_FRAME or msg.child_frame_id != BASE_FRAME:
        raise Invalid(
            f"frames {str(msg.header.frame_id)[:40]!r} -> {str(msg.child_frame_id)[:40]!r}, "
            f"expected {WORLD_FRAME!r} -> {BASE_FRAME!r}"
        )
    pose, twist = msg.pose.pose, msg.twist.twist
    p = _vec(pose.position, "base position")
    o = pose.orientation
    quat = np.array([o.x, o.y, o.z, o.w], dtype=float)
    with np.errstate(over="ignore"):
        norm = np.linalg.norm(quat)  # inf for huge components: rejected below
    if not np.all(np.isfinite(quat)) or abs(norm - 1.0) > limits.quaternion_tolerance:
        raise Invalid("base orientation is not a unit quaternion")
    lin, ang = _vec(twist.linear, "base linear velocity"), _vec(twist.angular, "base angular velocity")
    if max(np.abs(lin).max(), np.abs(ang).max()) > limits.max_base_speed:
        raise Invalid(f"base velocity above {limits.max_base_speed:g}")
    if np.abs(p).max() > 1e6:
        raise Invalid("base position beyond 1000 km")
    return OdometryReading(stamp, p, quat, lin, ang)


def joint_command(msg, joints: JointMap, torque_limits: np.ndarray, effort_limit_factor: float):
    """(stamp, efforts in robot order), or Invalid."""
    stamp = stamp_ns(msg.header)
    perm = joints.permutation(msg.name)
    tau = finite(msg.effort, len(perm), "effort")[perm]
    over = np.flatnonzero(np.abs(tau) > effort_limit_factor * torque_limits)
    if over.size:
        j = int(over[0])
        raise Invalid(
            f"effort of {joints.joint_names[j]} {tau[j]:.4g} N m beyond {effort_limit_factor:g} times its limit"
        )
    return stamp, tau
