"""The task manager core: goals in, LSPB references and contact switches out to the controller.

Goals are checked twice: `submit` checks what needs only the goal (numbers, frames, joints, times);
`update(t, measured)` then applies the queued goals in arrival order, checking what depends on the
support at that moment (CoM inside the support polygon, not lifting the only support sole).
Each trajectory starts at t from the task's current reference (or its measured value if the task
has none yet), at rest.

Contacts (the paper: a sole constraint and its foot pose task are never active together; the
controller's `set_contact` switches the sole's foot task itself, and holds it where it is):
- lifting a sole (a foot goal with the whole sole above the ground, or `ReleaseContact`) waits
  until the measured CoM is over the other sole (inside its polygon, `com_margin` from the edges);
  then the sole contact is released and the foot trajectory starts from the measured foot pose `release_delay` later
  (the controller ramps the sole force to zero meanwhile);
- a foot trajectory that ends on the ground (its sole's lowest vertex) re-establishes the contact at touch-down: once the
  trajectory has ended and the sole's lowest vertex is within `touchdown_tolerance` of the ground
  (the controller's contact then levels a tilted sole: Table IV tracks its roll and pitch).
A lift still waiting after `release_timeout` is rejected.
`reset` is for a new simulation: everything timed on the old one goes, every sole is a contact again.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np
import pinocchio as pin

from .goals import (
    ComGoal,
    GoalRejected,
    GoalValidator,
    PoseGoal,
    PoseTrajectoryGoal,
    PostureGoal,
    ReleaseContact,
    Support,
    foot_tasks,
    polygon_depth,
    sole_vertex_offsets,
)
from hrp_qp_control.robot.model import build_controller_model, joint_map
from hrp_qp_control.controller.reference import Constant, Reference, Sample
from hrp_qp_control.robot.description import RobotDescription
from .scenario import Scenario, ScenarioRun
from hrp_qp_control.params.task_manager import TaskManagerParams
from .trajectory import LSPB, PoseLSPB, through_waypoints


@dataclass(frozen=True)
class TaskManagerStatus:
    phase: str
    active_contacts: tuple
    pending_releases: tuple
    rejections: int
    last_rejection: str | None
    scenario: str | None = None

    def as_dict(self) -> dict:
        return {
            "phase": self.phase,
            "scenario": self.scenario,
            "active_contacts": list(self.active_contacts),
            "pending_releases": list(self.pending_releases),
            "rejections": self.rejections,
            "last_rejection": self.last_rejection,
        }


@dataclass
class _Queued:
    goal: Any  # a goal of tasking/goals.py
    data: dict
    on_reject: Callable[[str], None] | None


@dataclass
class _PendingRelease:
    since: float
    goal: _Queued | None  # the foot goal to start once released (None: hold the foot where it is)
    on_reject: Callable[[str], None] | None


class TaskManager:
    """Holds the task references and the contact state; drives a controller through its API."""

    def __init__(
        self,
        controller,
        robot: RobotDescription,
        params: TaskManagerParams | None = None,
        on_reject: Callable[[str], None] | None = None,
    ):
        self.ctrl = controller
        self.robot = robot
        self.params = params or TaskManagerParams()
        p = self.params
        self.validator = GoalValidator.from_robot(
            robot,
            quaternion_tolerance=p.quaternion_tolerance,
            com_margin=p.com_margin,
            ground_height=p.ground_height,
            lift_threshold=p.lift_threshold,
        )
        self.feet = foot_tasks(robot)  # foot task -> sole
        self.foot_of = {sole: task for task, sole in self.feet.items()}
        self._offsets = sole_vertex_offsets(robot, {sole: robot.frames[task] for task, sole in self.feet.items()})
        self.pose_tasks = tuple(robot.frames)
        self.tasks = ("posture", "com", *self.pose_tasks)
        self.contacts = set(robot.soles)
        self.references: dict[str, Reference] = {}
        self.rejections = 0
        self.last_rejection: str | None = None
        self._on_reject = on_reject
        self._queue: deque[_Queued] = deque()
        self._pending: dict[str, _PendingRelease] = {}
        self._landing: dict[str, float] = {}  # foot task -> time its trajectory reaches the ground
        self._measured: Mapping[str, Sample] = {}
        self._support: tuple | None = None  # (vertices, {contacts: Support}) of the current measurement
        self._scenario: ScenarioRun | None = None
        self.t = 0.0

    # ---- goals -------------------------------------------------------------------------------

    def submit(self, goal, on_reject: Callable[[str], None] | None = None) -> bool:
        """Queue a goal after its static checks; False (and the reason recorded) if rejected."""
        try:
            data = self.validator.check(goal)
        except GoalRejected as e:
            self._reject(e.reason, on_reject)
            return False
        self._queue.append(_Queued(goal, data, on_reject))
        return True

    def set_gains(self, task: str, kp: float, kv: float) -> None:
        """A task's PD gains (the controller's `set_task_gains`).

        Raises:
            KeyError: no such task.
        """
        self._known(task)
        self.ctrl.set_task_gains(task, kp, kv)

    def set_weight(self, task: str, weight: float) -> None:
        """A task's weight (the controller's `set_task_weight`).

        Raises:
            KeyError: no such task.
        """
        self._known(task)
        self.ctrl.set_task_weight(task, weight)

    def run_scenario(self, scenario: str | Scenario, gain_set: str | None = None) -> ScenarioRun:
        """Sequence a scenario (a name in config/scenarios, a file, or a Scenario) from the next update on.

        Replaces a running one; raises ConfigError for a bad file or gain set.
        """
        if not isinstance(scenario, Scenario):
            scenario = Scenario.load(scenario, self.robot)
        run = self._scenario = ScenarioRun(scenario, self.robot, gain_set)
        return run

    @property
    def scenario(self):
        """The scenario being run, or None."""
        return self._scenario

    @property
    def contact_switch_pending(self) -> bool:
        """A lift waits for the CoM, or a foot trajectory for its touch-down."""
        return bool(self._pending or self._landing)

    def status(self) -> TaskManagerStatus:
        """Its phase, the last goals and rejections, the pending contact switch."""
        if self._scenario is not None:
            phase = self._scenario.phase
        elif self._pending:
            phase = "waiting for the CoM over the support sole"
        elif self._landing:
            phase = "waiting for touch-down"
        elif any(getattr(r, "t_end", -np.inf) > self.t for r in self.references.values()):
            phase = "moving"
        else:
            phase = "idle"
        return TaskManagerStatus(
            phase=phase,
            active_contacts=tuple(sorted(self.contacts)),
            pending_releases=tuple(sorted(self._pending)),
            rejections=self.rejections,
            last_rejection=self.last_rejection,
            scenario=None if self._scenario is None else self._scenario.name,
        )

    def reset(self) -> None:
        """A new simulation: hold the measured configuration from the next update on.

        Drops the references, the scenario, pending lifts and touch-downs (all timed on the old
        simulation) and makes every sole a contact again, as at start-up (a reset controller does
        the same). Queued goals stay: they are not timed, and start from the new measurement.
        The rejection counts stay too.
        """
        self.references.clear()
        self._scenario = None
        self._pending.clear()
        self._landing.clear()
        self.contacts = set(self.robot.soles)

    # ---- the tick ----------------------------------------------------------------------------

    def update(self, t: float, measured: Mapping[str, Sample]) -> None:
        """One tick: scenario steps, queued goals, pending lifts, touch-downs (in that order).

        `measured` maps task names to their measured `Sample`: 'com' and the foot tasks are needed
        for the support checks; any task a goal starts from without a held reference, too.
        """
        self.t = float(t)
        self._measured = measured
        self._support = None  # the sole vertices follow the measurement
        if self._scenario is not None:
            self._scenario.update(self.t, self, measured)
        while self._queue:
            q = self._queue.popleft()
            try:
                self._apply(q)
            except GoalRejected as e:
                self._reject(e.reason, q.on_reject)
            else:
                if self._scenario is not None and self._scenario.finished:
                    self._scenario = None  # the status follows the goal now, not how the last scenario ended
        self._release_when_ready()
        self._touch_down()

    # ---- internals ---------------------------------------------------------------------------

    def _known(self, task: str) -> None:
        if task not in self.tasks:
            raise ValueError(f"unknown task '{task}' (tasks: {', '.join(self.tasks)})")

    def _reject(self, reason: str, callback) -> None:
        self.rejections += 1
        self.last_rejection = reason
        for cb in (callback, self._on_reject):
            if cb is not None:
                cb(reason)

    def support(self, contacts=None) -> Support:
        """Measured sole vertices (world) and the contacts (default: the active ones); one object
        per measurement and contact set, so that a burst of goals shares its polygons."""
        key = frozenset(self.contacts if contacts is None else contacts)
        if self._support is None:
            vertices = {}
            for sole, task in self.foot_of.items():
                s = self._measured_value(task)
                assert s.rot is not None  # a foot task's measurement is a pose
                vertices[sole] = s.pos + self._offsets[sole] @ s.rot.T
            self._support = (vertices, {})
        vertices, by_contacts = self._support
        if key not in by_contacts:
            by_contacts[key] = Support(key, vertices)
        return by_contacts[key]

    def _measured_value(self, task: str) -> Sample:
        s = self._measured.get(task)
        if s is None:
            raise GoalRejected(f"{task}: no measured value yet")
        return s

    def _current(self, task: str) -> Sample:
        ref = self.references.get(task)
        return ref.sample(self.t) if ref is not None else self._measured_value(task)

    def _staying(self) -> set:
        return self.contacts - set(self._pending)

    def _lifting(self, sole: str) -> set:
        """The contacts as they would be checked for lifting `sole`: other pending lifts count as gone."""
        return self._staying() | ({sole} & self.contacts)

    def _set_reference(self, task: str, ref) -> None:
        self.references[task] = ref
        self.ctrl.set_reference(task, ref)

    def _plan(self, make) -> object:
        try:
            return make()
        except ValueError as e:
            raise GoalRejected(str(e)) from None

    def _lspb(self, kind: str, start, goal, duration):
        lim = self.params.limits[kind]
        if duration is None:
            fastest = LSPB(start, goal, vmax=lim.vmax, amax=lim.amax).t_end
            duration = max(lim.duration, fastest)
        return self._plan(lambda: LSPB(start, goal, duration, vmax=lim.vmax, amax=lim.amax, t0=self.t))

    def _pose_limits(self) -> dict:
        lp, lo = self.params.limits["position"], self.params.limits["orientation"]
        return dict(vmax=lp.vmax, amax=lp.amax, wmax=lo.vmax, dwmax=lo.amax)

    def _pose(self, start: Sample, position, rotation, duration, t0):
        lim = self._pose_limits()
        a, b = (start.pos, start.rot), (position, rotation)
        if duration is None:
            fastest = PoseLSPB(a, b, **lim).t_end
            duration = max(self.params.limits["position"].duration, self.params.limits["orientation"].duration, fastest)
        return self._plan(lambda: PoseLSPB(a, b, duration, t0=t0, **lim))

    def _apply(self, q: _Queued) -> None:
        g, d = q.goal, q.data
        if isinstance(g, ComGoal):
            self.validator.check_com(d["position"], self.support(), self._staying())
            if d["interpolation"] == "step":
                ref = Constant(pos=d["position"])
            else:
                ref = self._lspb("com", self._current("com").pos, d["position"], d["duration"])
            self._set_reference("com", ref)
        elif isinstance(g, PoseGoal):
            if g.task in self.feet:
                if d["interpolation"] == "step":
                    raise GoalRejected(f"{g.task}: step goals are not allowed for feet (use lspb)")
                self._foot_goal(g.task, q)
            elif d["interpolation"] == "step":
                self._set_reference(g.task, Constant(pos=d["position"], rot=d["rotation"]))
            else:
                self._set_reference(
                    g.task, self._pose(self._current(g.task), d["position"], d["rotation"], d["duration"], self.t)
                )
        elif isinstance(g, PoseTrajectoryGoal):
            if g.task in self.feet:
                self._foot_goal(g.task, q)
            else:
                self._set_reference(g.task, self._pose_waypoints(self._current(g.task), d, self.t))
        elif isinstance(g, PostureGoal):
            self._set_reference("posture", self._posture(d))
        elif isinstance(g, ReleaseContact):
            sole = d["sole"]
            self.validator.check_release(sole, self.support(self._lifting(sole)))
            self._pending.setdefault(sole, _PendingRelease(self.t, None, q.on_reject))

    def _posture(self, d: dict):
        start = np.array(self._current("posture").pos, dtype=float)
        rows: list[np.ndarray] = []
        for row in d["positions"]:
            full = (rows[-1] if rows else start).copy()
            full[d["indices"]] = row
            rows.append(full)
        lim = self.params.limits["posture"]
        return self._plan(
            lambda: through_waypoints(
                lambda a, b, dur, t0: LSPB(a, b, dur, vmax=lim.vmax, amax=lim.amax, t0=t0),
                start,
                d["times"],
                rows,
                self.t,
            )
        )

    def _pose_waypoints(self, start: Sample, d: dict, t0: float):
        lim = self._pose_limits()
        targets = list(zip(d["positions"], d["rotations"]))
        return self._plan(
            lambda: through_waypoints(
                lambda a, b, dur, ts: PoseLSPB(a, b, dur, t0=ts, **lim), (start.pos, start.rot), d["times"], targets, t0
            )
        )

    def _sole_heights(self, task: str, q: _Queued) -> list[float]:
        """Height of the sole's lowest vertex at each waypoint of a foot goal."""
        d = q.data
        poses = zip(d["positions"], d["rotations"]) if "positions" in d else [(d["position"], d["rotation"])]
        offsets = self._offsets[self.feet[task]]
        return [float((p + offsets @ R.T)[:, 2].min()) for p, R in poses]

    def _foot_goal(self, task: str, q: _Queued) -> None:
        sole = self.feet[task]
        heights = self._sole_heights(task, q)
        pending = self._pending.get(sole)
        if pending is not None:  # a newer goal for a sole waiting to lift replaces the older one
            if not any(self.validator.lifts(h) for h in heights):
                raise GoalRejected(f"{task}: the {sole} sole is waiting to lift; a goal on the ground would drag it")
            self._foot_reference(q, self._current(task), self.t)
            pending.goal, pending.on_reject = q, q.on_reject
            return
        self.validator.check_foot(task, heights, self.support(self._lifting(sole)))
        ref, lands = self._foot_reference(q, self._current(task), self.t)  # rejects infeasible goals now
        if sole in self.contacts:
            self._pending[sole] = _PendingRelease(self.t, q, q.on_reject)
        else:
            self._start_foot(task, ref, lands)

    def _foot_reference(self, q: _Queued, start: Sample, t0: float) -> tuple[Reference, bool]:
        """The foot trajectory of a goal, and whether it ends on the ground."""
        d = q.data
        if isinstance(q.goal, PoseTrajectoryGoal):
            ref = self._pose_waypoints(start, d, t0)
        else:
            ref = self._pose(start, d["position"], d["rotation"], d["duration"], t0)
        return ref, not self.validator.lifts(self._sole_heights(q.goal.task, q)[-1])

    def _start_foot(self, task: str, ref, lands: bool) -> None:
        self._set_reference(task, ref)
        if lands:
            self._landing[task] = ref.t_end
        else:
            self._landing.pop(task, None)

    def _release_when_ready(self) -> None:
        for sole, pending in list(self._pending.items()):
            task = self.foot_of[sole]
            try:
                other = self._staying()
                support = self.support()
                com = self._measured_value("com").pos
                ready = len(other) > 0 and polygon_depth(support.polygon(other), com) >= self.params.com_margin
                if not ready:
                    if self.t - pending.since > self.params.release_timeout:
                        raise GoalRejected(
                            f"{task}: the CoM did not come over the {'+'.join(sorted(other))} sole within "
                            f"{self.params.release_timeout:g} s; the {sole} sole stays on the ground"
                        )
                    continue
                foot = self._measured_value(task)
                ref: Reference
                if pending.goal is None:
                    ref, lands = Constant(pos=foot.pos, rot=foot.rot), False
                else:
                    ref, lands = self._foot_reference(pending.goal, foot, self.t + self.params.release_delay)
                del self._pending[sole]
                self.ctrl.set_contact(sole, False)  # before the reference: the controller holds the foot
                self.contacts.discard(sole)
                self._start_foot(task, ref, lands)
            except GoalRejected as e:
                self._pending.pop(sole, None)
                self._reject(e.reason, pending.on_reject)

    def _touch_down(self) -> None:
        for task, t_ground in list(self._landing.items()):
            if self.t < t_ground:
                continue
            sole = self.feet[task]
            lowest = self.support().vertices[sole][:, 2].min()  # a tilted sole touches with a corner first
            if lowest - self.params.ground_height <= self.params.touchdown_tolerance:
                del self._landing[task]
                self.references.pop(task, None)
                self.ctrl.set_contact(sole, True)
                self.contacts.add(sole)


