"""Controller configuration: the `controller: ros__parameters:` YAML, checked at start-up.

Every problem raises ConfigError naming the dotted key (as ROS would name the parameter),
e.g. "tasks.com.mask: needs 3 numbers, got 2". Tasks and constraints of one's own (objects of
`Task` and `Constraint` subclasses) are added in code with the same checks (`add_task`,
`add_constraint`); a task type registered by name (`register_task_type`) is read from the file too.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, overload

from hrp_qp_control.estimation.kinematic_inertial import EstimatorSettings
from hrp_qp_control.runtime.resources import config_file
from hrp_qp_control.params.controller import (
    CONTROLLER_PARAMS,
    REQUIRED_TASK_FIELDS,
    TASK_DIMS,
    TASK_FIELDS,
)
from hrp_qp_control.params.errors import ConfigError, load_yaml
from hrp_qp_control.params.schema import FROM_SCHEMA, build
from .constraints import Constraint
from .integral import IntegralSettings
from .qp.solver import QPSettings
from .tasks import TASK_TYPES, Task

__all__ = ["TASK_DIMS", "ContactConfig", "ControllerConfig", "LimitConfig", "TaskConfig", "task_from_config"]


@dataclass
class TaskConfig:
    """One `tasks.<name>` entry of the params file, checked (the fields of TASK_FIELDS).

    Attributes:
        name: the task's name.
        type: a name of TASK_TYPES (posture | com | position | orientation | pose, or registered).
        weight: its weight in the cost (22), times the mask.
        kp: stiffness of its PD objective (eqs. 24-26).
        kv: damping of its PD objective.
        frame: a key of the robot description's `frames:`, or an MJCF body/site name.
        mask: per-row weights (default all ones).
        active: in the cost from the start.
        sole: this pose task replaces that sole's contact while it is released.
        options: a registered type's own fields (its class's `options`), checked.
    """

    name: str
    type: str
    weight: float
    kp: float
    kv: float
    frame: str | None = None
    mask: list[float] | None = None
    active: bool = True
    sole: str | None = None
    options: dict[str, Any] = field(default_factory=dict)


@dataclass
@CONTROLLER_PARAMS.fill("contacts.")
class ContactConfig:
    """The `contacts.*` parameters: the soles in contact at start and their model (eqs. 21, 29, 34)."""

    soles: list[str] = FROM_SCHEMA
    model: str = FROM_SCHEMA  # params/controller.py CONTACT_MODELS
    friction_coefficient: float = FROM_SCHEMA
    release_duration: float = FROM_SCHEMA
    kp: list[float] = FROM_SCHEMA
    kv: list[float] = FROM_SCHEMA


@dataclass
@CONTROLLER_PARAMS.fill("constraints.")
class LimitConfig:
    """The `constraints.*` parameters."""

    torque_limit_fraction: float = FROM_SCHEMA
    position_horizon: float = FROM_SCHEMA
    velocity_horizon: float = FROM_SCHEMA
    velocity_limit: float = FROM_SCHEMA
    position_margin: float = FROM_SCHEMA


@dataclass
@CONTROLLER_PARAMS.fill(
    names={"period": "control_period", "regularization": "qp.regularization"},
    exclude=("qp.", "integral.", "contacts.", "constraints.", "estimator."),
)
class ControllerConfig:
    """The parameters of CONTROLLER_PARAMS (params/controller.py), checked, and the tasks.

    Attributes:
        robot: the robot parameter (a packaged robot or a robot file).
        period: the controller tick T (s; the control_period parameter).
        regularization: gamma of eq. (22) (qp.regularization).
        qp: the solver's settings (qp.*).
        integral: the integral term's settings (integral.*, eq. 30 and Remark 2).
        contacts: the soles in contact at start and their model (contacts.*).
        limits: torque, joint range and speed limits (the params file's constraints.*).
        tasks: name -> a params-file entry (TaskConfig) or a Task object added in code.
        extra_constraints: name -> a Constraint object added in code (`add_constraint`), beside
            the contacts and the limits.
        source: the file it was read from ("" when built in code).
        failure_hold_ticks: QP failures in a row answered with the previous feasible solution.
        state_source: the floating base the controller is fed: ground_truth | estimated (a state
            source, such as the closed loop or the controller node, reads it).
        estimator: the estimated base's gains (estimator.*, estimation/kinematic_inertial.py).
    """

    robot: str = FROM_SCHEMA
    period: float = FROM_SCHEMA  # control_period
    regularization: float = FROM_SCHEMA  # qp.regularization
    failure_hold_ticks: int = FROM_SCHEMA
    state_source: str = FROM_SCHEMA
    qp: QPSettings = field(default_factory=QPSettings)
    integral: IntegralSettings = field(default_factory=IntegralSettings)
    contacts: ContactConfig = field(default_factory=ContactConfig)
    limits: LimitConfig = field(default_factory=LimitConfig)  # constraints.*
    estimator: EstimatorSettings = field(default_factory=EstimatorSettings)
    tasks: dict[str, TaskConfig | Task] = field(default_factory=dict)
    source: str = ""
    extra_constraints: dict[str, Constraint] = field(default_factory=dict)

    @classmethod
    def load(cls, path: str | Path = "controller.yaml") -> "ControllerConfig":
        """Read a params file (`controller: ros__parameters: {...}`): a packaged one by name or a path.

        Raises:
            ConfigError: the file is missing, or a parameter is bad (naming its dotted key).
        """
        p = config_file(path)
        if not p.exists():
            raise ConfigError(f"controller config file not found: {path}")
        raw = load_yaml(p, "controller config")
        return cls.from_dict(raw, source=str(p))

    @classmethod
    def from_dict(cls, raw: dict, source: str = "") -> "ControllerConfig":
        """Accepts the params-file shape or the bare `ros__parameters` mapping, nested or with the
        flat dotted names ROS gives; a missing parameter takes its default."""
        if isinstance(raw, dict) and "controller" in raw:
            raw = _section(raw, "controller", "")
            raw = _section(raw, "ros__parameters", "controller.")
        raw = _nest(raw, source)
        tasks_raw = raw.pop("tasks", {})
        if not isinstance(tasks_raw, dict):
            raise ConfigError(f"{_where(source)}tasks: must be a mapping")
        v = CONTROLLER_PARAMS.read(raw, _where(source))
        return build(
            cls,
            v,
            qp=build(QPSettings, v),
            integral=build(IntegralSettings, v),
            contacts=build(ContactConfig, v),
            limits=build(LimitConfig, v),
            estimator=build(EstimatorSettings, v),
            tasks={name: _task_config(name, traw, source) for name, traw in tasks_raw.items()},
            source=source,
        )

    # -- building in code: the same checks as the params file's entries -----------------------------
    @classmethod
    def defaults(cls) -> "ControllerConfig":
        """The default settings with no task and no contact (add them with add_task, add_contact)."""
        cfg = cls.from_dict({})
        cfg.contacts.soles = []
        return cfg

    @overload
    def add_task(self, name: Task, /) -> Task: ...

    @overload
    def add_task(
        self,
        name: str,
        type: str,
        *,
        weight: float,
        kp: float,
        kv: float,
        frame: str | None = None,
        mask: list[float] | None = None,
        active: bool = True,
        sole: str | None = None,
        **options: Any,
    ) -> TaskConfig: ...

    def add_task(
        self,
        name,
        type=None,
        *,
        weight=None,
        kp=None,
        kv=None,
        frame=None,
        mask=None,
        active=True,
        sole=None,
        **options,
    ):
        """A new task: a params-file entry by its type's name, or a Task object of one's own.

        Either `add_task(name, type, weight=..., kp=..., kv=..., ...)`, checked as the params file's
        `tasks.<name>`, or `add_task(task)` with a `Task` object, whose name, weight, kp, kv, mask
        and activity get the same checks. The controller built from this config works on its own
        copy of the object (reach it as `WholeBodyController.tasks[name]`).

        Args:
            name: the task's name, or a Task object.
            type: posture | com | position | orientation | pose, or a registered type.
            weight: its weight in the cost (22), times the mask.
            kp: stiffness of its PD objective (eqs. 24-26).
            kv: damping of its PD objective.
            frame: for position, orientation and pose tasks.
            mask: per-row weights (3 numbers, 6 for pose; default all ones).
            active: in the cost from the start.
            sole: a pose task that replaces that sole's contact while the sole is released.
            **options: a registered type's own fields.

        Returns:
            the TaskConfig entry, or the Task object.

        Raises:
            ConfigError: naming `tasks.<name>.<field>`; nothing is added then.
        """
        if isinstance(name, Task):
            if type is not None or options:
                raise TypeError("add_task(task) takes the Task object alone")
            check_task(name, self.source)
            self._new_task_name(name.name)
            self.tasks[name.name] = name
            return name
        self._new_task_name(name)
        raw: dict = {"type": type, "weight": weight, "kp": kp, "kv": kv, "active": active, **options}
        for key, value in (("frame", frame), ("mask", mask), ("sole", sole)):
            if value is not None:
                raw[key] = list(value) if key == "mask" else value
        self.tasks[name] = task = _task_config(name, raw, self.source)
        return task

    def _new_task_name(self, name) -> None:
        if not isinstance(name, str) or not name:
            raise ConfigError(f"{_where(self.source)}tasks: a task's name must be a non-empty string, got {name!r}")
        if name in self.tasks:
            raise ConfigError(f"{_where(self.source)}tasks.{name}: exists (remove_task first)")

    def remove_task(self, name: str) -> TaskConfig | Task:
        """Take a task out of the config (the entry or object it held).

        Raises:
            KeyError: no task of that name.
        """
        if name not in self.tasks:
            raise KeyError(f"unknown task '{name}' (tasks: {sorted(self.tasks)})")
        return self.tasks.pop(name)

    def add_constraint(self, constraint: Constraint) -> Constraint:
        """A constraint of one's own (a `Constraint` object), beside the contacts and the limits.

        Its rows join the QP's (32)-(34) each tick (`Constraint`: the protocol); the controller
        built from this config works on its own copy (`WholeBodyController.constraints[name]`).

        Returns:
            the constraint.

        Raises:
            ConfigError: naming `extra_constraints.<name>` (not a Constraint, a name taken, sizes
                that are not non-negative integers); nothing is added then.
        """
        check_constraint(constraint, self.source)
        if constraint.name in self.extra_constraints:
            raise ConfigError(
                f"{_where(self.source)}extra_constraints.{constraint.name}: exists (remove_constraint first)"
            )
        self.extra_constraints[constraint.name] = constraint
        return constraint

    def remove_constraint(self, name: str) -> Constraint:
        """Take a constraint added in code out of the config.

        Raises:
            KeyError: no such constraint.
        """
        if name not in self.extra_constraints:
            raise KeyError(f"unknown constraint '{name}' (constraints: {sorted(self.extra_constraints)})")
        return self.extra_constraints.pop(name)

    def add_contact(self, sole: str) -> None:
        """A sole (a name of the robot description's `soles:`) in contact from the start (checked
        against the robot when the controller is built)."""
        if sole not in self.contacts.soles:
            self.contacts.soles.append(sole)

    def remove_contact(self, sole: str) -> None:
        """The sole released from the start.

        Raises:
            KeyError: the sole is not a contact of this config.
        """
        if sole not in self.contacts.soles:
            raise KeyError(f"'{sole}' is not a contact (contacts: {self.contacts.soles})")
        self.contacts.soles.remove(sole)


_TASK_FIELDS = {p.name: p for p in TASK_FIELDS}


def _task_config(name: str, raw, source: str) -> TaskConfig:
    """One `tasks.<name>` entry, its fields checked against TASK_FIELDS and its type's options."""
    where = f"{_where(source)}tasks.{name}."
    if not isinstance(raw, dict):
        raise ConfigError(f"{where.removesuffix('.')}: must be a mapping")
    missing = [f for f in REQUIRED_TASK_FIELDS if f not in raw]
    if missing:
        raise ConfigError(f"{where}{missing[0]}: missing")
    ttype = raw["type"]
    if not isinstance(ttype, str) or ttype not in TASK_TYPES:
        raise ConfigError(f"{where}type: must be one of {list(TASK_TYPES)}, got {ttype!r}")
    cls = TASK_TYPES[ttype]
    keys = [k for k in cls.config_keys if k != "mask" or cls.dim]
    own = {p.name: p for p in cls.options}
    known = [*REQUIRED_TASK_FIELDS, "active", "sole", *(k for k in keys if k != "sole"), *own]
    unknown = sorted(set(raw) - set(known))
    if unknown:
        raise ConfigError(f"{where}{unknown[0]}: unknown key (known: {sorted(known)})")
    v = {f: _TASK_FIELDS[f].check(raw[f], where) for f in known if f in raw and f not in own and f != "type"}
    options = {f: p.check(raw.get(f, p.value), where) for f, p in own.items()}
    if "frame" in keys and not v.get("frame"):
        raise ConfigError(f"{where}frame: {'missing' if 'frame' not in raw else f'required for a {ttype} task'}")
    mask = v.get("mask")
    if mask is not None and len(mask) != cls.dim:
        raise ConfigError(f"{where}mask: needs a list of {cls.dim} numbers, got {raw['mask']!r}")
    if v.get("sole") and "sole" not in keys:
        raise ConfigError(f"{where}sole: only a pose task can replace a contact")
    return TaskConfig(
        name=name,
        type=ttype,
        weight=v["weight"],
        kp=v["kp"],
        kv=v["kv"],
        frame=v.get("frame"),
        mask=mask,
        active=v.get("active", True),
        sole=v.get("sole") or None,
        options=options,
    )


def task_from_config(tc: TaskConfig) -> Task:
    """The Task of a params-file entry: its type's class (TASK_TYPES) built from the entry's fields."""
    cls = TASK_TYPES[tc.type]
    kw: dict[str, Any] = dict(weight=tc.weight, kp=tc.kp, kv=tc.kv, active=tc.active)
    for key in cls.config_keys:
        value = getattr(tc, key)
        if value is not None:
            kw[key] = value
    return cls(tc.name, **kw, **tc.options)


def check_task(task: Task, source: str = "") -> None:
    """A Task object's settings checked as a params-file entry's (ConfigError naming tasks.<name>.<field>)."""
    if not isinstance(task, Task):
        raise ConfigError(f"{_where(source)}tasks: {task!r} is not a Task (a subclass of hrp_qp_control.Task)")
    name = task.name
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{_where(source)}tasks: a task's name must be a non-empty string, got {name!r}")
    where = f"{_where(source)}tasks.{name}."
    for f in ("weight", "kp", "kv", "active"):
        _TASK_FIELDS[f].check(getattr(task, f), where)
    given = task._mask_given
    if given is not None:
        mask = _TASK_FIELDS["mask"].check(given.tolist(), where)
        if task.dim and len(mask) != task.dim:  # (a dimension setup decides is checked at the bind)
            raise ConfigError(f"{where}mask: needs a list of {task.dim} numbers, got {mask!r}")


def check_constraint(constraint: Constraint, source: str = "") -> None:
    """A Constraint object's name and sizes checked (ConfigError naming extra_constraints.<name>)."""
    if not isinstance(constraint, Constraint):
        raise ConfigError(
            f"{_where(source)}extra_constraints: {constraint!r} is not a Constraint "
            "(a subclass of hrp_qp_control.Constraint)"
        )
    name = constraint.name
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{_where(source)}extra_constraints: a constraint's name must be a non-empty string")
    for size in ("n_eq", "n_in", "n_vars"):
        n = getattr(constraint, size)
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise ConfigError(f"{_where(source)}extra_constraints.{name}.{size}: must be an integer >= 0, got {n!r}")


def _where(source: str) -> str:
    return f"controller config {source}: " if source else "controller config: "


def _nest(raw, source):
    """ROS hands parameters over flat with dotted names ("tasks.com.weight"): nest them."""
    if not isinstance(raw, dict):
        raise ConfigError(f"{_where(source)}the parameters must be a mapping")
    out: dict = {}
    for key, value in raw.items():
        *parents, leaf = str(key).split(".")
        node = out
        for i, p in enumerate(parents):
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(f"{_where(source)}{'.'.join(parents[: i + 1])}: clashes with '{key}'")
        if isinstance(value, dict):
            node.setdefault(leaf, {})
            if not isinstance(node[leaf], dict):
                raise ConfigError(f"{_where(source)}{key}: given both as a value and as a mapping")
            node[leaf].update(_nest(value, source))
        else:
            node[leaf] = value
    return out


def _section(raw, key, prefix):
    v = raw.get(key)
    if not isinstance(v, dict):
        raise ConfigError(f"controller config: '{prefix}{key}' must be a mapping")
    return v
