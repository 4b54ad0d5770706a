"""Desired trajectories: LSPB (linear segment with parabolic blends, Spong et al. ch. 5).

A move from a to b is a straight line (in R^n, or the geodesic of SO(3)) travelled with a
scalar path coordinate sigma(tau), 0 -> h (h = |b - a|, or the rotation angle):

    0 <= tau < tb          sigma = a tau^2 / 2            (parabolic blend, acceleration +a)
    tb <= tau < tf - tb    sigma = V (tau - tb / 2)       (linear segment, cruise velocity V)
    tf - tb <= tau <= tf   sigma = h - a (tf - tau)^2 / 2 (parabolic blend, acceleration -a)

with V = a tb and h = V (tf - tb). Velocity and acceleration limits bound |sigma'| and |sigma''|,
i.e. the Euclidean norm of the vector's rate (the angular speed for rotations).

Multi-waypoint trajectories chain one LSPB per segment: each stops at its waypoint, so position and
velocity are continuous (zero velocity at every waypoint) and the waypoints are met exactly at their
times. All trajectories hold their start before t0 and their goal after the end.
"""

from __future__ import annotations

import bisect
import math
from typing import Any, Callable, Sequence

import numpy as np
import pinocchio as pin

from hrp_qp_control.controller.reference import Reference, Sample, Samples, sample_many

_REL_TOL = 1e-9


def _limit(x, name):
    if x is None:
        return math.inf
    x = float(x)
    if not x > 0:
        raise ValueError(f"LSPB: {name} must be > 0 (got {x})")
    return x


