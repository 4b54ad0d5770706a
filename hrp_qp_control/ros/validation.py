"""Validation of the messages the nodes act on: a message is used whole or rejected with a reason.

`Invalid(reason)` names the first problem found. Checks (same on both backends):
- header stamps: nanosec below 1e9, sec >= 0;
- joint name lists: exactly the robot's joints, each once (unknown, missing or repeated names reject);
- arrays: the length of the name list, finite;
- states (controller): joint positions within their range +- `joint_range_tolerance`, joint speeds
  below `max_joint_speed`, odometry in the contract frames (`world` -> `base_link`), a unit
  quaternion (+- `quaternion_tolerance`), base speeds below `max_base_speed`;
- commands (sim_bridge): |effort| at most `effort_limit_factor` times the joint's torque limit
  (a larger finite value is not a torque any actuator was asked for: it is a bug upstream).
`Rejects` counts what was rejected per topic and keeps the latest reason.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from .conversions import time_to_ns
from .state_topics import BASE_FRAME, WORLD_FRAME, JointOrder

_NS = 1_000_000_000


class Invalid(ValueError):
    """A message that must not be used; str() is the reason."""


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


class JointSetMismatch(Invalid):
    """The message names other joints than the robot's (unknown or missing ones)."""


class JointNames(JointOrder):
    """Maps a message's name list to the robot's joint order, accepting only exact name sets."""

    def _map(self, key: tuple) -> np.ndarray:
        unknown = [n for n in key if n not in self._known]
        if unknown:
            raise JointSetMismatch(f"unknown joint(s) {_short(unknown)}")
        if len(set(key)) != len(key):
            raise Invalid(f"repeated joint name(s) {_short(sorted({n for n in key if key.count(n) > 1}))}")
        missing = [n for n in self.joint_names if n not in set(key)]
        if missing:
            raise JointSetMismatch(f"joint(s) missing: {_short(missing)}")
        return super()._map(key)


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
    position_limits: np.ndarray  # (nj, 2), description order
    joint_range_tolerance: float = 0.2  # rad
    max_joint_speed: float = 50.0  # rad/s
    max_base_speed: float = 50.0  # m/s and rad/s
    quaternion_tolerance: float = 0.01


def joint_state(msg, names: JointNames, limits: StateLimits):
    """(stamp, q, qdot, effort or None) in description order, or Invalid."""
    stamp = stamp_ns(msg.header)
    perm = names.permutation(msg.name)
    n = len(perm)
    q = finite(msg.position, n, "position")[perm]
    qd = finite(msg.velocity, n, "velocity")[perm]
    effort = finite(msg.effort, n, "effort")[perm] if len(msg.effort) else None
    tol = limits.joint_range_tolerance
    lo, hi = limits.position_limits[:, 0] - tol, limits.position_limits[:, 1] + tol
    out = np.flatnonzero((q < lo) | (q > hi))
    if out.size:
        j = int(out[0])
        raise Invalid(f"position of {names.joint_names[j]} {q[j]:.4g} rad outside its range")
    fast = np.flatnonzero(np.abs(qd) > limits.max_joint_speed)
    if fast.size:
        raise Invalid(f"velocity of {names.joint_names[int(fast[0])]} above {limits.max_joint_speed:g} rad/s")
    return stamp, q, qd, effort


def odometry(msg, limits: StateLimits):
    """(stamp, position, quaternion xyzw, linear, angular velocity in the base frame), or Invalid."""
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
    return stamp, p, quat / norm, lin, ang


def joint_command(msg, names: JointNames, torque_limits: np.ndarray, effort_limit_factor: float):
    """(stamp, efforts in description order), or Invalid."""
    stamp = stamp_ns(msg.header)
    perm = names.permutation(msg.name)
    tau = finite(msg.effort, len(perm), "effort")[perm]
    over = np.flatnonzero(np.abs(tau) > effort_limit_factor * torque_limits)
    if over.size:
        j = int(over[0])
        raise Invalid(
            f"effort of {names.joint_names[j]} {tau[j]:.4g} N m beyond {effort_limit_factor:g} times its limit"
        )
    return stamp, tau