def measure(controller, tasks) -> dict[str, Sample]:
    """The measured values a TaskManager needs, from an in-process controller."""
    return {task: controller.current_value(task) for task in tasks}


class ConfigurationMeasure:
    """The measured values a TaskManager needs, from a configuration through the exact model.

    For a task manager without the controller in its process: q = [p, quat xyzw, qj] in the
    pinocchio convention, joints in description order (RobotState.q). Rates are not measured (zero).
    """

    def __init__(self, robot: RobotDescription):
        self.model = build_controller_model(robot, mass_error=0.0)
        self.data = self.model.createData()
        self.jm = joint_map(robot, self.model)
        self._q = pin.neutral(self.model)

    def __call__(self, q: np.ndarray) -> dict[str, Sample]:
        q = np.asarray(q, dtype=float)
        self._q[:7] = q[:7]
        self._q[self.jm.q_idx] = q[7:]
        pin.framesForwardKinematics(self.model, self.data, self._q)
        z3 = np.zeros(3)
        com = pin.centerOfMass(self.model, self.data, self._q).copy()
        out = {"com": Sample(pos=com, vel=z3, acc=z3), "posture": Sample(pos=q[7:].copy(), vel=np.zeros(len(q) - 7))}
        for task, fid in self.jm.frame_ids.items():
            oMf = self.data.oMf[fid]
            out[task] = Sample(pos=oMf.translation.copy(), vel=z3, acc=z3, rot=oMf.rotation.copy(), omega=z3, domega=z3)
        return out
