"""Weighted acceleration tasks (paper section III-D): each fills its rows of A_ob and b_ob.

A task of dimension k has A = J_g (k x nv) and b = g_ddot_ob - Jdot_g alpha (eq. 23), with the
objective from a PD law plus the reference's feed-forward:
    posture (24):      kp (q_d - q) + kv (qdot_d - qdot) + qddot_d
    position (25):     kp (p_d - p) + kv (v_d - v) + vdot_d               (world frame)
    orientation (26):  kp log(R_d R^T)^v + kv (w_d - w) + wdot_d          (world frame)
    pose:              position rows then orientation rows (the order of Table III's masks)
The row weights are W = diag(mask) * weight, applied as 1/2 ||W (A x - b)||^2.

Each task writes the pieces of its rows (`TaskRows`: J, error e, desired rate, feed-forward,
drift Jdot alpha); the controller then forms b = kp e + kv (rate_d - J alpha) + ff - drift for all
tasks at once, the measured rate being J alpha.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hrp_qp_control.robot.dynamics import RobotDynamics
from hrp_qp_control.params.errors import ConfigError
from .reference import Constant, Reference, Sample


@dataclass
class TaskRows:
    """A task's rows (views into the controller's stacked arrays)."""

    J: np.ndarray  # (k, nv)
    error: np.ndarray  # (k,)
    rate_d: np.ndarray  # (k,) desired rate
    ff: np.ndarray  # (k,) feed-forward acceleration
    drift: np.ndarray  # (k,) Jdot alpha
    weight: np.ndarray  # (k,) W's diagonal: mask * weight, 0 while inactive
    kp: np.ndarray  # (k,)
    kv: np.ndarray  # (k,)
    active: np.ndarray | None = None  # (1,) 1.0 while the task is active (the stack's record of it)


def as_slice(idx: np.ndarray):
    """A slice for consecutive indices (a view instead of a copy), else the index array."""
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


def _put(dst: np.ndarray, x) -> None:
    """dst <- x, a missing (None) reference term being zero."""
    if x is None:
        dst[:] = 0.0
    else:
        dst[:] = x


_LINEAR, _ANGULAR = slice(0, 3), slice(3, 6)  # rows of a frame's Jacobian and drift


class Task:
    """Common state: gains, weight, mask, activity, reference, and the task's rows."""

    dim: int = 0

    def __init__(self, name: str, weight: float, kp: float, kv: float, mask=None, active=True):
        self.name = name
        self.mask = np.ones(self.dim) if mask is None else np.asarray(mask, dtype=float)
        if self.mask.shape != (self.dim,):
            raise ValueError(f"task '{name}': mask needs {self.dim} entries, got {self.mask.size}")
        self.rows: TaskRows | None = None  # bound by the controller
        self._weight, self._kp, self._kv, self._active = float(weight), float(kp), float(kv), bool(active)
        self.reference: Reference | None = None  # set by hold() or by the task layer
        self._tracked = np.flatnonzero(self.mask)

    # Weight, gains and activity live in the task's rows too (written on change, not every tick).
    @property
    def weight(self) -> float:
        return self._weight

    @weight.setter
    def weight(self, value: float) -> None:
        self._weight = self._finite("weight", value)
        self._write_rows()

    @property
    def kp(self) -> float:
        return self._kp

    @kp.setter
    def kp(self, value: float) -> None:
        self._kp = self._finite("kp", value)
        self._write_rows()

    @property
    def kv(self) -> float:
        return self._kv

    @kv.setter
    def kv(self, value: float) -> None:
        self._kv = self._finite("kv", value)
        self._write_rows()

    @property
    def active(self) -> bool:
        return self._active

    @active.setter
    def active(self, value: bool) -> None:
        self._active = bool(value)
        self._write_rows()

    def _finite(self, what: str, value: float) -> float:
        value = float(value)
        if not math.isfinite(value):  # it would stay in the task's rows: every tick refused
            raise ValueError(f"task '{self.name}': {what} must be finite, got {value}")
        return value

    def _write_rows(self) -> None:
        r = self.rows
        if r is not None:
            np.multiply(self.mask, self._weight if self._active else 0.0, out=r.weight)
            if r.active is not None:
                r.active[0] = self._active
            if self._active:
                r.kp[:], r.kv[:] = self._kp, self._kv
            else:  # rows the tick no longer fills: b = 0 there, nothing stale (a NaN) left in them
                for x in (r.kp, r.kv, r.error, r.rate_d, r.ff, r.drift):
                    x[:] = 0.0

    @property
    def error(self) -> np.ndarray:
        return self.rows.error  # type: ignore[union-attr]  # bound at the controller's construction

    @property
    def error_norm(self) -> float:
        """Norm of the tracked (unmasked) part of the error."""
        e = self.rows.error[self._tracked]  # type: ignore[union-attr]
        return float(np.sqrt(e @ e))

    def bind(self, rows: TaskRows) -> None:
        self.rows = rows
        self._write_rows()

    def current_value(self, dyn: RobotDynamics) -> Sample:
        """The tracked quantity at the state in `dyn`."""
        raise NotImplementedError

    def fill(self, dyn: RobotDynamics, t: float) -> None:
        """Write this tick's rows (A, error, rate, feed-forward, drift) at time t."""
        raise NotImplementedError

    def hold(self, dyn: RobotDynamics) -> None:
        """Track the current value with zero rate."""
        s = self.current_value(dyn)
        self.reference = Constant(pos=s.pos, rot=s.rot)


