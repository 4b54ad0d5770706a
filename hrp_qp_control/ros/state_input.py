"""The state input every node that follows the robot shares: /joint_states + /floating_base/odom
(ros/state_topics.py) in, `RobotState` out; or, for a controller on an estimated base,
/joint_states + /imu/data, the IMU sample in the state's extras (`IMU_EXTRA`) and its base left
for the estimator (`StateInput(base="imu")`).

Each message is checked once, and what the check parsed (a `JointReading`, an `OdometryReading`)
is what travels on: the two halves of a tick are paired by stamp (`StatePairing`), made a
RobotState (pinocchio convention, robot joint order), and a state stamped before the previous one
is the first of a new simulation (the stream is in order: only a restarted simulator goes back).
A rejected message is counted per topic with its reason (`rejects`). Joint states naming the same
other joint set `MISMATCH_STATES` times in a row, before any had the robot's, are another robot's:
said once (`robot_mismatch`).

A message is used whole or rejected; `Invalid(reason)` names the first problem found. Checks (the
same on both backends; the commands' in ros/controller_output.py share the first three):
- header stamps: nanosec below 1e9, sec >= 0;
- joint name lists: exactly the robot's joints, each once (unknown, missing or repeated names reject);
- arrays: the length of the name list, finite;
- joint positions within their range +- `joint_range_tolerance`, joint speeds below
  `max_joint_speed`, odometry in the contract frames (`world` -> `base_link`), a unit quaternion
  (+- `quaternion_tolerance`), base speeds below `max_base_speed`; IMU samples in `base_link`, a unit
  quaternion, angular velocities below `max_base_speed`, specific forces below `max_specific_force`.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from hrp_qp_control.estimation.imu import ImuReading
from hrp_qp_control.robot.state import RobotState
from . import state_topics as st
from .conversions import time_to_ns
from .middleware.cdr import header_stamp_ns

MISMATCH_STATES = 3
IMU_EXTRA = "imu"  # a state's extras key: its ImuReading (base="imu")
BASE_INPUTS = ("odometry", "imu")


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
    max_specific_force: float = 1000.0  # m/s^2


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
    if msg.header.frame_id != st.WORLD_FRAME or msg.child_frame_id != st.BASE_FRAME:
        raise Invalid(
            f"frames {str(msg.header.frame_id)[:40]!r} -> {str(msg.child_frame_id)[:40]!r}, "
            f"expected {st.WORLD_FRAME!r} -> {st.BASE_FRAME!r}"
        )
    pose, twist = msg.pose.pose, msg.twist.twist
    p = _vec(pose.position, "base position")
    quat = _unit_quaternion(pose.orientation, limits, "base orientation")
    lin, ang = _vec(twist.linear, "base linear velocity"), _vec(twist.angular, "base angular velocity")
    if max(np.abs(lin).max(), np.abs(ang).max()) > limits.max_base_speed:
        raise Invalid(f"base velocity above {limits.max_base_speed:g}")
    if np.abs(p).max() > 1e6:
        raise Invalid("base position beyond 1000 km")
    return OdometryReading(stamp, p, quat, lin, ang)


@dataclass(frozen=True)
class ImuSample:
    """A valid /imu/data message."""

    stamp: int
    reading: ImuReading


def _unit_quaternion(o, limits: StateLimits, what: str) -> np.ndarray:
    quat = np.array([o.x, o.y, o.z, o.w], dtype=float)
    with np.errstate(over="ignore"):
        norm = np.linalg.norm(quat)  # inf for huge components: rejected below
    if not np.all(np.isfinite(quat)) or abs(norm - 1.0) > limits.quaternion_tolerance:
        raise Invalid(f"{what} is not a unit quaternion")
    return quat


def imu(msg, limits: StateLimits) -> ImuSample:
    """The message's sample, or Invalid."""
    stamp = stamp_ns(msg.header)
    if msg.header.frame_id != st.BASE_FRAME:
        raise Invalid(f"frame {str(msg.header.frame_id)[:40]!r}, expected {st.BASE_FRAME!r}")
    quat = _unit_quaternion(msg.orientation, limits, "IMU orientation")
    gyro, acc = _vec(msg.angular_velocity, "angular velocity"), _vec(msg.linear_acceleration, "linear acceleration")
    if np.abs(gyro).max() > limits.max_base_speed:
        raise Invalid(f"angular velocity above {limits.max_base_speed:g} rad/s")
    if np.abs(acc).max() > limits.max_specific_force:
        raise Invalid(f"linear acceleration above {limits.max_specific_force:g} m/s^2")
    return ImuSample(stamp, ImuReading(stamp * 1e-9, quat, gyro, acc))


