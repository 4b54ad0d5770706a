"""One definition per parameter: dotted name, type (its default's), default, bounds, description.

A node's `Schema` gives its defaults, the check of given values (ConfigError naming the dotted key,
as ROS names the parameter), the lines of `--help`, and its commented params file
(`params_file()`): config/<node>.yaml is that text, a test fails when they differ, and
`python -m hrp_qp_control.params.files` rewrites the files from the definitions.

Types are a default's: bool, int, float, str, or a tuple of numbers or of strings (a ROS array
parameter: a list in the file, of `length` entries when given, each within the bounds). What a
flat schema cannot express (the controller's named tasks) goes in `sections`: nested mappings
written into the params file after the parameters, checked by their owner.

Rules between parameters are the schema's too (`checks`, after each value's own check), and a key
renamed in a release is named with its new name (`renamed`). The files that are not parameters (a
robot file, a scenario) are read by the same checks: each of their mappings is a `Record` of Params,
and a problem is the same one line, `<where><dotted key>: <problem>`. The dataclasses that carry a group
of parameters into the code take their defaults from here (`fill`, `build`): a field is declared
(name and type, for the reader and the type checker) with `= FROM_SCHEMA`, and the schema gives it
its default, checks its type and that no parameter of the group lacks its field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, TypeVar

import numpy as np
import yaml

Value = bool | int | float | str | tuple
FROM_SCHEMA: Any = object()  # a dataclass field's default, filled in by Schema.fill
T = TypeVar("T")
_FIELDS: dict[type, dict[str, str]] = {}  # a filled class -> its field -> parameter names


@dataclass(frozen=True)
class Param:
    """One parameter (or a task type's field): its dotted name, default (its type), description,
    unit and bounds; `check(value)` returns the value or raises ConfigError naming the key."""

    name: str  # dotted, e.g. "support.com_margin"
    default: Value
    description: str
    unit: str = ""
    positive: bool = False  # > 0
    low: float | None = None  # >= low
    below: float | None = None  # < below
    high: float | None = None  # <= high
    choices: tuple = ()
    length: int | None = None  # a tuple's entries
    in_file: bool = True  # False: a node parameter given on the command line only

    def bounds(self) -> str:
        """The value's bounds or choices, as --help writes them."""
        if self.choices:
            return " | ".join(str(c) for c in self.choices)
        parts = ["> 0"] if self.positive else [] if self.low is None else [f">= {self.low:g}"]
        parts += [] if self.below is None else [f"< {self.below:g}"]
        parts += [] if self.high is None else [f"<= {self.high:g}"]
        if isinstance(self.default, tuple):
            what = "names" if self.default and isinstance(self.default[0], str) else "numbers"
            parts = [f"{self.length or 'a list of'} {what}" + (f" {', '.join(parts)}" if parts else "")]
        return ", ".join(parts)

    @property
    def value(self) -> Any:
        """The default as a value read from a file (a tuple as a list)."""
        return list(self.default) if isinstance(self.default, tuple) else self.default

    def check(self, value, where: str = "") -> Any:
        """`value` as this parameter's type; ConfigError naming the key if it is not one."""
        kind = type(self.default)
        fail = lambda msg: _error(f"{where}{self.name}: {msg}")
        if kind is tuple:
            return self._check_list(value, fail)
        if kind is bool:
            if not isinstance(value, bool):
                raise fail(f"must be true or false, got {value!r}")
        elif kind in (int, float):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or (kind is int and value != int(value)):
                raise fail(f"must be {'an integer' if kind is int else 'a number'}, got {value!r}")
            value = self._check_number(kind(value), fail)
        elif not isinstance(value, str):
            raise fail(f"must be a string, got {value!r}")
        if self.choices and value not in self.choices:
            raise fail(f"must be one of {list(self.choices)}, got {value!r}")
        return value

    def _check_number(self, value, fail):
        if not math.isfinite(value):
            raise fail(f"must be finite, got {value}")
        if self.positive and not value > 0:
            raise fail(f"must be > 0, got {value}")
        if self.low is not None and value < self.low:
            raise fail(f"must be >= {self.low:g}, got {value}")
        if self.below is not None and not value < self.below:
            raise fail(f"must be < {self.below:g}, got {value}")
        if self.high is not None and value > self.high:
            raise fail(f"must be <= {self.high:g}, got {value}")
        return value

    def _check_list(self, value, fail) -> list:
        names = isinstance(self.default, tuple) and bool(self.default) and isinstance(self.default[0], str)
        n = self.length
        if names:
            ok = isinstance(value, (list, tuple)) and all(isinstance(x, str) for x in value)
        else:
            ok = isinstance(value, (list, tuple)) and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in value
            )
        if not ok or (n is not None and len(value) != n):
            raise fail(f"needs a list of {f'{n} ' if n else ''}{'names' if names else 'numbers'}, got {value!r}")
        if names:
            return list(value)
        out = [float(x) for x in value]
        for x in out:
            self._check_number(x, lambda msg: fail(f"entries {msg}"))
        return out

    def help(self) -> str:
        """The description with unit and bounds: --help's line."""
        extra = ", ".join(x for x in (self.unit, self.bounds()) if x)
        return self.description + (f" [{extra}]" if extra else "")


