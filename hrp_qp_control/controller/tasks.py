"""Weighted acceleration tasks (paper section III-D): the task protocol, and the package's own.

A task of dimension k gives the QP (22) its rows A_ob = J_g (k x nv) and its objective
b_ob = g_ddot_ob - Jdot_g alpha (eq. 23). The package's tasks take g_ddot_ob from a PD law plus the
reference's feed-forward:

    posture (24):      kp (q_d - q) + kv (qdot_d - qdot) + qddot_d
    position (25):     kp (p_d - p) + kv (v_d - v) + vdot_d               (world frame; the CoM too)
    orientation (26):  kp log(R_d R^T)^v + kv (w_d - w) + wdot_d          (world frame)
    pose:              position rows then orientation rows (the order of Table III's masks)

The row weights are W = diag(mask) * weight, applied as 1/2 ||W (A x - b)||^2.

Each task writes the pieces of its rows (`TaskRows`: J, error e, desired rate, feed-forward,
drift Jdot alpha) into views of the stacked arrays (controller/task_stack.py); the stack then forms
b = kp e + kv (rate_d - J alpha) + ff - drift for all tasks at once, the measured rate being J alpha.
A task of one's own subclasses `Task` (the protocol: its docstring) and is passed to
`ControllerConfig.add_task`, or registered by name (`register_task_type`) for the params file.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from hrp_qp_control.params.errors import ConfigError
from hrp_qp_control.params.schema import Param
from hrp_qp_control.robot.dynamics import RobotDynamics
from hrp_qp_control.robot.model import joint_map
from .reference import Constant, Reference, Sample

if TYPE_CHECKING:
    from hrp_qp_control.robot.description import RobotDescription

__all__ = [
    "ComTask",
    "FrameTask",
    "OrientationTask",
    "PoseTask",
    "PositionTask",
    "PostureTask",
    "TASK_TYPES",
    "Task",
    "TaskRows",
    "register_task_type",
]


@dataclass
class TaskRows:
    """A task's k rows of the QP's cost, views into the task stack's arrays (eq. 23).

    The stack forms the objective b = kp e + kv (rate_d - J alpha) + ff - drift from them; a task
    writes J, error, rate_d, ff and drift each tick (`Task.fill`); weight, kp, kv and active are the
    task's own settings, written by the task when they change.

    Attributes:
        J: (k, nv) the task Jacobian J_g, on alpha_dot (the generalized acceleration).
        error: (k,) the PD law's position-level error e (e.g. p_d - p, log(R_d R^T)^v).
        rate_d: (k,) the desired rate (e.g. v_d); the measured one is J alpha.
        ff: (k,) the feed-forward acceleration (e.g. vdot_d).
        drift: (k,) Jdot_g alpha, the task's acceleration at alpha_dot = 0.
        weight: (k,) W's diagonal, mask * weight (0 while the task is inactive).
        kp: (k,) the stiffness on every row.
        kv: (k,) the damping on every row.
        active: (1,) 1.0 while the task is active (the stack's record of it).
    """

    J: np.ndarray
    error: np.ndarray
    rate_d: np.ndarray
    ff: np.ndarray
    drift: np.ndarray
    weight: np.ndarray
    kp: np.ndarray
    kv: np.ndarray
    active: np.ndarray | None = None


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


class Task(abc.ABC):
    """A weighted acceleration task of the QP (22): the protocol every task follows.

    What a task gives the QP each tick: k rows A_ob = J_g and the objective b_ob = g_ddot_ob -
    Jdot_g alpha (eq. 23), with g_ddot_ob = kp e + kv (rate_d - J alpha) + ff as in (24)-(26),
    weighted by W = diag(mask) * weight. A subclass writes the pieces into `self.rows` (a
    `TaskRows`): J, error e, rate_d, ff and drift = Jdot_g alpha; the stack forms b_ob. A task whose
    objective is not a PD law writes its whole g_ddot_ob into `ff` (with error and rate_d zero, or
    kp = kv = 0).

    What it needs from the model: `fill` and `current_value` get the controller's
    `RobotDynamics`, updated at the measured (q, alpha) of the tick (frame poses, LOCAL_WORLD_ALIGNED
    Jacobians and classical drifts, the CoM's terms, M, C alpha + g); read it, do not change it
    (`dyn.data` is the controller's pinocchio Data). Anything else (e.g. the centroidal map) is
    computed on a Data of the task's own, made in `setup` from `dyn.model`.

    How it takes part in the integral term: a task constrains nothing and sees no L s; it shapes
    alpha_dot_r, the QP's reference acceleration, whose integral alpha_r makes s = alpha_r - alpha
    and L s of (30). The QP finds alpha_dot_r under (32)-(34), which carry L s when the QP is aware
    of it; the robot's acceleration is then alpha_dot_r + M^-1 L s (31). So every task, the package's
    or one's own, enters (32)-(34) the same way: through the solution alpha_dot_r, with nothing
    task-specific in those rows.

    To write one: set `dim` (class attribute, or in `setup` when it depends on the robot), implement
    `fill` and `current_value`, and optionally `setup` (resolve frames, allocate) and `bind` (rows
    that never change, written once). Settings (weight, kp, kv, active, reference) are this base
    class's; the controller's setters reach them.

    Attributes:
        name: the task's name (the key of `WholeBodyController.tasks`).
        dim: k, its number of rows.
        reference: what it tracks (any object with `sample(t) -> Sample`), set by `hold` or the
            caller (`WholeBodyController.set_reference`).
        rows: its `TaskRows`, bound by the task stack at the controller's construction.
        options: the params-file fields of a registered task type beyond the common ones (type,
            weight, kp, kv, active, and frame, mask, sole where the type has them), each a `Param`
            that checks its value; passed to the constructor by name.
    """

    dim: int = 0
    rows: TaskRows  # bound by the task stack (`bind`)
    options: ClassVar[tuple[Param, ...]] = ()
    # the common params-file fields beyond type, weight, kp, kv, active that this type accepts
    config_keys: ClassVar[tuple[str, ...]] = ("mask",)

    def __init__(self, name: str, *, weight: float, kp: float, kv: float, mask=None, active: bool = True):
        """A task with its settings (the controller's setters change them later).

        Args:
            name: the task's name.
            weight: its weight in the cost (22), times the mask.
            kp: stiffness of its PD objective (eqs. 24-26).
            kv: damping of its PD objective.
            mask: per-row weights, `dim` numbers (default all ones).
            active: in the cost from the start.
        """
        self.name = name
        self._mask_given = None if mask is None else np.asarray(mask, dtype=float)
        self._weight, self._kp, self._kv, self._active = float(weight), float(kp), float(kv), bool(active)
        self.reference: Reference | None = None  # set by hold() or by the task layer

    @property
    def mask(self) -> np.ndarray:
        """(dim,) per-row weights (W = diag(mask) * weight); all ones unless given."""
        m = self._mask_given
        if m is None:
            return np.ones(self.dim)
        if m.shape != (self.dim,):
            raise ValueError(f"task '{self.name}': mask needs {self.dim} entries, got {m.size}")
        return m

    # Weight, gains and activity live in the task's rows too (written on change, not every tick).
    @property
    def weight(self) -> float:
        """The task's weight in the cost (22); W = diag(mask) * weight."""
        return self._weight

    @weight.setter
    def weight(self, value: float) -> None:
        self._weight = self._finite("weight", value)
        self._write_rows()

    @property
    def kp(self) -> float:
        """Stiffness of the PD objective (eqs. 24-26)."""
        return self._kp

    @kp.setter
    def kp(self, value: float) -> None:
        self._kp = self._finite("kp", value)
        self._write_rows()

    @property
    def kv(self) -> float:
        """Damping of the PD objective (eqs. 24-26)."""
        return self._kv

    @kv.setter
    def kv(self, value: float) -> None:
        self._kv = self._finite("kv", value)
        self._write_rows()

    @property
    def active(self) -> bool:
        """In the cost: an inactive task has zero weight and zero objective, and is not filled."""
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
        r = getattr(self, "rows", None)
        if r is not None:
            np.multiply(self._mask, self._weight if self._active else 0.0, out=r.weight)
            if r.active is not None:
                r.active[0] = self._active
            if self._active:
                r.kp[:], r.kv[:] = self._kp, self._kv
            else:  # rows the tick no longer fills: b = 0 there, nothing stale (a NaN) left in them
                for x in (r.kp, r.kv, r.error, r.rate_d, r.ff, r.drift):
                    x[:] = 0.0

    @property
    def error(self) -> np.ndarray:
        """(dim,) this tick's error e (a view of the task's rows)."""
        return self.rows.error

    @property
    def error_norm(self) -> float:
        """Norm of the tracked (unmasked) part of the error."""
        e = self.rows.error[self._tracked]
        return float(np.sqrt(e @ e))

    def setup(self, dyn: RobotDynamics, robot: RobotDescription) -> None:
        """Called once by the controller before the rows are bound: resolve names (frames: see
        `resolve_frame`), set `dim` if it depends on the robot, allocate what `fill` needs.

        Args:
            dyn: the controller's model and its per-tick terms (at the neutral configuration).
            robot: the robot description (its frames, soles, joints).

        Raises:
            ConfigError: naming `tasks.<name>.<field>` when the robot lacks what the task needs.
        """

    def resolve_frame(self, dyn: RobotDynamics, robot: RobotDescription, frame: str | int) -> int:
        """The model's frame id of `frame`: a robot-description frame (its role, e.g. "right_hand"),
        an MJCF body or site name, or already an id.

        Raises:
            ConfigError: `tasks.<name>.frame: ...` when the model has no such frame.
        """
        if isinstance(frame, (int, np.integer)):
            return int(frame)
        try:
            return dyn.frame_id(robot.frames.get(frame, frame))
        except KeyError:
            raise ConfigError(
                f"tasks.{self.name}.frame: '{frame}' is neither a robot-description frame "
                f"({sorted(robot.frames)}) nor a body/site of the model"
            ) from None

    def bind(self, rows: TaskRows) -> None:
        """Take the rows the stack gives (views of its arrays); a subclass overriding it calls this
        first, then writes what never changes (e.g. a constant Jacobian) once.

        Raises:
            ValueError: the mask has not `dim` entries.
        """
        self._mask = self.mask
        self._tracked = np.flatnonzero(self._mask)
        self.rows = rows
        self._write_rows()

    @abc.abstractmethod
    def current_value(self, dyn: RobotDynamics) -> Sample:
        """The tracked quantity at the state in `dyn` (what `hold` keeps as the reference).

        Returns:
            a Sample: pos/vel/acc for vector quantities, rot/omega/domega for orientations.
        """

    @abc.abstractmethod
    def fill(self, dyn: RobotDynamics, t: float) -> None:
        """Write this tick's rows into `self.rows` (called only while the task is active).

        Writes J (k x nv), error e, rate_d, ff and drift = Jdot_g alpha at time t: the stack then
        forms b_ob = kp e + kv (rate_d - J alpha) + ff - drift (eqs. 23-26). Rows written by `bind`
        once need not be rewritten.

        Args:
            dyn: the controller's model, updated at this tick's measured (q, alpha).
            t: the controller's time (s), at which to sample the reference.
        """

    def sample(self, t: float) -> Sample:
        """The reference at time t (every task holds one from the controller's `reset` on).

        Raises:
            RuntimeError: no reference yet (the controller was not reset).
        """
        ref = self.reference
        if ref is None:
            raise RuntimeError(f"task '{self.name}' has no reference: reset the controller first")
        return ref.sample(t)

    def hold(self, dyn: RobotDynamics) -> None:
        """Track the current value with zero rate (reference <- Constant(current value))."""
        s = self.current_value(dyn)
        self.reference = Constant(pos=s.pos, rot=s.rot)


class PostureTask(Task):
    """Joint-space task over the actuated joints, eq. (24): J = S (the joints' selection), e = q_d - q.

    Its reference's pos, vel and acc are the joints' (q_d, qdot_d, qddot_d) in the robot
    description's order.
    """

    config_keys = ()  # its dimension is the robot's joint count: no mask

    def __init__(self, name: str, *, weight: float, kp: float, kv: float, active: bool = True):
        """A posture task: the arguments as `Task`'s, without a mask (every joint weighted alike)."""
        super().__init__(name, weight=weight, kp=kp, kv=kv, active=active)

    def setup(self, dyn: RobotDynamics, robot: RobotDescription) -> None:
        """The actuated joints' entries of q and alpha, and the selection S."""
        jm = joint_map(robot, dyn.model)
        self.q_idx, self.v_idx = np.asarray(jm.q_idx), np.asarray(jm.v_idx)
        self.dim = len(self.v_idx)
        self._q_sel = as_slice(self.q_idx)  # a view of q where the joints are consecutive
        self._J = np.zeros((self.dim, dyn.nv))
        self._J[np.arange(self.dim), self.v_idx] = 1.0

    def bind(self, rows: TaskRows) -> None:
        """The rows, and S (constant: written once, `fill` does not touch it)."""
        super().bind(rows)
        rows.J[:] = self._J
        rows.drift[:] = 0.0

    def current_value(self, dyn: RobotDynamics) -> Sample:
        """The joints' positions and speeds."""
        q = dyn.q[self.q_idx].copy()
        return Sample(pos=q, vel=dyn.v[self.v_idx].copy(), acc=np.zeros_like(q))

    def fill(self, dyn: RobotDynamics, t: float) -> None:
        """e = q_d - q, rate_d = qdot_d, ff = qddot_d (J = S and drift 0 are written by `bind`)."""
        s, r = self.sample(t), self.rows
        np.subtract(s.pos, dyn.q[self._q_sel], out=r.error)  # type: ignore[arg-type]  # the reference has its kind's fields
        _put(r.rate_d, s.vel)
        _put(r.ff, s.acc)


class FrameTask(Task):
    """A task on a frame of the model: the frame by name (resolved in `setup`) or by id.

    The base of the package's position, orientation and pose tasks, and of one's own frame tasks.
    """

    config_keys: ClassVar[tuple[str, ...]] = ("frame", "mask")

    def __init__(
        self, name: str, *, frame: str | int, weight: float, kp: float, kv: float, mask=None, active: bool = True
    ):
        """A task on `frame`.

        Args:
            name, weight, kp, kv, mask, active: as `Task`.
            frame: a robot-description frame (e.g. "right_hand"), an MJCF body or site, or a frame id.
        """
        super().__init__(name, weight=weight, kp=kp, kv=kv, mask=mask, active=active)
        self.frame = frame
        self._frame_id: int | None = int(frame) if isinstance(frame, (int, np.integer)) else None

    @property
    def frame_id(self) -> int:
        """The frame's id in the controller's model (resolved by `setup`)."""
        if self._frame_id is None:
            raise RuntimeError(f"task '{self.name}': frame '{self.frame}' not resolved (setup not called)")
        return self._frame_id

    def setup(self, dyn: RobotDynamics, robot: RobotDescription) -> None:
        """The frame's id in the model (`resolve_frame`)."""
        self._frame_id = self.resolve_frame(dyn, robot, self.frame)


class PositionTask(FrameTask):
    """World position of a frame origin, eq. (25): J = the frame's linear Jacobian (LOCAL_WORLD_ALIGNED),
    e = p_d - p, drift = the origin's classical acceleration at alpha_dot = 0."""

    dim = 3

    def current_value(self, dyn: RobotDynamics) -> Sample:
        """The frame origin's position and velocity (world)."""
        fid = self.frame_id
        p, v = dyn.placement(fid).translation, dyn.velocity(fid)[:3]
        return Sample(pos=p.copy(), vel=v.copy(), acc=np.zeros(3))

    def fill(self, dyn: RobotDynamics, t: float) -> None:
        """e = p_d - p, rate_d = v_d, ff = vdot_d, J and drift the frame's linear rows."""
        s, r, fid = self.sample(t), self.rows, self.frame_id
        dyn.write_jacobian_drift(fid, r.J, r.drift, _LINEAR)
        np.subtract(s.pos, dyn.pose(fid)[1], out=r.error)  # type: ignore[arg-type]  # the reference has its kind's fields
        _put(r.rate_d, s.vel)
        _put(r.ff, s.acc)

    def gather(self, t: float, p_d: np.ndarray, R_d: np.ndarray) -> None:
        """The compiled path's part of `fill`: the reference's sample at t, its position into p_d,
        its rate and feed-forward into the rows (the frame tasks' kernel writes the error, the
        Jacobian and the drift)."""
        s, r = self.sample(t), self.rows
        p_d[:] = s.pos
        _put(r.rate_d, s.vel)
        _put(r.ff, s.acc)


class ComTask(Task):
    """Position of the centre of mass, eq. (25) with p the CoM: J = J_com, drift = the CoM's
    acceleration at alpha_dot = 0 (pinocchio's jacobianCenterOfMass and centerOfMass)."""

    dim = 3

    def current_value(self, dyn: RobotDynamics) -> Sample:
        """The CoM's position and velocity (world)."""
        return Sample(pos=dyn.com.copy(), vel=dyn.com_velocity.copy(), acc=np.zeros(3))

    def fill(self, dyn: RobotDynamics, t: float) -> None:
        """e = c_d - c, rate_d = cdot_d, ff = cddot_d, J = J_com, drift = the CoM's drift."""
        s, r = self.sample(t), self.rows
        r.J[:] = dyn.com_jacobian
        r.drift[:] = dyn.com_drift
        np.subtract(s.pos, dyn.com, out=r.error)  # type: ignore[arg-type]  # the reference has its kind's fields
        _put(r.rate_d, s.vel)
        _put(r.ff, s.acc)


class OrientationTask(FrameTask):
    """World orientation of a frame, eq. (26): J = the frame's angular Jacobian, e = log(R_d R^T)^v.

    Its reference's rot, omega, domega are (R_d, w_d, wdot_d), world frame.
    """

    dim = 3

    def current_value(self, dyn: RobotDynamics) -> Sample:
        """The frame's rotation and angular velocity (world)."""
        fid = self.frame_id
        return Sample(
            rot=dyn.placement(fid).rotation.copy(),
            omega=dyn.velocity(fid)[3:].copy(),
            domega=np.zeros(3),
        )

    def fill(self, dyn: RobotDynamics, t: float) -> None:
        """e = log(R_d R^T)^v, rate_d = w_d, ff = wdot_d, J and drift the frame's angular rows."""
        s, r, fid = self.sample(t), self.rows, self.frame_id
        dyn.orientation_error(fid, s.rot, r.error)  # type: ignore[arg-type]  # the reference has its kind's fields
        dyn.write_jacobian_drift(fid, r.J, r.drift, _ANGULAR)
        _put(r.rate_d, s.omega)
        _put(r.ff, s.domega)

    def gather(self, t: float, p_d: np.ndarray, R_d: np.ndarray) -> None:
        """As PositionTask.gather: the desired rotation into R_d."""
        s, r = self.sample(t), self.rows
        R_d[:] = s.rot
        _put(r.rate_d, s.omega)
        _put(r.ff, s.domega)


class PoseTask(FrameTask):
    """Position and orientation of a frame, (25) then (26): rows [x y z roll pitch yaw] (world axes)."""

    dim = 6
    config_keys = ("frame", "mask", "sole")

    def __init__(
        self,
        name: str,
        *,
        frame: str | int,
        weight: float,
        kp: float,
        kv: float,
        mask=None,
        active: bool = True,
        sole: str | None = None,
    ):
        """A pose task on `frame`.

        Args:
            name, frame, weight, kp, kv, mask, active: as `PositionTask`.
            sole: a sole of the robot description whose contact this task replaces while the sole is
                released (active only then).
        """
        super().__init__(name, frame=frame, weight=weight, kp=kp, kv=kv, mask=mask, active=active)
        self.sole = sole or None

    def current_value(self, dyn: RobotDynamics) -> Sample:
        """The frame's pose and velocity (world)."""
        fid = self.frame_id
        oMf = dyn.placement(fid)
        vel = dyn.velocity(fid)
        return Sample(
            pos=oMf.translation.copy(),
            vel=vel[:3].copy(),
            acc=np.zeros(3),
            rot=oMf.rotation.copy(),
            omega=vel[3:].copy(),
            domega=np.zeros(3),
        )

    def bind(self, rows: TaskRows) -> None:
        """The rows, and their position and orientation halves sliced once."""
        super().bind(rows)
        self._halves = tuple((x[:3], x[3:]) for x in (rows.error, rows.rate_d, rows.ff))

    def fill(self, dyn: RobotDynamics, t: float) -> None:
        """Both halves: e = [p_d - p; log(R_d R^T)^v], rates and feed-forwards, the frame's J and drift."""
        s, r = self.sample(t), self.rows
        (e_p, e_r), _, _ = self._halves
        dyn.write_pose_rows(self.frame_id, s.pos, s.rot, e_p, e_r, r.J, r.drift)  # type: ignore[arg-type]  # the reference has its kind's fields
        self._put_rates(s)

    def gather(self, t: float, p_d: np.ndarray, R_d: np.ndarray) -> None:
        """As PositionTask.gather: the desired position into p_d, the rotation into R_d."""
        s = self.sample(t)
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


# The params file's task types (`tasks.<name>.type`) -> their classes; register_task_type adds to it.
TASK_TYPES: dict[str, type[Task]] = {
    "posture": PostureTask,
    "com": ComTask,
    "position": PositionTask,
    "orientation": OrientationTask,
    "pose": PoseTask,
}


def register_task_type(name: str, cls: type[Task]) -> None:
    """Make `type: <name>` in a params file (and `ControllerConfig.add_task(name, type)`) build `cls`.

    The entry's common fields (weight, kp, kv, active; mask when `cls.dim` is fixed) are checked as
    the packaged types' are, its own fields by `cls.options` (each a `Param`: name, default, bounds),
    and `cls(name, weight=..., kp=..., kv=..., [mask=...], active=..., **options)` builds it.

    Args:
        name: the type's name in the params file.
        cls: a subclass of `Task`.

    Raises:
        ValueError: the name is taken by another class, or cls is not a Task.
    """
    if not (isinstance(cls, type) and issubclass(cls, Task)):
        raise ValueError(f"task type '{name}': {cls!r} is not a subclass of Task")
    if TASK_TYPES.get(name, cls) is not cls:
        raise ValueError(f"task type '{name}' is taken by {TASK_TYPES[name].__name__}")
    TASK_TYPES[name] = cls