@dataclass(frozen=True)
class Arrival:
    """What one state message brought: a state, a rejection, or neither (half a tick so far)."""

    state: RobotState | None = None
    new_simulation: bool = False  # `state` is the first of a new simulation
    rejected: str | None = None  # "topic: reason"
    stamp: int | None = None  # a rejected message's stamp, if it has a valid one
    robot_mismatch: bool = False  # this rejection showed the simulator runs another robot


HALF_TICK = Arrival()


class StatePairing:
    """Pairs the joint and odometry readings of one stamp.

    `add` returns (joints, odometry) once both halves of a stamp are in, else None. Halves older than
    a completed pair are dropped (counted): the state stream is in order. A pair older than the last
    one starts a new stream: the old stream's leftover halves are dropped too.
    """

    def __init__(self, keep: int = 50):
        self._halves: tuple[dict, dict] = ({}, {})  # joints, odometry: stamp -> reading
        self.keep = keep
        self.dropped = 0
        self.last_stamp: int | None = None

    def add(self, reading, odometry: bool):
        stamp = reading.stamp
        mine, other = self._halves[odometry], self._halves[not odometry]
        partner = other.pop(stamp, None)
        if partner is None:
            mine[stamp] = reading
            if len(mine) > self.keep:
                mine.pop(min(mine))
                self.dropped += 1
            return None
        # a pair older than the last one is a new stream (a restarted simulator): the old stream's
        # unpaired halves, stamped after its last pair, would pair with the new one's later
        last = self.last_stamp
        dead_after = last if last is not None and stamp < last else None
        self.last_stamp = stamp
        for pending in self._halves:
            for s in [s for s in pending if s < stamp or (dead_after is not None and s > dead_after)]:
                del pending[s]
                self.dropped += 1
        return (partner, reading) if odometry else (reading, partner)


def robot_state(joints: JointReading, odom: OdometryReading) -> RobotState:
    """One tick's readings as a RobotState (pinocchio convention: base pose and twist, then the joints)."""
    q = np.concatenate([odom.position, odom.quaternion_xyzw, joints.position])
    v = np.concatenate([odom.linear, odom.angular, joints.velocity])
    return RobotState(t=joints.stamp * 1e-9, q=q, v=v, tau_measured=joints.effort, stamp=joints.stamp)


def robot_state_with_imu(joints: JointReading, sample: ImuSample) -> RobotState:
    """One tick's joints and IMU sample as a RobotState: the base at the origin at rest (the
    estimator replaces it), the sample in extras[IMU_EXTRA]."""
    q = np.concatenate([np.zeros(3), [0.0, 0.0, 0.0, 1.0], joints.position])
    v = np.concatenate([np.zeros(6), joints.velocity])
    state = RobotState(t=joints.stamp * 1e-9, q=q, v=v, tau_measured=joints.effort, stamp=joints.stamp)
    state.extras[IMU_EXTRA] = sample.reading
    return state


