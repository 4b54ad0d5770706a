"""All tasks' rows stacked into the QP's cost (paper section III-D, eq. 23).

Each task writes its own rows (controller/tasks.py: J, error e, desired rate, feed-forward, drift Jdot
alpha, and its W, kp, kv when they change) into views of the stacked arrays here; the stack then
forms every row's objective at once,

    b = kp e + kv (rate_d - J alpha) + ff - drift,

the measured rate being J alpha. A posture task's J is a selection matrix S, so its part of
A^T W^2 A is diagonal: the stack names those rows (`diag_rows`, their columns `diag_cols`) for the
formulation to keep them out of the dense product (unless another posture task already covers one
of its joints: then they stay dense).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping

import numpy as np

from .qp import kernels
from hrp_qp_control.robot.dynamics import RobotDynamics
from .tasks import OrientationTask, PoseTask, PositionTask, PostureTask, Task, TaskRows, as_slice

__all__ = ["TaskErrors", "TaskStack", "as_slice"]


# The package's frame tasks, whose rows one compiled kernel fills (FrameTasks); a subclass (which
# may fill its rows otherwise) and every other task fill their own (Task.fill).
_COMPILED_FRAME_TASKS = (PoseTask, OrientationTask, PositionTask)


def _is_frame_task(task: Task) -> bool:
    return type(task) in _COMPILED_FRAME_TASKS


class FrameTasks:
    """The frame tasks' rows in one compiled call (kernels.fill_frame_tasks): each task's frame,
    its rows in the stack, its frame's supporting columns, and its reference's samples gathered
    here (task k in row k) before the call."""

    def __init__(self, stack: TaskStack, dyn: RobotDynamics):
        self.tasks: list[PoseTask | OrientationTask | PositionTask] = [
            t for t in stack._task_list if isinstance(t, _COMPILED_FRAME_TASKS) and _is_frame_task(t)
        ]
        frame_ids = [t.frame_id for t in self.tasks]
        n = len(self.tasks)
        starts = dict(zip(stack._task_list, stack.starts.tolist()))
        self.lin_row = np.full(n, -1, dtype=np.int64)
        self.ang_row = np.full(n, -1, dtype=np.int64)
        for k, t in enumerate(self.tasks):
            r0 = starts[t]
            if isinstance(t, PoseTask):
                self.lin_row[k], self.ang_row[k] = r0, r0 + 3
            elif isinstance(t, PositionTask):
                self.lin_row[k] = r0
            else:
                self.ang_row[k] = r0
        self.cols, self.col_start, self.joint_start = dyn.supporting_columns(frame_ids)
        self.p_d, self.R_d = np.zeros((n, 3)), np.zeros((n, 3, 3))
        self.task_idx = np.array([stack._task_list.index(t) for t in self.tasks], dtype=np.int64)
        # the frames' rotations and positions: tuples of views of data.oMf (dyn.pose), read in place
        poses = [dyn.pose(fid) for fid in frame_ids]
        self.R, self.p = tuple(R for R, _ in poses), tuple(p for _, p in poses)
        # per task: the task, then its rows of p_d and R_d (views taken once)
        self._gather = [(t, self.p_d[k], self.R_d[k]) for k, t in enumerate(self.tasks)]
        self.dyn = dyn
        self.J_world = dyn.data.J  # pinocchio's joint Jacobians (world), read in place
        self.stack = stack
        # the kernel's arguments after data.J and v: constant objects, filled in place
        self._tail = (
            self.cols,
            self.col_start,
            self.joint_start,
            self.R,
            self.p,
            self.p_d,
            self.R_d,
            stack.active,
            self.task_idx,
            self.lin_row,
            self.ang_row,
            stack.A,
            stack.error,
            stack.drift,
        )

    def warm_up(self) -> None:
        """The kernel compiled (or loaded from numba's cache) for these arrays, outside any tick
        (no task active: nothing of the stack's written)."""
        st = self.stack
        *head, active, task_idx, lin_row, ang_row, A, error, drift = self._tail
        kernels.fill_frame_tasks(
            np.zeros((6, st.A.shape[1]), order="F"),  # data.J's layout
            np.zeros(st.A.shape[1]),
            *head,
            np.zeros_like(active),
            task_idx,
            lin_row,
            ang_row,
            np.zeros_like(A),
            np.zeros_like(error),
            np.zeros_like(drift),
        )

    def fill(self, t: float) -> None:
        """The references' samples at t gathered (each active task's), then the kernel."""
        for task, p_d, R_d in self._gather:
            if task._active:
                task.gather(t, p_d, R_d)
        kernels.fill_frame_tasks(self.J_world, self.dyn.v, *self._tail)


class TaskStack:
    """The rows of `tasks` (in their order), bound to the tasks at construction."""

    def __init__(self, tasks: dict[str, Task], nv: int, dyn: RobotDynamics | None = None):
        """With `dyn` and the kernels compiled (controller/qp/kernels.py), the frame tasks' rows are one
        kernel call a tick (FrameTasks); else each task fills its own rows (its pinocchio calls)."""
        self.tasks = tasks
        m = sum(t.dim for t in tasks.values())
        self.m = m
        self.A = np.zeros((m, nv))  # the tasks' Jacobians
        self.b = np.zeros(m)  # the objectives
        # b's terms and their factors, as rows of two arrays (`objective`: b in two operations,
        # their product and its sum over the rows): terms [rate_d - J alpha, e, ff, drift],
        # factors [kv, kp, 1, -1].
        self._terms, self._factors, self._products = np.zeros((4, m)), np.zeros((4, m)), np.zeros((4, m))
        self._factors[2], self._factors[3] = 1.0, -1.0
        self.kv, self.kp = self._factors[0], self._factors[1]  # per row: the gains
        self.error, self.ff, self.drift = self._terms[1], self._terms[2], self._terms[3]
        self.weight, self.rate_d = np.zeros(m), np.zeros(m)  # per row: W's diagonal, desired rate
        self.active = np.zeros(len(tasks))  # per task: 1.0 while active
        dense_rows: list[int] = []
        diag_rows: list[int] = []
        diag_cols: list[int] = []
        m = 0
        for i, t in enumerate(tasks.values()):
            rows = slice(m, m + t.dim)
            t.bind(
                TaskRows(
                    self.A[rows],
                    self.error[rows],
                    self.rate_d[rows],
                    self.ff[rows],
                    self.drift[rows],
                    self.weight[rows],
                    self.kp[rows],
                    self.kv[rows],
                    self.active[i : i + 1],
                )
            )
            # the package's posture task: J a selection, constant (a subclass may fill another J)
            if type(t) is PostureTask and not set(t.v_idx) & set(diag_cols):
                diag_rows += range(rows.start, rows.stop)
                diag_cols += list(t.v_idx)
            else:
                dense_rows += range(rows.start, rows.stop)
            m += t.dim
        self.n_dense = len(dense_rows)
        self.dense_rows = as_slice(np.array(dense_rows, dtype=int))
        self.diag_rows, self.diag_cols = as_slice(np.array(diag_rows, dtype=int)), np.array(diag_cols, dtype=int)
        self.diag_flat = self.diag_cols * (nv + 1)  # their entries in a flattened nv x nv matrix
        self.work = np.zeros(m)  # scratch of one value per row
        # task_errors: per task, the norm of its tracked (unmasked) error rows.
        self._tracked_rows = np.concatenate([t.mask != 0 for t in tasks.values()] + [np.zeros(0)]).astype(float)
        self.starts = np.cumsum([0] + [t.dim for t in tasks.values()])[:-1]  # each task's first row
        self._names = list(tasks)
        self._task_list = list(tasks.values())
        self.frame_tasks: FrameTasks | None = None
        self._other_tasks = self._task_list
        if dyn is not None and kernels.COMPILED and any(map(_is_frame_task, self._task_list)):
            self.frame_tasks = FrameTasks(self, dyn)
            self.frame_tasks.warm_up()
            self._other_tasks = [t for t in self._task_list if not _is_frame_task(t)]

    def objective(self, dyn: RobotDynamics, t: float) -> None:
        """The active tasks' rows at time t, then b of every row (an inactive task's weight is 0)."""
        frames = self.frame_tasks
        if frames is not None and frames.dyn is not dyn:
            frames = None  # another model's dynamics: each task its own rows
        if frames is None:
            tasks = self._task_list
        else:
            frames.fill(t)
            tasks = self._other_tasks
        for task in tasks:
            if task._active:
                task.fill(dyn, t)
        terms = self._terms
        self.A.dot(dyn.v, out=self.work)  # the tasks' measured rates
        np.subtract(self.rate_d, self.work, out=terms[0])
        # kv (rate_d - J alpha) + kp e + ff - drift, added in that order
        np.multiply(self._factors, terms, out=self._products)
        np.add.reduce(self._products, axis=0, out=self.b)

    def largest_objective(self, limit: float) -> tuple[str, float] | None:
        """(task, |objective|) of the weighted row asking the most, when that is beyond `limit`."""
        work = np.abs(self.b, out=self.work)
        # work[argmax]: the max (a NaN if any: left to the solver's data check) without max()'s
        # wrapper. First over every row: when none is beyond the limit, no weighted one is.
        if not (work.size and work[work.argmax()] > limit):
            return None
        work *= self.weight != 0.0
        row = int(work.argmax())
        if not work[row] > limit:
            return None
        task = self._names[int(np.searchsorted(self.starts, row, side="right")) - 1]
        return task, float(work[row])

    def task_errors(self) -> TaskErrors:
        """Active task -> norm of its tracked (unmasked) error now, computed when first read (from
        a copy of the error rows and the tasks' activity taken here, in one operation): the tick
        does not wait for a diagnostic."""
        return TaskErrors(self, np.concatenate((self.error, self.active)))

    def _norms(self, errors_and_activity: np.ndarray) -> dict[str, float]:
        m = self.m
        tracked = np.multiply(errors_and_activity[:m], self._tracked_rows)
        tracked *= tracked
        norms = np.sqrt(np.add.reduceat(tracked, self.starts)).tolist() if self.tasks else []
        active = errors_and_activity[m:].tolist()
        return {name: e for name, e, on in zip(self._names, norms, active) if on}


class TaskErrors(Mapping):
    """Task -> norm of its tracked error at one tick (the active tasks), computed on first read."""

    __slots__ = ("_stack", "_snapshot", "_norms")

    def __init__(self, stack: TaskStack, snapshot: np.ndarray):
        self._stack, self._snapshot = stack, snapshot
        self._norms: dict[str, float] | None = None

    def _values(self) -> dict[str, float]:
        if self._norms is None:
            self._norms = self._stack._norms(self._snapshot)
        return self._norms

    def __getitem__(self, name: str) -> float:
        return self._values()[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._values())

    def __len__(self) -> int:
        return len(self._values())

    def __repr__(self) -> str:
        return repr(self._values())

    def __reduce__(self):  # pickled and copied as the plain dict it reads as
        return dict, (self._values(),)