class LSPBProfile:
    """The scalar path coordinate sigma(tau) from 0 to `length` over [0, duration]."""

    def __init__(self, length: float, duration: float, cruise_velocity: float, blend_acceleration: float):
        self.length = float(length)
        self.duration = float(duration)
        self.cruise_velocity = float(cruise_velocity)
        self.blend_acceleration = float(blend_acceleration)
        self.blend_time = min(cruise_velocity / blend_acceleration, duration / 2) if length > 0 else 0.0

    @staticmethod
    def min_duration(length: float, vmax: float, amax: float) -> float:
        """Time-optimal duration under |v| <= vmax, |a| <= amax (triangular if V never reaches vmax)."""
        if length <= vmax * vmax / amax:
            return 2.0 * math.sqrt(length / amax)
        return length / vmax + vmax / amax

    @classmethod
    def plan(cls, length: float, duration=None, vmax=None, amax=None) -> "LSPBProfile":
        """Spong's LSPB from (duration), (duration, limits) or (limits only: time-optimal).

        With a duration, the cruise velocity is 1.5 h / tf (blends of tf / 3) moved into the
        interval the limits allow; a duration too short for the limits raises ValueError.
        """
        h = float(length)
        if not (math.isfinite(h) and h >= 0):
            raise ValueError(f"LSPB: distance must be finite (got {h})")
        vmax, amax = _limit(vmax, "max velocity"), _limit(amax, "max acceleration")
        if duration is None:
            if math.isinf(vmax) or math.isinf(amax):
                raise ValueError("LSPB: give a duration, or both a max velocity and a max acceleration")
            if h == 0:
                return cls(0.0, 0.0, 0.0, 0.0)
            tf = cls.min_duration(h, vmax, amax)
            v = math.sqrt(h * amax) if h <= vmax * vmax / amax else vmax
            return cls(h, tf, v, amax)
        tf = float(duration)
        if not math.isfinite(tf) or tf < 0 or (tf == 0 and h > 0):
            raise ValueError(f"LSPB: duration must be > 0 s (got {tf})")
        if h == 0:
            return cls(0.0, tf, 0.0, 0.0)
        if math.isfinite(vmax) and math.isfinite(amax):
            t_min = cls.min_duration(h, vmax, amax)
        elif math.isfinite(amax):
            t_min = 2.0 * math.sqrt(h / amax)  # triangular profile, acceleration amax
        else:
            t_min = h / vmax  # reached only with infinite acceleration: strict bound
        if tf < t_min * (1 - _REL_TOL) or (math.isinf(amax) and tf <= t_min):
            bounds = " and ".join(f"|{n}| <= {x:g}" for n, x in (("v", vmax), ("a", amax)) if math.isfinite(x))
            more = "more than" if math.isinf(amax) else "at least"
            raise ValueError(f"LSPB infeasible: moving {h:.4g} in {tf:.4g} s with {bounds} needs {more} {t_min:.4g} s")
        if tf <= t_min * (1 + _REL_TOL) and math.isfinite(amax):
            # Within rounding of the minimum: the time-optimal shape, but over exactly tf (the
            # caller's segment must end where it asked; a replan at t_min ended up to 1e-9 of
            # tf early and broke the next waypoint segment's continuity). Limits met to _REL_TOL.
            v = vmax if math.isfinite(vmax) and h > vmax * vmax / amax else 2 * h / tf
            return cls(h, tf, v, v * v / (v * tf - h))
        # Feasible cruise velocities: V in (h/tf, 2h/tf], V <= vmax, and a(V) = V^2/(V tf - h) <= amax,
        # a decreasing in V: the lowest V is the one that uses the full amax (Spong eq. for given a).
        v_hi = min(vmax, 2 * h / tf)
        if math.isfinite(amax):
            tb = tf / 2 - math.sqrt(max(amax * amax * tf * tf - 4 * amax * h, 0.0)) / (2 * amax)
            v_lo = amax * tb
        else:
            v_lo = h / tf
        v = min(max(1.5 * h / tf, v_lo), v_hi)
        if v <= h / tf:  # only with vmax -> h/tf from above, rounded away
            v = v_hi
        return cls(h, tf, v, v * v / (v * tf - h))

    def many(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`self(tau)` at each of the times `tau`: (sigma, sigma', sigma'') arrays."""
        h, tf, tb, a, v = self.length, self.duration, self.blend_time, self.blend_acceleration, self.cruise_velocity
        tau = np.asarray(tau, dtype=float)
        if h == 0:
            return np.zeros_like(tau), np.zeros_like(tau), np.zeros_like(tau)
        r = tf - tau
        phases = [tau <= 0, tau >= tf, tau < tb, tau <= tf - tb]  # np.select: the first true one
        s = np.select(phases, [0.0, h, 0.5 * a * tau * tau, v * (tau - 0.5 * tb)], h - 0.5 * a * r * r)
        ds = np.select(phases, [0.0, 0.0, a * tau, v], a * r)
        dds = np.select(phases, [0.0, 0.0, a, 0.0], -a)
        return s, ds, dds

    def __call__(self, tau: float) -> tuple[float, float, float]:
        h, tf, tb, a = self.length, self.duration, self.blend_time, self.blend_acceleration
        if h == 0 or tau <= 0:
            return 0.0, 0.0, 0.0
        if tau >= tf:
            return h, 0.0, 0.0
        if tau < tb:
            return 0.5 * a * tau * tau, a * tau, a
        if tau <= tf - tb:
            v = self.cruise_velocity
            return v * (tau - 0.5 * tb), v, 0.0
        r = tf - tau
        return h - 0.5 * a * r * r, a * r, -a


class LSPB:
    """A scalar or vector moving on the straight line from `start` to `goal`."""

    def __init__(self, start, goal, duration=None, *, vmax=None, amax=None, t0: float = 0.0):
        self.start = np.array(start, dtype=float)
        self.goal = np.array(goal, dtype=float)
        if self.start.shape != self.goal.shape:
            raise ValueError(f"LSPB: start shape {self.start.shape} != goal shape {self.goal.shape}")
        if not (np.all(np.isfinite(self.start)) and np.all(np.isfinite(self.goal))):
            raise ValueError("LSPB: start and goal must be finite")
        delta = self.goal - self.start
        h = float(np.linalg.norm(delta))
        self.profile = LSPBProfile.plan(h, duration, vmax, amax)
        self._direction = delta / h if h > 0 else np.zeros_like(delta)
        self.t_start = float(t0)
        self.t_end = self.t_start + self.profile.duration

    def sample(self, t: float) -> Sample:
        """The trajectory's value, rate and acceleration at time t (held at its ends outside)."""
        s, ds, dds = self.profile(t - self.t_start)
        u = self._direction
        return Sample(pos=self.start + u * s, vel=u * ds, acc=u * dds)

    def sample_many(self, ts: np.ndarray) -> Samples:
        """`sample` at each of the times `ts`, one row per time."""
        s, ds, dds = self.profile.many(ts - self.t_start)
        u = self._direction
        return Samples(
            pos=self.start + np.multiply.outer(s, u), vel=np.multiply.outer(ds, u), acc=np.multiply.outer(dds, u)
        )


def _check_rotation(R, name) -> np.ndarray:
    R = np.array(R, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise ValueError(f"{name}: expected a finite 3x3 rotation matrix")
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ValueError(f"{name}: not a rotation matrix (R^T R != I or det < 0)")
    return R


class OrientationLSPB:
    """A rotation on the SO(3) geodesic: R(t) = R0 exp(sigma(t) u), u the unit axis of log(R0^T R1).

    The axis is constant, so the world angular velocity is omega = R0 u sigma' (and R0 u = R(t) u).
    """

    def __init__(self, start_rot, goal_rot, duration=None, *, vmax=None, amax=None, t0: float = 0.0):
        self.start = _check_rotation(start_rot, "OrientationLSPB start")
        self.goal = _check_rotation(goal_rot, "OrientationLSPB goal")
        w = pin.log3(self.start.T @ self.goal)
        angle = float(np.linalg.norm(w))
        self.profile = LSPBProfile.plan(angle, duration, vmax, amax)
        self._axis = w / angle if angle > 0 else np.zeros(3)
        self._axis_world = self.start @ self._axis
        self.t_start = float(t0)
        self.t_end = self.t_start + self.profile.duration

    def sample(self, t: float) -> Sample:
        """The trajectory's value, rate and acceleration at time t (held at its ends outside)."""
        s, ds, dds = self.profile(t - self.t_start)
        rot = self.goal.copy() if t >= self.t_end else self.start @ pin.exp3(self._axis * s)
        return Sample(rot=rot, omega=self._axis_world * ds, domega=self._axis_world * dds)

    def sample_many(self, ts: np.ndarray) -> Samples:
        """`sample` at each of the times `ts` (exp3 of the unit axis by Rodrigues' formula)."""
        s, ds, dds = self.profile.many(ts - self.t_start)
        K = pin.skew(self._axis)
        R0K = self.start @ K
        rot = self.start + np.multiply.outer(np.sin(s), R0K) + np.multiply.outer(1 - np.cos(s), R0K @ K)
        rot[ts >= self.t_end] = self.goal
        w = self._axis_world
        return Samples(rot=rot, omega=np.multiply.outer(ds, w), domega=np.multiply.outer(dds, w))


class PoseLSPB:
    """SE(3) as position LSPB + orientation LSPB sharing one duration (both start and end together).

    Without a duration, it is the longer of the two time-optimal durations under the limits.
    """

    def __init__(
        self,
        start: tuple,
        goal: tuple,
        duration=None,
        *,
        vmax=None,
        amax=None,
        wmax=None,
        dwmax=None,
        t0: float = 0.0,
    ):
        (p0, R0), (p1, R1) = start, goal
        if duration is None:
            duration = max(
                LSPB(p0, p1, vmax=vmax, amax=amax).profile.duration,
                OrientationLSPB(R0, R1, vmax=wmax, amax=dwmax).profile.duration,
            )
        self.position = LSPB(p0, p1, duration, vmax=vmax, amax=amax, t0=t0)
        self.orientation = OrientationLSPB(R0, R1, duration, vmax=wmax, amax=dwmax, t0=t0)
        self.t_start = float(t0)
        self.t_end = self.t_start + float(duration)

    def sample(self, t: float) -> Sample:
        """The trajectory's value, rate and acceleration at time t (held at its ends outside)."""
        p, r = self.position.sample(t), self.orientation.sample(t)
        return Sample(pos=p.pos, vel=p.vel, acc=p.acc, rot=r.rot, omega=r.omega, domega=r.domega)

    def sample_many(self, ts: np.ndarray) -> Samples:
        """`sample` at each of the times `ts`, one row per time."""
        p, r = self.position.sample_many(ts), self.orientation.sample_many(ts)
        return Samples(pos=p.pos, vel=p.vel, acc=p.acc, rot=r.rot, omega=r.omega, domega=r.domega)


class Piecewise:
    """Consecutive trajectories (each segment's t_start is the previous one's t_end)."""

    def __init__(self, segments: Sequence):
        if not segments:
            raise ValueError("Piecewise: at least one segment")
        for a, b in zip(segments, segments[1:]):
            if abs(b.t_start - a.t_end) > 1e-9:
                raise ValueError(f"Piecewise: segment starting at {b.t_start} does not follow one ending at {a.t_end}")
        self.segments = list(segments)
        self._ends = [s.t_end for s in self.segments]
        self.t_start = self.segments[0].t_start
        self.t_end = self.segments[-1].t_end

    def sample(self, t: float) -> Sample:
        """The trajectory's value, rate and acceleration at time t (held at its ends outside)."""
        i = min(bisect.bisect_left(self._ends, t), len(self.segments) - 1)
        return self.segments[i].sample(t)

    def sample_many(self, ts: np.ndarray) -> Samples:
        """`sample` at each of the times `ts`: each segment samples its own times."""
        ts = np.asarray(ts, dtype=float)
        which = np.minimum(np.searchsorted(self._ends, ts, side="left"), len(self.segments) - 1)
        out = Samples()
        for i in np.unique(which):
            at = which == i
            part = sample_many(self.segments[i], ts[at])
            for field in ("pos", "vel", "acc", "rot", "omega", "domega"):
                rows = getattr(part, field)
                if rows is None:
                    continue
                if getattr(out, field) is None:
                    setattr(out, field, np.zeros((len(ts),) + rows.shape[1:]))
                getattr(out, field)[at] = rows
        return out


def check_waypoint_times(times) -> np.ndarray:
    """Times from the trajectory's start: finite, > 0, strictly increasing."""
    ts = np.asarray(times, dtype=float).reshape(-1)
    if ts.size == 0:
        raise ValueError("waypoints: no waypoint")
    if not np.all(np.isfinite(ts)):
        raise ValueError("waypoints: times must be finite")
    if ts[0] <= 0:
        raise ValueError(f"waypoints: the first time must be > 0 s (got {ts[0]:g})")
    bad = np.nonzero(np.diff(ts) <= 0)[0]
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"waypoints: times must increase strictly (t[{i}] = {ts[i]:g} >= t[{i + 1}] = {ts[i + 1]:g})")
    return ts


def through_waypoints(
    segment: Callable[[Any, Any, float, float], Reference], start, times, targets, t0: float = 0.0
) -> Piecewise:
    """Chain `segment(a, b, duration, t_start)` from `start` through `targets[i]` reached at t0 + times[i]."""
    ts = check_waypoint_times(times)
    if len(targets) != ts.size:
        raise ValueError(f"waypoints: {ts.size} times but {len(targets)} targets")
    segments, prev, t_prev = [], start, 0.0
    for t_i, target in zip(ts, targets):
        segments.append(segment(prev, target, float(t_i - t_prev), t0 + t_prev))
        prev, t_prev = target, float(t_i)
    return Piecewise(segments)