class PostureTask(Task):
    """Joint-space task over the actuated joints (their order: the robot description's)."""

    def __init__(self, name, q_idx, v_idx, nv, **kw):
        self.dim = len(v_idx)
        super().__init__(name, **kw)
        self.q_idx, self.v_idx = np.asarray(q_idx), np.asarray(v_idx)
        self._q_sel = as_slice(self.q_idx)  # a view of q where the joints are consecutive
        self._J = np.zeros((self.dim, nv))
        self._J[np.arange(self.dim), self.v_idx] = 1.0

    def bind(self, rows: TaskRows) -> None:
        super().bind(rows)
        rows.J[:] = self._J  # a selection: constant, written once (fill does not touch it)
        rows.drift[:] = 0.0

    def current_value(self, dyn):
        q = dyn.q[self.q_idx].copy()
        return Sample(pos=q, vel=dyn.v[self.v_idx].copy(), acc=np.zeros_like(q))

    def fill(self, dyn, t):
        s, r = self.reference.sample(t), self.rows
        np.subtract(s.pos, dyn.q[self._q_sel], out=r.error)
        _put(r.rate_d, s.vel)
        _put(r.ff, s.acc)


class PositionTask(Task):
    """World position of a frame origin, or of the centre of mass when frame_id is None."""

    dim = 3

    def __init__(self, name, frame_id: int | None, **kw):
        super().__init__(name, **kw)
        self.frame_id = frame_id

    def current_value(self, dyn):
        if self.frame_id is None:
            p, v = dyn.com, dyn.com_velocity
        else:
            p, v = dyn.placement(self.frame_id).translation, dyn.velocity(self.frame_id)[:3]
        return Sample(pos=p.copy(), vel=v.copy(), acc=np.zeros(3))

    def fill(self, dyn, t):
        s, r = self.reference.sample(t), self.rows
        if self.frame_id is None:
            p = dyn.com
            r.J[:] = dyn.com_jacobian
            r.drift[:] = dyn.com_drift
        else:
            p = dyn.pose(self.frame_id)[1]
            dyn.write_jacobian_drift(self.frame_id, r.J, r.drift, _LINEAR)
        np.subtract(s.pos, p, out=r.error)
        _put(r.rate_d, s.vel)
        _put(r.ff, s.acc)

    def gather(self, t, p_d, R_d):
        """The compiled path's part of `fill` (a frame's position task): the reference's sample at
        t, its position into p_d, its rate and feed-forward into the rows (the frame tasks' kernel
        writes the error, the Jacobian and the drift)."""
        s, r = self.reference.sample(t), self.rows
        p_d[:] = s.pos
        _put(r.rate_d, s.vel)
        _put(r.ff, s.acc)


