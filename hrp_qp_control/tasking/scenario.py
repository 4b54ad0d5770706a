"""Scenarios as data (config/scenarios/*.yaml): timed phases of targets and contact switches.

A phase starts when the previous one has run its `duration` and no contact switch is still
pending (a lift waiting for the CoM, a foot not yet touched down), so a slow switch delays the
following phases instead of overlapping them. Targets are relative to the values measured when
the scenario starts (`offset`, `rpy_deg`), absolute (`position`), over a sole centre (`over_sole`,
CoM only) or a keyframe of the model (`keyframe`, posture only; `initial` is the robot's initial
posture). `ScenarioRun` turns each phase
into goals submitted to a TaskManager; a rejected goal aborts the run.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from .goals import ComGoal, GoalRejected, PoseGoal, PostureGoal, ReleaseContact
from hrp_qp_control.params.errors import load_yaml
from hrp_qp_control.params.schema import Param, Record
from hrp_qp_control.robot.description import FRAME_ROLES, ConfigError, RobotDescription
from hrp_qp_control.robot.state import rotation_to_quaternion
from hrp_qp_control.runtime.resources import config_path

# A scenario file's keys (params/schema.py Record: the checks and one-line errors of the nodes' parameters).
SCENARIO_FILE = Record(
    params=(
        Param("name", "", "the scenario's name"),
        Param("description", "", "what it does"),
        Param("default_gain_set", "", "the gain set run when none is asked for (one of gain_sets)"),
    ),
    mappings=("gains", "gain_sets", "weights"),  # task or `default` -> {kp, kv}; name -> such a table; task -> weight
    lists=("phases",),
    required=("name", "gains", "phases"),
)
PHASE = Record(
    params=(
        Param("name", "", "the phase's name"),
        Param("duration", 1.0, "how long it lasts (once its contact switches are done)", "s", positive=True),
        Param("move_duration", 1.0, "its moves' duration (default: the phase's)", "s", positive=True),
    ),
    mappings=("targets", "contacts"),  # task -> TARGET; sole -> `release`
    required=("name", "duration"),
)
_XYZ = (0.0, 0.0, 0.0)
TARGET = Record(
    params=(
        Param("position", _XYZ, "absolute, world", "m", length=3),
        Param("offset", _XYZ, "from the value measured when the scenario starts", "m", length=3),
        Param("over_sole", "", "CoM: xy over this sole's centre, z kept"),
        Param(
            "rpy_deg", _XYZ, "rotation (world axes, roll-pitch-yaw) applied to the initial orientation", "deg", length=3
        ),
        Param("keyframe", "", "posture: a keyframe of the model (`initial`: the robot's initial posture)"),
        Param("interpolation", "lspb", "lspb | step", choices=("lspb", "step")),
        Param(
            "duration", 1.0, "of the move (default: the phase's move_duration, else its duration)", "s", positive=True
        ),
    )
)
GAINS = Record(
    params=(Param("kp", 1.0, "stiffness", positive=True), Param("kv", 1.0, "damping")), required=("kp", "kv")
)
WEIGHT = Param("weight", 1.0, "the task's weight", positive=True)


@dataclass(frozen=True)
class Target:
    task: str
    position: tuple | None = None  # absolute, world
    offset: tuple | None = None  # from the initial position
    over_sole: str | None = None  # CoM: xy over this sole's centre, z kept
    rpy_deg: tuple | None = None  # rotation (world axes, roll-pitch-yaw) applied to the initial orientation
    keyframe: str | None = None  # posture: the model keyframe's joint positions
    interpolation: str = "lspb"
    duration: float | None = None  # of the move; default: the phase's move_duration, else its duration


@dataclass(frozen=True)
class Phase:
    name: str
    duration: float
    targets: tuple = ()
    releases: tuple = ()  # soles to lift (released once the CoM is over the other sole)
    move_duration: float | None = None


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    gains: dict  # task or 'default' -> (kp, kv)
    gain_sets: dict  # set name -> {task: (kp, kv)}, overriding `gains`
    default_gain_set: str | None
    weights: dict
    phases: tuple
    source: Path | None = field(default=None, compare=False)

    def nominal_starts(self) -> list[float]:
        """Phase start times if no contact switch delays them."""
        return [float(x) for x in np.cumsum([0.0] + [p.duration for p in self.phases[:-1]])]

    def gains_for(self, task: str, gain_set: str | None) -> tuple[float, float]:
        overrides = self.gain_sets.get(gain_set, {}) if gain_set else {}
        return overrides.get(task) or self.gains.get(task) or self.gains["default"]

    @classmethod
    def load(cls, name_or_path: str | Path, robot: RobotDescription) -> "Scenario":
        p = Path(name_or_path)
        if p.suffix not in (".yaml", ".yml"):
            p = config_path(f"scenarios/{name_or_path}.yaml")
        if not p.exists():
            raise ConfigError(f"scenario file not found: {name_or_path}")
        raw = with_robot_overrides(load_yaml(p, "scenario file"), robot)
        return cls.from_dict(raw, robot, source=p)

    @classmethod
    def from_dict(cls, raw: dict, robot: RobotDescription, source: Path | None = None) -> "Scenario":
        """The scenario a file's mapping gives; ConfigError "<scenario file>: <key>: <problem>"."""
        where = (
            f"scenario file {source}: "
            if source
            else f"scenario {raw.get('name', '?') if isinstance(raw, dict) else '?'}: "
        )
        r = _Reading(robot, where)
        raw = SCENARIO_FILE.read(raw, where)
        gains = r.gain_table(raw["gains"], "gains")
        if "default" not in gains:
            r.fail("gains.default: missing")
        gain_sets = {}
        for set_name, table in raw.get("gain_sets", {}).items():
            gain_sets[str(set_name)] = r.gain_table(table, f"gain_sets.{set_name}")
        default_set = raw.get("default_gain_set")
        if default_set is not None and default_set not in gain_sets:
            r.fail(f"default_gain_set: {default_set!r} is not one of gain_sets {sorted(gain_sets)}")
        weights = raw.get("weights", {})
        for task in weights:
            r.known_task(task, f"weights.{task}")
        weights = Record(anything=r.tasks).read(weights, f"{where}weights.")
        weights = {t: replace(WEIGHT, name=str(t)).check(w, f"{where}weights.") for t, w in weights.items()}
        if not raw["phases"]:
            r.fail("phases: must be a non-empty list")
        return cls(
            name=raw["name"],
            description=raw.get("description", ""),
            gains=gains,
            gain_sets=gain_sets,
            default_gain_set=default_set,
            weights=weights,
            phases=tuple(r.phase(ph, f"phases[{i}]") for i, ph in enumerate(raw["phases"])),
            source=source,
        )