class StateInput:
    def __init__(self, robot, joint_range_tolerance: float, max_joint_speed: float, base: str = "odometry"):
        """`robot`: the RobotDescription the states must be of; `base`: where the floating base
        comes from, /floating_base/odom (`odometry`) or /imu/data (`imu`, for an estimator)."""
        if base not in BASE_INPUTS:
            raise ValueError(f"base must be one of {', '.join(BASE_INPUTS)}, not {base!r}")
        self.robot, self.base = robot, base
        self.joints = JointMap(robot.joint_names)
        position_limits = np.asarray(robot.position_limits, dtype=float)
        self.limits = StateLimits(position_limits, joint_range_tolerance, max_joint_speed)
        self.rejects = Rejects()
        self.pairing = StatePairing()
        self.last_stamp: int | None = None  # of the last state
        self.ever_valid = False  # a joint state with the robot's joint set has arrived
        self.robot_mismatch: str | None = None  # the joint states are another robot's: why
        self._mismatch: tuple[tuple | None, int] = (None, 0)  # the other joint set, states in a row

    def subscribe(self, ros, node, qos, on_arrival, guard, wanted=None) -> None:
        """Subscribe both topics: each message's Arrival goes to `on_arrival`; `guard(fn, what)` makes
        each callback one that never raises (ros/startup.py guarded).

        `wanted(stamp_ns) -> bool`: read only the messages of the stamps it wants (from the bytes'
        header, before anything else is decoded; the rest are not checked either), for a node that
        follows the state at a lower rate than it is published."""
        base = ("nav_msgs/msg/Odometry", st.ODOM, self.odometry)
        if self.base == "imu":
            base = ("sensor_msgs/msg/Imu", st.IMU, self.imu)
        for kind, topic, read in (("sensor_msgs/msg/JointState", st.JOINT_STATES, self.joint_state), base):
            if wanted is None:  # the package's codec: on rclpy 0.2 ms a state against 0.3 (rclpy's classes)
                take = lambda m, read=read: on_arrival(read(m))
                ros.create_codec_subscription(node, kind, topic, guard(take, topic), qos)
                continue
            cls = ros.codec_message(kind)

            def take_if_wanted(data: bytes, read=read, cls=cls) -> None:
                if wanted(header_stamp_ns(data)):
                    on_arrival(read(cls.deserialize(data)))

            ros.create_wire_subscription(node, kind, topic, guard(take_if_wanted, topic), qos)

    def joint_state(self, msg) -> Arrival:
        try:
            reading = joint_state(msg, self.joints, self.limits)
        except Invalid as e:
            return self._rejected(st.JOINT_STATES, msg, e)
        self.ever_valid = True
        return self._paired(self.pairing.add(reading, odometry=False))

    def odometry(self, msg) -> Arrival:
        try:
            reading = odometry(msg, self.limits)
        except Invalid as e:
            return self._rejected(st.ODOM, msg, e)
        return self._paired(self.pairing.add(reading, odometry=True))

    def imu(self, msg) -> Arrival:
        try:
            sample = imu(msg, self.limits)
        except Invalid as e:
            return self._rejected(st.IMU, msg, e)
        return self._paired(self.pairing.add(sample, odometry=True))

    def _paired(self, pair) -> Arrival:
        if pair is None:
            return HALF_TICK
        state = robot_state_with_imu(*pair) if self.base == "imu" else robot_state(*pair)
        new = self.last_stamp is not None and state.stamp < self.last_stamp
        self.last_stamp = state.stamp
        return Arrival(state=state, new_simulation=new)

    def _rejected(self, topic: str, msg, e: Invalid) -> Arrival:
        reason = self.rejects.add(topic, e)
        try:
            stamp: int | None = stamp_ns(msg.header)
        except Invalid:
            stamp = None
        return Arrival(
            rejected=reason, stamp=stamp, robot_mismatch=topic == st.JOINT_STATES and self._other_robot(msg, e)
        )

    def _other_robot(self, msg, e: Invalid) -> bool:
        """True once: the same other joint set in every joint state from the first one on."""
        names = tuple(msg.name) if isinstance(e, JointSetMismatch) else None
        seen, run = self._mismatch
        run = run + 1 if names is not None and names == seen else 1 if names is not None else 0
        self._mismatch = (names, run)
        if self.ever_valid or run < MISMATCH_STATES or self.robot_mismatch is not None:
            return False
        self.robot_mismatch = (
            f"the simulator's joints are not those of {self.robot.summary()}: {e}; "
            "run the simulator and this node with the same robot parameter"
        )
        return True
