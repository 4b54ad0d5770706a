"""Controller configuration: the `controller: ros__parameters:` YAML, checked at start-up.

Every problem raises ConfigError naming the dotted key (as ROS would name the parameter),
e.g. "tasks.com.mask: needs 3 numbers, got 2".
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..resources import config_file
from .constraints import CONTACT_MODELS
from .integral import GAINS, MODES, IntegralSettings
from .qp import QPSettings
from .errors import ConfigError, load_yaml

TASK_DIMS = {"position": 3, "com": 3, "orientation": 3, "pose": 6}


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
    soles: list[str]
    model: str = "pyramid"  # constraints.CONTACT_MODELS
    friction_coefficient: float = 0.3
    release_duration: float = 0.2
    kp: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 100.0, 100.0, 0.0])
    kv: list[float] = field(default_factory=lambda: [200.0] * 6)


@dataclass
class LimitConfig:
    torque_limit_fraction: float = 0.99
    position_horizon: float = 0.05
    velocity_horizon: float = 0.005
    velocity_limit: float = 6.0
    position_margin: float = 0.0


@dataclass
class ControllerConfig:
    robot: str
    period: float
    regularization: float
    qp: QPSettings
    integral: IntegralSettings
    contacts: ContactConfig
    limits: LimitConfig
    tasks: dict[str, TaskConfig]
    source: str = ""

    @classmethod
    def load(cls, path: str | Path = "controller.yaml") -> "ControllerConfig":
        p = config_file(path)
        if not p.exists():
            raise ConfigError(f"controller config file not found: {path}")
        raw = load_yaml(p, "controller config")
        return cls.from_dict(raw, source=str(p))

    @classmethod
    def from_dict(cls, raw: dict, source: str = "") -> "ControllerConfig":
        """Accepts the params-file shape or the bare `ros__parameters` mapping."""
        if isinstance(raw, dict) and "controller" in raw:
            raw = _section(raw, "controller", "")
            raw = _section(raw, "ros__parameters", "controller.")
        raw = _nest(raw, source)
        r = _Reader(raw, source)
        integral_raw = r.section("integral")
        ir = _Reader(integral_raw, source, "integral.")
        pas = _Reader(ir.section("passivity"), source, "integral.passivity.")
        dec = _Reader(ir.section("decoupled"), source, "integral.decoupled.")
        integral = IntegralSettings(
            mode=ir.choice("mode", MODES, "passivity"),
            lambda_passivity=pas.number("lambda", 200.0, positive=True),
            lambda_decoupled=dec.number("lambda", 30.0, positive=True),
            gain=ir.choice("gain", GAINS, "mass"),
            aware_passivity=pas.boolean("aware", True),
            aware_decoupled=dec.boolean("aware", False),
            windup_fraction=ir.number("windup_fraction", 0.5, positive=True),
            reset_on_contact_change=ir.boolean("reset_on_contact_change", True),
        )
        for rr in (ir, pas, dec):
            rr.no_unknown()
        qr = _Reader(r.section("qp"), source, "qp.")
        regularization = qr.number("regularization", 1e-6, positive=True)
        qp = QPSettings(
            eps_abs=qr.number("eps_abs", 1e-6, positive=True),
            eps_rel=qr.number("eps_rel", 0.0),
            max_iter=int(qr.number("max_iter", QPSettings.max_iter, positive=True)),
            max_iter_in=int(qr.number("max_iter_in", QPSettings.max_iter_in, positive=True)),
            eps_primal_inf=qr.number("eps_primal_inf", QPSettings.eps_primal_inf, positive=True),
            max_task_acceleration=qr.number("max_task_acceleration", QPSettings.max_task_acceleration, positive=True),
        )
        qr.no_unknown()
        cr = _Reader(r.section("contacts"), source, "contacts.")
        contacts = ContactConfig(
            soles=cr.strings("soles", []),
            model=cr.choice("model", CONTACT_MODELS, "pyramid"),
            friction_coefficient=cr.number("friction_coefficient", 0.3, positive=True),
            release_duration=cr.number("release_duration", 0.2, positive=True),
            kp=cr.numbers("kp", 6, [0.0, 0.0, 0.0, 100.0, 100.0, 0.0]),
            kv=cr.numbers("kv", 6, [200.0] * 6),
        )
        cr.no_unknown()
        lr = _Reader(r.section("constraints"), source, "constraints.")
        limits = LimitConfig(
            torque_limit_fraction=lr.number("torque_limit_fraction", 0.99, positive=True),
            position_horizon=lr.number("position_horizon", 0.05, positive=True),
            velocity_horizon=lr.number("velocity_horizon", 0.005, positive=True),
            velocity_limit=lr.number("velocity_limit", 6.0, positive=True),
            position_margin=lr.number("position_margin", 0.0),
        )
        lr.no_unknown()
        if limits.torque_limit_fraction > 1.0:
            raise ConfigError(f"{_where(source)}constraints.torque_limit_fraction: must be <= 1")
        tasks = {name: _task_config(name, traw, source) for name, traw in r.section("tasks").items()}
        cfg = cls(
            robot=r.string("robot", "hrp5p_like"),
            period=r.number("period", 0.005, positive=True),
            regularization=regularization,
            qp=qp,
            integral=integral,
            contacts=contacts,
            limits=limits,
            tasks=tasks,
            source=source,
        )
        r.no_unknown()
        return cfg

    # -- building in code: the same checks as the params file's entries -----------------------------
    @classmethod
    def defaults(cls) -> "ControllerConfig":
        """The default settings with no task and no contact (add them with add_task, add_contact)."""
        return cls.from_dict({})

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


def _task_config(name: str, raw, source: str) -> TaskConfig:
    """One `tasks.<name>` entry."""
    tr = _Reader(raw, source, f"tasks.{name}.")
    ttype = tr.choice("type", ("posture", *TASK_DIMS), None)
    t = TaskConfig(
        name=name,
        type=ttype,
        weight=tr.number("weight", None, nonnegative=True),
        kp=tr.number("kp", None, nonnegative=True),
        kv=tr.number("kv", None, nonnegative=True),
        frame=tr.string("frame", None) if ttype in ("position", "orientation", "pose") else None,
        mask=tr.numbers("mask", TASK_DIMS[ttype], None) if ttype in TASK_DIMS else None,
        active=tr.boolean("active", True),
        sole=tr.string("sole", "") or None,
    )
    if ttype in ("position", "orientation", "pose") and not t.frame:
        raise ConfigError(f"{_where(source)}tasks.{name}.frame: required for a {ttype} task")
    if t.sole and ttype != "pose":
        raise ConfigError(f"{_where(source)}tasks.{name}.sole: only a pose task can replace a contact")
    tr.no_unknown()
    return t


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


class _Reader:
    """Typed access to one mapping, recording which keys were read so leftovers are reported."""

    def __init__(self, raw, source, prefix=""):
        if raw is None:
            raw = {}
        if not isinstance(raw, dict):
            raise ConfigError(f"{_where(source)}'{prefix.rstrip('.')}' must be a mapping")
        self.raw, self.source, self.prefix = raw, source, prefix
        self.seen: set[str] = set()

    def _fail(self, key, msg):
        raise ConfigError(f"{_where(self.source)}{self.prefix}{key}: {msg}")

    def _get(self, key, default):
        self.seen.add(key)
        if key not in self.raw:
            if default is None:
                self._fail(key, "missing")
            return default, False
        return self.raw[key], True

    def section(self, key):
        self.seen.add(key)
        v = self.raw.get(key, {})
        if not isinstance(v, dict):
            self._fail(key, "must be a mapping")
        return v

    def number(self, key, default, positive=False, nonnegative=False):
        v, given = self._get(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self._fail(key, f"must be a number, got {v!r}")
        if positive and not v > 0:
            self._fail(key, f"must be > 0, got {v}")
        if nonnegative and v < 0:
            self._fail(key, f"must be >= 0, got {v}")
        return float(v)

    def numbers(self, key, n, default):
        self.seen.add(key)
        if key not in self.raw:
            return default
        v = self.raw[key]
        if (
            not isinstance(v, list)
            or len(v) != n
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)
        ):
            self._fail(key, f"needs a list of {n} numbers, got {v!r}")
        if any(x < 0 for x in v):
            self._fail(key, "entries must be >= 0")
        return [float(x) for x in v]

    def boolean(self, key, default):
        v, _ = self._get(key, default)
        if not isinstance(v, bool):
            self._fail(key, f"must be true or false, got {v!r}")
        return v

    def string(self, key, default):
        v, _ = self._get(key, default)
        if not isinstance(v, str):
            self._fail(key, f"must be a string, got {v!r}")
        return v

    def strings(self, key, default):
        self.seen.add(key)
        v = self.raw.get(key, default)
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            self._fail(key, f"needs a list of names, got {v!r}")
        return list(v)

    def choice(self, key, options, default):
        v, _ = self._get(key, default)
        if v not in options:
            self._fail(key, f"must be one of {list(options)}, got {v!r}")
        return v

    def no_unknown(self):
        unknown = sorted(set(self.raw) - self.seen)
        if unknown:
            self._fail(unknown[0], f"unknown key (known: {sorted(self.seen)})")