class OrientationTask(Task):
    dim = 3

    def __init__(self, name, frame_id: int, **kw):
        super().__init__(name, **kw)
        self.frame_id = frame_id

    def current_value(self, dyn):
        return Sample(
            rot=dyn.placement(self.frame_id).rotation.copy(),
            omega=dyn.velocity(self.frame_id)[3:].copy(),
            domega=np.zeros(3),
        )

    def fill(self, dyn, t):
        s, r = self.reference.sample(t), self.rows
        fid = self.frame_id
        dyn.orientation_error(fid, s.rot, r.error)
        dyn.write_jacobian_drift(fid, r.J, r.drift, _ANGULAR)
        _put(r.rate_d, s.omega)
        _put(r.ff, s.domega)

    def gather(self, t, p_d, R_d):
        """As PositionTask.gather: the desired rotation into R_d."""
        s, r = self.reference.sample(t), self.rows
        R_d[:] = s.rot
        _put(r.rate_d, s.omega)
        _put(r.ff, s.domega)


class PoseTask(Task):
    """Position and orientation of a frame: rows [x y z roll pitch yaw] (world axes)."""

    dim = 6

    def __init__(self, name, frame_id: int, **kw):
        super().__init__(name, **kw)
        self.frame_id = frame_id

    def current_value(self, dyn):
        oMf = dyn.placement(self.frame_id)
        vel = dyn.velocity(self.frame_id)
        return Sample(
            pos=oMf.translation.copy(),
            vel=vel[:3].copy(),
            acc=np.zeros(3),
            rot=oMf.rotation.copy(),
            omega=vel[3:].copy(),
            domega=np.zeros(3),
        )

    def bind(self, rows: TaskRows) -> None:
        super().bind(rows)
        # the position and orientation halves of the rows, sliced once
        self._halves = tuple((x[:3], x[3:]) for x in (rows.error, rows.rate_d, rows.ff))

    def fill(self, dyn, t):
        s, r = self.reference.sample(t), self.rows
        (e_p, e_r), _, _ = self._halves
        dyn.write_pose_rows(self.frame_id, s.pos, s.rot, e_p, e_r, r.J, r.drift)
        self._put_rates(s)

    def gather(self, t, p_d, R_d):
        """As PositionTask.gather: the desired position into p_d, the rotation into R_d."""
        s = self.reference.sample(t)
        p_d[:] = s.pos
        R_d[:] = s.rot
        self._put_rates(s)

    def _put_rates(self, s: Sample) -> None:
        (_, _), (rate_p, rate_r), (ff_p, ff_r) = self._halves
        vel, omega, acc, domega = s.vel, s.omega, s.acc, s.domega
        if vel is None or omega is None or acc is None or domega is None:
            _put(rate_p, vel)
            _put(rate_r, omega)
            _put(ff_p, acc)
            _put(ff_r, domega)
        else:
            rate_p[:], rate_r[:], ff_p[:], ff_r[:] = vel, omega, acc, domega


FRAME_TASK_TYPES = {"position": PositionTask, "orientation": OrientationTask, "pose": PoseTask}


def task_from_config(tc, desc, dyn: RobotDynamics, q_idx, v_idx) -> Task:
    """The task of a `tasks.<name>` entry (a TaskConfig) for the robot of `desc` and its model in `dyn`;
    q_idx, v_idx: the actuated joints' configuration and velocity indices (a posture task's)."""
    common = dict(weight=tc.weight, kp=tc.kp, kv=tc.kv, active=tc.active)
    if tc.type == "posture":
        return PostureTask(tc.name, q_idx, v_idx, dyn.nv, **common)
    if tc.type == "com":
        return PositionTask(tc.name, None, mask=tc.mask, **common)
    assert tc.frame is not None  # frame tasks have one (ControllerConfig checks it)
    target = desc.frames.get(tc.frame, tc.frame)
    try:
        fid = dyn.frame_id(target)
    except KeyError:
        raise ConfigError(
            f"tasks.{tc.name}.frame: '{tc.frame}' is neither a robot-description frame "
            f"({sorted(desc.frames)}) nor a body/site of the model"
        ) from None
    return FRAME_TASK_TYPES[tc.type](tc.name, fid, mask=tc.mask, **common)