@dataclass(frozen=True)
class Check:
    """A rule between parameters: `holds(values)` over the checked values, else a ConfigError naming
    `name` with `explain(values)`."""

    name: str
    holds: Callable[[dict], bool]
    explain: Callable[[dict], str]


@dataclass(frozen=True)
class Schema:
    node: str  # the params file's top-level key
    header: str  # comment lines at the top of the params file (without "# ")
    params: tuple[Param, ...]
    notes: dict = field(default_factory=dict)  # dotted group name -> comment on its line in the file
    sections: dict = field(default_factory=dict)  # name -> nested mapping written after the parameters
    checks: tuple[Check, ...] = ()
    renamed: dict = field(default_factory=dict)  # an old name -> the parameter's name since it changed
    _by_name: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "_by_name", {p.name: p for p in self.params})

    def __getitem__(self, name: str) -> Param:
        return self._by_name[name]

    def defaults(self, in_file: bool | None = None) -> dict[str, Any]:
        return {p.name: p.value for p in self.params if in_file is None or p.in_file == in_file}

    def file_values(self) -> dict:
        """The params file's values, flat: the parameters in it, then the sections' entries."""
        return {**self.defaults(in_file=True), **flatten(self.sections)}

    def read(self, values: dict, where: str = "") -> dict[str, Any]:
        """Every parameter's value, checked: `values` (nested, or flat with dotted names as ROS
        gives them) over the defaults."""
        values = flatten(values)
        unknown = sorted(set(values) - set(self._by_name))
        if unknown:
            old = next((k for k in unknown if k in self.renamed), None)
            if old is not None:
                raise _error(f"{where}{old}: renamed {self.renamed[old]}")
            raise _error(f"{where}{unknown[0]}: unknown parameter (known: {sorted(self._by_name)})")
        out = {p.name: p.check(values[p.name], where) if p.name in values else p.value for p in self.params}
        for c in self.checks:
            if not c.holds(out):
                raise _error(f"{where}{c.name}: {c.explain(out)}")
        return out

    def fill(self, prefix: str = "", names: dict | None = None, exclude=(), complete: bool = True):
        """A class decorator, under @dataclass: each field `= FROM_SCHEMA` gets the default of the
        parameter `prefix + field` (`names`: field -> parameter otherwise), its annotation must be the
        parameter's type, and with `complete` every parameter under `prefix` (but those of `exclude`,
        names or groups ending in ".") must be a field. TypeError at import if not."""

        def decorate(cls: type[T]) -> type[T]:
            fields_ = {
                f: (names or {}).get(f, prefix + f)
                for f in cls.__dict__.get("__annotations__", {})
                if cls.__dict__.get(f) is FROM_SCHEMA
            }
            for f, name in fields_.items():
                if name not in self._by_name:
                    raise TypeError(f"{cls.__name__}.{f}: no parameter {name!r} in the {self.node} schema")
                p = self._by_name[name]
                kind = "list" if isinstance(p.default, tuple) else type(p.default).__name__
                ann = cls.__annotations__[f]
                ann = ann.__name__ if isinstance(ann, type) else str(ann)  # a string under postponed annotations
                if not ann.startswith(kind):
                    raise TypeError(f"{cls.__name__}.{f}: {name} is a {kind}, not {ann}")
                setattr(cls, f, _default(p))
            if complete:
                skipped = lambda n: any(n == e or (e.endswith(".") and n.startswith(e)) for e in exclude)
                wanted = {p.name for p in self.params if p.name.startswith(prefix) and not skipped(p.name)}
                missing = sorted(wanted - set(fields_.values()))
                if missing:
                    raise TypeError(f"{cls.__name__}: no field for the parameter(s) {missing}")
            _FIELDS[cls] = fields_
            return cls

        return decorate

    def params_file(self) -> str:
        """The commented ROS 2 params file of the parameters in it (nested, in definition order)."""
        lines = [f"# {line}" if line else "#" for line in self.header.splitlines()]
        lines += [f"{self.node}:", "  ros__parameters:"]
        opened: list[str] = []
        entries = [(p.name, p.default, p.help()) for p in self.params if p.in_file]
        entries += [(name, value, self.notes.get(name, "")) for name, value in flatten(self.sections).items()]
        for name, default, comment in entries:
            *parents, leaf = name.split(".")
            common = 0
            while common < min(len(opened), len(parents)) and opened[common] == parents[common]:
                common += 1
            opened = opened[:common]
            for part in parents[common:]:
                group = "    " + "  " * len(opened) + f"{part}:"
                opened.append(part)
                note = self.notes.get(".".join(opened))
                lines.append(f"{group:<40} # {note}" if note else group)
            entry = "    " + "  " * len(opened) + f"{leaf}: {_scalar(default)}"
            lines.append(f"{entry:<40} # {comment}" if comment else entry)
        return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class Record:
    """The keys of one mapping of a config file (a robot file, one of its soles, a scenario, a phase):
    scalar and list keys are Params (type, default, bounds, description, as a node's parameters);
    `mappings` and `lists` name the keys holding a nested mapping or list (read by their owner, an
    empty value being an empty one), `anything` keys whose value their owner checks; `required` keys
    must be given."""

    params: tuple[Param, ...] = ()
    mappings: tuple[str, ...] = ()
    lists: tuple[str, ...] = ()
    anything: tuple[str, ...] = ()
    required: tuple[str, ...] = ()

    def keys(self) -> list[str]:
        return [p.name for p in self.params] + [*self.mappings, *self.lists, *self.anything]

    def __getitem__(self, name: str) -> Param:
        return next(p for p in self.params if p.name == name)

    def read(self, raw, where: str, known=None, defaults: bool = False) -> dict:
        """The keys `raw` gives, checked (and with `defaults`, the Params' defaults for the others);
        `known` narrows the keys allowed. `where` prefixes every message and ends with the mapping's own
        dotted key ("robot file F: soles.left."); ConfigError "<where><key>: <problem>"."""
        if not isinstance(raw, dict):
            raise _error(f"{where.rstrip('. ')}: must be a mapping, got {_brief(raw)}")
        allowed = self.keys() if known is None else list(known)
        missing = [k for k in self.required if k not in raw]
        if missing:
            raise _error(f"{where}{missing[0]}: missing")
        unknown = sorted(str(k) for k in raw if k not in allowed)
        if unknown:
            raise _error(f"{where}{unknown[0]}: unknown key (known: {sorted(allowed)})")
        params = {p.name: p for p in self.params}
        out = {p.name: p.value for p in self.params if p.name in allowed} if defaults else {}
        for key, value in raw.items():
            if key in params:
                out[key] = params[key].check(value, where)
            elif key in self.mappings or key in self.lists:
                kind = dict if key in self.mappings else list
                value = kind() if value is None else value
                if not isinstance(value, kind):
                    raise _error(
                        f"{where}{key}: must be a {'mapping' if kind is dict else 'list'}, got {_brief(value)}"
                    )
                out[key] = value
            else:
                out[key] = value
        return out