class _Reading:
    """A scenario file's keys against `robot`'s tasks and soles; `where` prefixes every message."""

    def __init__(self, robot: RobotDescription, where: str):
        self.robot, self.where = robot, where
        self.tasks = ("posture", "com", *robot.frames)

    def fail(self, msg: str):
        raise ConfigError(f"{self.where}{msg}")

    def known_task(self, task, key: str) -> None:
        robot = self.robot
        if task in FRAME_ROLES and task not in robot.frames:
            self.fail(
                f"{key}: needs a '{task}' frame, and robot {robot.name} ({robot.source}) maps none (its frames: "
                f"{', '.join(robot.frames)})"
            )

    def gain_table(self, table, key: str) -> dict:
        """`key`: task or `default` -> {kp, kv}."""
        for task in table if isinstance(table, dict) else ():
            self.known_task(task, f"{key}.{task}")
        table = Record(anything=(*self.tasks, "default")).read(table, f"{self.where}{key}.")
        out = {}
        for task, g in table.items():
            g = GAINS.read(g, f"{self.where}{key}.{task}.")
            out[task] = (float(g["kp"]), float(g["kv"]))
        return out

    def phase(self, ph, pre: str) -> Phase:
        robot = self.robot
        p = PHASE.read(ph, f"{self.where}{pre}.")
        duration, move = p["duration"], p.get("move_duration")
        if move is not None and move > duration:
            self.fail(f"{pre}.move_duration: {move:g} s is longer than the phase ({duration:g} s)")
        targets = []
        for task, spec in p.get("targets", {}).items():
            tpre = f"{pre}.targets.{task}"
            self.known_task(task, tpre)
            if task not in self.tasks:
                self.fail(f"{tpre}: unknown task (tasks: {', '.join(self.tasks)})")
            targets.append(self.target(task, spec, tpre))
        releases = []
        for sole, action in p.get("contacts", {}).items():
            if sole not in robot.soles:
                self.fail(f"{pre}.contacts.{sole}: unknown sole (soles: {', '.join(robot.soles)})")
            if action != "release":
                self.fail(f"{pre}.contacts.{sole}: the only action is 'release' (touch-down is automatic)")
            releases.append(sole)
        return Phase(p["name"], duration, tuple(targets), tuple(releases), move)

    def target(self, task: str, spec, pre: str) -> Target:
        robot = self.robot
        allowed = {"posture": {"keyframe"}, "com": {"position", "offset", "over_sole"}}.get(
            task, {"position", "offset", "rpy_deg"}
        )
        if isinstance(spec, dict):
            wrong = sorted(set(spec) - allowed - {"interpolation", "duration"})
            if wrong and wrong[0] in TARGET.keys():
                self.fail(f"{pre}.{wrong[0]}: does not apply to task {task} (use {', '.join(sorted(allowed))})")
        t = TARGET.read(spec, f"{self.where}{pre}.")
        given = set(t) - {"interpolation", "duration"}
        if not given:
            self.fail(f"{pre}: gives no target (use {', '.join(sorted(allowed))})")
        if len(given & {"position", "offset", "over_sole"}) > 1:
            self.fail(f"{pre}: give only one of position, offset, over_sole")
        interp = t.get("interpolation", "lspb")
        if task == "posture":
            if interp != "lspb":
                self.fail(f"{pre}.interpolation: posture targets are lspb only")
            keyframe_posture(robot, t["keyframe"], where=f"{self.where}{pre}.keyframe")
        if "over_sole" in t and t["over_sole"] not in robot.soles:
            self.fail(f"{pre}.over_sole: {t['over_sole']!r} is not a sole ({', '.join(robot.soles)})")
        vec = lambda k: tuple(t[k]) if k in t else None
        return Target(
            task=task,
            position=vec("position"),
            offset=vec("offset"),
            over_sole=t.get("over_sole"),
            rpy_deg=vec("rpy_deg"),
            keyframe=t.get("keyframe"),
            interpolation=interp,
            duration=t.get("duration"),
        )


