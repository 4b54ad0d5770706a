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

from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from .goals import ComGoal, GoalRejected, PoseGoal, PostureGoal, ReleaseContact
from hrp_qp_control.params.errors import load_yaml
from hrp_qp_control.robot.description import FRAME_ROLES, ConfigError, RobotDescription
from hrp_qp_control.robot.state import rotation_to_quaternion
from hrp_qp_control.runtime.resources import config_path

TARGET_KEYS = {"position", "offset", "over_sole", "rpy_deg", "keyframe", "interpolation", "duration"}
PHASE_KEYS = {"name", "duration", "move_duration", "targets", "contacts"}
SCENARIO_KEYS = {"name", "description", "gains", "gain_sets", "default_gain_set", "weights", "phases"}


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
        where = f"scenario file {source}" if source else f"scenario {raw.get('name', '?')}"

        def fail(msg):
            raise ConfigError(f"{where}: {msg}")

        def keys(d, allowed, prefix, required=()):
            if not isinstance(d, dict):
                fail(f"'{prefix}' must be a mapping")
            unknown = sorted(set(d) - allowed)
            if unknown:
                fail(f"unknown key '{prefix}.{unknown[0]}'" if prefix else f"unknown key '{unknown[0]}'")
            for k in required:
                if k not in d:
                    fail(f"missing key '{prefix}.{k}'" if prefix else f"missing key '{k}'")

        def number(x, key, positive=True):
            try:
                v = float(x)
            except (TypeError, ValueError):
                fail(f"'{key}' must be a number (got {x!r})")
            if not np.isfinite(v) or (positive and v <= 0):
                fail(f"'{key}' must be {'> 0' if positive else 'finite'} (got {x!r})")
            return v

        def vector(x, key, n=3):
            if not isinstance(x, (list, tuple)) or len(x) != n:
                fail(f"'{key}' must be a list of {n} numbers")
            return tuple(number(v, f"{key}[{i}]", positive=False) for i, v in enumerate(x))

        tasks = ("posture", "com", *robot.frames)

        def known_task(task, key):
            if task in FRAME_ROLES and task not in robot.frames:
                fail(
                    f"'{key}' needs a '{task}' frame, and robot {robot.name} ({robot.source}) maps none (its frames: "
                    f"{', '.join(robot.frames)})"
                )

        def gain_table(d, key):
            for task in d:
                known_task(task, f"{key}.{task}")
            keys(d, set(tasks) | {"default"}, key)
            out = {}
            for task, g in d.items():
                if not isinstance(g, dict) or set(g) != {"kp", "kv"}:
                    fail(f"'{key}.{task}' must be {{kp: ..., kv: ...}}")
                out[task] = (number(g["kp"], f"{key}.{task}.kp"), number(g["kv"], f"{key}.{task}.kv", positive=False))
            return out

        keys(raw, SCENARIO_KEYS, "", required=("name", "gains", "phases"))
        gains = gain_table(raw["gains"], "gains")
        if "default" not in gains:
            fail("missing key 'gains.default'")
        gain_sets = {}
        for set_name, table in (raw.get("gain_sets") or {}).items():
            gain_sets[str(set_name)] = gain_table(table, f"gain_sets.{set_name}")
        default_set = raw.get("default_gain_set")
        if default_set is not None and default_set not in gain_sets:
            fail(f"'default_gain_set' {default_set!r} is not one of gain_sets {sorted(gain_sets)}")
        weights = raw.get("weights") or {}
        for task in weights if isinstance(weights, dict) else ():
            known_task(task, f"weights.{task}")
        keys(weights, set(tasks), "weights")
        weights = {t: number(w, f"weights.{t}") for t, w in weights.items()}

        if not isinstance(raw["phases"], list) or not raw["phases"]:
            fail("'phases' must be a non-empty list")
        phases = []
        for i, ph in enumerate(raw["phases"]):
            pre = f"phases[{i}]"
            keys(ph, PHASE_KEYS, pre, required=("name", "duration"))
            duration = number(ph["duration"], f"{pre}.duration")
            move = number(ph["move_duration"], f"{pre}.move_duration") if "move_duration" in ph else None
            if move is not None and move > duration:
                fail(f"'{pre}.move_duration' {move:g} s is longer than the phase ({duration:g} s)")
            targets = []
            for task, spec in (ph.get("targets") or {}).items():
                tpre = f"{pre}.targets.{task}"
                known_task(task, tpre)
                if task not in tasks:
                    fail(f"unknown task '{tpre}' (tasks: {', '.join(tasks)})")
                keys(spec, TARGET_KEYS, tpre)
                targets.append(cls._target(task, spec, tpre, robot, fail, number, vector))
            releases = []
            for sole, action in (ph.get("contacts") or {}).items():
                if sole not in robot.soles:
                    fail(f"unknown sole '{pre}.contacts.{sole}' (soles: {', '.join(robot.soles)})")
                if action != "release":
                    fail(f"'{pre}.contacts.{sole}': the only action is 'release' (touch-down is automatic)")
                releases.append(sole)
            phases.append(Phase(str(ph["name"]), duration, tuple(targets), tuple(releases), move))
        return cls(
            name=str(raw["name"]),
            description=str(raw.get("description", "")),
            gains=gains,
            gain_sets=gain_sets,
            default_gain_set=default_set,
            weights=weights,
            phases=tuple(phases),
            source=source,
        )

    @staticmethod
    def _target(task, spec, pre, robot, fail, number, vector) -> Target:
        interp = spec.get("interpolation", "lspb")
        if interp not in ("lspb", "step"):
            fail(f"'{pre}.interpolation' must be lspb or step (got {interp!r})")
        duration = number(spec["duration"], f"{pre}.duration") if "duration" in spec else None
        allowed = {"posture": {"keyframe"}, "com": {"position", "offset", "over_sole"}}.get(
            task, {"position", "offset", "rpy_deg"}
        )
        given = set(spec) - {"interpolation", "duration"}
        wrong = sorted(given - allowed)
        if wrong:
            fail(f"'{pre}.{wrong[0]}' does not apply to task {task} (use {', '.join(sorted(allowed))})")
        if not given:
            fail(f"'{pre}' gives no target (use {', '.join(sorted(allowed))})")
        if len(given & {"position", "offset", "over_sole"}) > 1:
            fail(f"'{pre}': give only one of position, offset, over_sole")
        if task == "posture":
            if interp != "lspb":
                fail(f"'{pre}.interpolation': posture targets are lspb only")
            keyframe_posture(robot, spec["keyframe"], where=f"{pre}.keyframe")
        if "over_sole" in spec and spec["over_sole"] not in robot.soles:
            fail(f"'{pre}.over_sole' {spec['over_sole']!r} is not a sole ({', '.join(robot.soles)})")
        return Target(
            task=task,
            position=vector(spec["position"], f"{pre}.position") if "position" in spec else None,
            offset=vector(spec["offset"], f"{pre}.offset") if "offset" in spec else None,
            over_sole=spec.get("over_sole"),
            rpy_deg=vector(spec["rpy_deg"], f"{pre}.rpy_deg") if "rpy_deg" in spec else None,
            keyframe=spec.get("keyframe"),
            interpolation=interp,
            duration=duration,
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
