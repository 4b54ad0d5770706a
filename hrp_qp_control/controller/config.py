"""Controller configuration: the `controller: ros__parameters:` YAML, checked at start-up.

Every problem raises ConfigError naming the dotted key (as ROS would name the parameter),
e.g. "tasks.com.mask: needs 3 numbers, got 2".
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from hrp_qp_control.runtime.resources import config_file
from hrp_qp_control.params.controller import (
    CONTROLLER_PARAMS,
    FRAME_TASKS,
    REQUIRED_TASK_FIELDS,
    TASK_DIMS,
    TASK_FIELDS,
    default,
)
from hrp_qp_control.params.errors import ConfigError, load_yaml
from .integral import IntegralSettings
from .qp.solver import QPSettings

__all__ = ["TASK_DIMS", "ContactConfig", "ControllerConfig", "LimitConfig", "TaskConfig"]


@dataclass
class TaskConfig:
    name: str
    type: str
    weight: float
    kp: float
    kv: float
    frame: str | None = None  # a key of the robot description's `frames:`, or an MJCF body/site name
    mask: list[float] | None = None
    active: bool = True
    sole: str | None = None  # this pose task replaces that sole's contact while it is released


@dataclass
class ContactConfig:
    soles: list[str] = field(default_factory=lambda: default("contacts.soles"))
    model: str = default("contacts.model")  # controller_params.CONTACT_MODELS
    friction_coefficient: float = default("contacts.friction_coefficient")
    release_duration: float = default("contacts.release_duration")
    kp: list[float] = field(default_factory=lambda: default("contacts.kp"))
    kv: list[float] = field(default_factory=lambda: default("contacts.kv"))


@dataclass
class LimitConfig:
    """The `constraints.*` parameters."""

    torque_limit_fraction: float = default("constraints.torque_limit_fraction")
    position_horizon: float = default("constraints.position_horizon")
    velocity_horizon: float = default("constraints.velocity_horizon")
    velocity_limit: float = default("constraints.velocity_limit")
    position_margin: float = default("constraints.position_margin")


# ControllerConfig's parts and the parameter group each reads (each field: `<group>.<field>`; QPSettings
# likewise from qp.*, qp.regularization being ControllerConfig's own).
_GROUPS = {"contacts": ContactConfig, "constraints": LimitConfig}
_INTEGRAL = {  # IntegralSettings field -> parameter
    "mode": "integral.mode",
    "lambda_passivity": "integral.passivity.lambda",
    "lambda_decoupled": "integral.decoupled.lambda",
    "gain": "integral.gain",
    "aware_passivity": "integral.passivity.aware",
    "aware_decoupled": "integral.decoupled.aware",
    "windup_fraction": "integral.windup_fraction",
    "reset_on_contact_change": "integral.reset_on_contact_change",
}


@dataclass
class ControllerConfig:
    """The parameters of CONTROLLER_PARAMS (params/controller.py), checked, and the tasks."""

    robot: str
    period: float
    regularization: float  # qp.regularization
    qp: QPSettings
    integral: IntegralSettings
    contacts: ContactConfig
    limits: LimitConfig  # constraints.*
    tasks: dict[str, TaskConfig]
    source: str = ""
    failure_hold_ticks: int = default("failure_hold_ticks")

    @classmethod
    def load(cls, path: str | Path = "controller.yaml") -> "ControllerConfig":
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
        parts = {
            group: kind(**{name.split(".", 1)[1]: value for name, value in v.items() if name.startswith(group + ".")})
            for group, kind in _GROUPS.items()
        }
        qp = QPSettings(**{f: v[f"qp.{f}"] for f in QPSettings.__dataclass_fields__})
        return cls(
            robot=v["robot"],
            period=v["period"],
            regularization=v["qp.regularization"],
            qp=qp,
            integral=IntegralSettings(**{f: v[name] for f, name in _INTEGRAL.items()}),
            contacts=parts["contacts"],
            limits=parts["constraints"],
            tasks={name: _task_config(name, traw, source) for name, traw in tasks_raw.items()},
            source=source,
            failure_hold_ticks=v["failure_hold_ticks"],
        )

    # -- building in code: the same checks as the params file's entries -----------------------------
    @classmethod
    def defaults(cls) -> "ControllerConfig":
        """The default settings with no task and no contact (add them with add_task, add_contact)."""
        cfg = cls.from_dict({})
        cfg.contacts.soles = []
        return cfg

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
    ) -> TaskConfig:
        """A new task, checked as the params file's `tasks.<name>` (ConfigError naming the key).

        type: posture | com | position | orientation | pose; frame: for position, orientation and
        pose tasks; mask: per-dof weights (3 numbers, 6 for pose; default all ones); sole: a pose
        task that replaces that sole's contact while the sole is released."""
        if name in self.tasks:
            raise ConfigError(f"{_where(self.source)}tasks.{name}: exists (remove_task first)")
        raw: dict = {"type": type, "weight": weight, "kp": kp, "kv": kv, "active": active}
        for key, value in (("frame", frame), ("mask", mask), ("sole", sole)):
            if value is not None:
                raw[key] = list(value) if key == "mask" else value
        self.tasks[name] = task = _task_config(name, raw, self.source)
        return task

    def remove_task(self, name: str) -> TaskConfig:
        if name not in self.tasks:
            raise KeyError(f"unknown task '{name}' (tasks: {sorted(self.tasks)})")
        return self.tasks.pop(name)

    def add_contact(self, sole: str) -> None:
        """A sole (a name of the robot description's `soles:`) in contact from the start."""
        if sole not in self.contacts.soles:
            self.contacts.soles.append(sole)

    def remove_contact(self, sole: str) -> None:
        if sole not in self.contacts.soles:
            raise KeyError(f"'{sole}' is not a contact (contacts: {self.contacts.soles})")
        self.contacts.soles.remove(sole)


_TASK_FIELDS = {p.name: p for p in TASK_FIELDS}


def _task_config(name: str, raw, source: str) -> TaskConfig:
    """One `tasks.<name>` entry, its fields checked against TASK_FIELDS."""
    where = f"{_where(source)}tasks.{name}."
    if not isinstance(raw, dict):
        raise ConfigError(f"{where.removesuffix('.')}: must be a mapping")
    missing = [f for f in REQUIRED_TASK_FIELDS if f not in raw]
    if missing:
        raise ConfigError(f"{where}{missing[0]}: missing")
    ttype = _TASK_FIELDS["type"].check(raw["type"], where)
    known = [*REQUIRED_TASK_FIELDS, "active", "sole"]
    known += ["frame"] if ttype in FRAME_TASKS else []
    known += ["mask"] if ttype in TASK_DIMS else []
    unknown = sorted(set(raw) - set(known))
    if unknown:
        raise ConfigError(f"{where}{unknown[0]}: unknown key (known: {sorted(known)})")
    v = {f: _TASK_FIELDS[f].check(raw[f], where) for f in known if f in raw}
    if ttype in FRAME_TASKS and not v.get("frame"):
        raise ConfigError(f"{where}frame: {'missing' if 'frame' not in raw else f'required for a {ttype} task'}")
    mask = v.get("mask")
    if mask is not None and len(mask) != TASK_DIMS[ttype]:
        raise ConfigError(f"{where}mask: needs a list of {TASK_DIMS[ttype]} numbers, got {raw['mask']!r}")
    if v.get("sole") and ttype != "pose":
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
    )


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