def with_robot_overrides(raw: dict, robot: RobotDescription) -> dict:
    """The scenario with the robot file's `scenario_overrides.<scenario>.<phase>.<task>` targets in place
    of the scenario's own (amounts that depend on the robot: a pitch its waist allows, a lift height)."""
    overrides = robot.scenario_overrides.get(raw.get("name"), {})
    if not overrides:
        return raw
    phases = {ph.get("name"): ph for ph in raw.get("phases") or [] if isinstance(ph, dict)}
    for phase, targets in overrides.items():
        if phase not in phases or not isinstance(targets, dict):
            raise ConfigError(
                f"robot file {robot.source}: scenario_overrides.{raw.get('name')}.{phase}: the scenario "
                f"has no phase '{phase}' (phases: {', '.join(map(str, phases))})"
            )
        phases[phase]["targets"] = {**(phases[phase].get("targets") or {}), **targets}
    return raw


INITIAL_POSTURE = "initial"  # `keyframe: initial`: the robot file's initial posture, whatever its keyframe's name


def keyframe_posture(robot: RobotDescription, name: str, where: str = "keyframe") -> np.ndarray:
    """The actuated joints' positions (description order) in one of the model's keyframes."""
    if name == INITIAL_POSTURE:
        name = robot.initial_keyframe
    m = mujoco.MjModel.from_xml_path(str(robot.model_path))
    k = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, str(name))
    if k < 0:
        raise ConfigError(f"{where}: '{name}' is not a keyframe of {robot.model_path.name}")
    adr = [m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in robot.joint_names]
    return m.key_qpos[k][adr].copy()