def _default(p: Param):
    """A field's default: the parameter's, a fresh list for each instance when a list."""
    default = p.default
    if isinstance(default, tuple):
        return field(default_factory=lambda: list(default))
    return default


def _brief(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def build(cls: type[T], values: dict, **others) -> T:
    """An instance of a class of `Schema.fill` from checked values (`Schema.read`), `others` besides."""
    return cls(**{f: values[name] for f, name in _FIELDS[cls].items()}, **others)


def flatten(values: dict, prefix: str = "") -> dict:
    """Nested mappings to dotted names; an empty mapping stays a name (so an unknown one is named)."""
    out: dict = {}
    for key, value in values.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and value:
            out.update(flatten(value, f"{name}."))
        else:
            out[name] = value
    return out


def _error(message: str) -> Exception:
    from .errors import ConfigError  # light: a node's --help loads no MuJoCo

    return ConfigError(message)


def _scalar(value) -> str:
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_scalar(x) for x in value) + "]"
    if isinstance(value, float):
        if value and not 1e-4 <= abs(value) < 1e5:  # 1.0e+7, not 10000000.0; with the dot YAML 1.1 needs
            return np.format_float_scientific(value, unique=True, trim="0", exp_digits=1)
        return repr(value)
    return yaml.safe_dump(value, default_flow_style=True).removesuffix("\n...\n").strip()