def rpy_matrix(rpy_deg) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), world axes."""
    return pin.rpy.rpyToMatrix(*np.radians(rpy_deg))


class ScenarioRun:
    """One execution of a Scenario through a TaskManager (call order: the manager's update)."""

    def __init__(self, scenario: Scenario, robot: RobotDescription, gain_set: str | None = None):
        gain_set = gain_set or scenario.default_gain_set
        if gain_set is not None and not scenario.gain_sets:
            raise ConfigError(
                f"scenario {scenario.name} has no gain sets: run it without one (gain set '{gain_set}' asked for)"
            )
        if gain_set is not None and gain_set not in scenario.gain_sets:
            raise ConfigError(
                f"scenario {scenario.name}: gain set '{gain_set}' is not one of {sorted(scenario.gain_sets)}"
            )
        self.scenario = scenario
        self.robot = robot
        self.gain_set = gain_set
        self.name = scenario.name
        self.initial: dict | None = None
        self.index = -1
        self.phase_times: list[tuple[str, float, float | None]] = []  # (name, start, end)
        self.completed = False
        self.aborted: str | None = None
        self._postures: dict[str, np.ndarray] = {}

    @property
    def phase(self) -> str:
        if self.aborted:
            return f"aborted: {self.aborted}"
        if self.completed:
            return "completed"
        if self.index < 0:
            return "starting"
        return f"{self.index + 1}/{len(self.scenario.phases)} {self.scenario.phases[self.index].name}"

    @property
    def finished(self) -> bool:
        return self.completed or self.aborted is not None

    def update(self, t: float, manager, measured) -> None:
        if self.finished:
            return
        if self.initial is None:
            self.initial = {k: v for k, v in measured.items()}
            for task in manager.tasks:
                manager.set_gains(task, *self.scenario.gains_for(task, self.gain_set))
            for task, w in self.scenario.weights.items():
                manager.set_weight(task, w)
            self._start(0, t, manager)
            return
        name, start, _ = self.phase_times[-1]
        if t < start + self.scenario.phases[self.index].duration - 1e-9 or manager.contact_switch_pending:
            return
        self.phase_times[-1] = (name, start, t)
        if self.index + 1 == len(self.scenario.phases):
            self.completed = True
        else:
            self._start(self.index + 1, t, manager)

    def _abort(self, reason: str) -> None:
        if self.aborted is None:
            self.aborted = f"{self.scenario.phases[self.index].name}: {reason}"

    def _start(self, i: int, t: float, manager) -> None:
        self.index = i
        phase = self.scenario.phases[i]
        self.phase_times.append((phase.name, t, None))
        for sole in phase.releases:
            manager.submit(ReleaseContact(sole), on_reject=self._abort)
        for target in phase.targets:
            if self.aborted:
                return
            try:
                goal = self._goal(target, phase, manager)
            except GoalRejected as e:
                self._abort(e.reason)
                return
            manager.submit(goal, on_reject=self._abort)

    def _goal(self, tg: Target, phase: Phase, manager):
        duration = tg.duration or phase.move_duration or phase.duration
        if tg.task == "posture":
            assert tg.keyframe is not None  # a posture target is a keyframe (checked at load)
            if tg.keyframe not in self._postures:
                self._postures[tg.keyframe] = keyframe_posture(self.robot, tg.keyframe)
            return PostureGoal(self.robot.joint_names, (duration,), (tuple(self._postures[tg.keyframe]),))
        assert self.initial is not None  # measured at the scenario's first update
        initial = self.initial.get(tg.task)
        if initial is None:
            raise GoalRejected(f"{tg.task}: no measured value at the scenario's start")
        if tg.position is not None:
            position = np.array(tg.position)
        elif tg.offset is not None:
            position = initial.pos + np.array(tg.offset)
        elif tg.over_sole is not None:
            centre = manager.support().vertices[tg.over_sole].mean(axis=0)
            position = np.array([centre[0], centre[1], initial.pos[2]])
        else:
            position = initial.pos
        if tg.task == "com":
            return ComGoal(tuple(position), duration=duration, interpolation=tg.interpolation)
        rot = initial.rot if tg.rpy_deg is None else rpy_matrix(tg.rpy_deg) @ initial.rot
        return PoseGoal(
            tg.task, tuple(position), rotation_to_quaternion(rot), duration=duration, interpolation=tg.interpolation
        )
