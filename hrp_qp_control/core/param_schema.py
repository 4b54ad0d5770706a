"""One definition per parameter: dotted name, type (its default's), default, bounds, description.

A node's `Schema` gives its defaults, the check of given values (ConfigError naming the dotted key,
as ROS names the parameter), the lines of `--help`, and its commented params file
(`params_file()`): config/<node>.yaml is that text, a test fails when they differ, and
`python -m hrp_qp_control.core.param_schema` rewrites the files from the definitions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import yaml

Value = bool | int | float | str


@dataclass(frozen=True)
class Param:
    name: str  # dotted, e.g. "support.com_margin"
    default: Value
    description: str
    unit: str = ""
    positive: bool = False  # > 0
    low: float | None = None  # >= low
    choices: tuple = ()
    in_file: bool = True  # False: a node parameter given on the command line only

    def bounds(self) -> str:
        if self.choices:
            return " | ".join(str(c) for c in self.choices)
        if self.positive:
            return "> 0"
        return "" if self.low is None else f">= {self.low:g}"

    def check(self, value, where: str = "") -> Value:
        """`value` as this parameter's type; ConfigError naming the key if it is not one."""
        kind = type(self.default)
        fail = lambda msg: _error(f"{where}{self.name}: {msg}")
        if kind is bool:
            if not isinstance(value, bool):
                raise fail(f"must be true or false, got {value!r}")
        elif kind in (int, float):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or (kind is int and value != int(value)):
                raise fail(f"must be {'an integer' if kind is int else 'a number'}, got {value!r}")
            value = kind(value)
            if not math.isfinite(value):
                raise fail(f"must be finite, got {value}")
            if self.positive and not value > 0:
                raise fail(f"must be > 0, got {value}")
            if self.low is not None and value < self.low:
                raise fail(f"must be >= {self.low:g}, got {value}")
        elif not isinstance(value, str):
            raise fail(f"must be a string, got {value!r}")
        if self.choices and value not in self.choices:
            raise fail(f"must be one of {list(self.choices)}, got {value!r}")
        return value

    def help(self) -> str:
        extra = ", ".join(x for x in (self.unit, self.bounds()) if x)
        return self.description + (f" [{extra}]" if extra else "")


@dataclass(frozen=True)
class Schema:
    node: str  # the params file's top-level key
    header: str  # comment lines at the top of the params file (without "# ")
    params: tuple[Param, ...]
    _by_name: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "_by_name", {p.name: p for p in self.params})

    def __getitem__(self, name: str) -> Param:
        return self._by_name[name]

    def defaults(self, in_file: bool | None = None) -> dict[str, Value]:
        return {p.name: p.default for p in self.params if in_file is None or p.in_file == in_file}

    def read(self, values: dict, where: str = "") -> dict[str, Value]:
        """Every parameter's value, checked: `values` (flat dotted names) over the defaults."""
        unknown = sorted(set(values) - set(self._by_name))
        if unknown:
            raise _error(f"{where}{unknown[0]}: unknown parameter (known: {sorted(self._by_name)})")
        return {p.name: p.check(values[p.name], where) if p.name in values else p.default for p in self.params}

    def params_file(self) -> str:
        """The commented ROS 2 params file of the parameters in it (nested, in definition order)."""
        lines = [f"# {line}" if line else "#" for line in self.header.splitlines()]
        lines += [f"{self.node}:", "  ros__parameters:"]
        opened: list[str] = []
        for p in self.params:
            if not p.in_file:
                continue
            *parents, leaf = p.name.split(".")
            common = 0
            while common < min(len(opened), len(parents)) and opened[common] == parents[common]:
                common += 1
            opened = opened[:common]
            for part in parents[common:]:
                lines.append("    " + "  " * len(opened) + f"{part}:")
                opened.append(part)
            entry = "    " + "  " * len(opened) + f"{leaf}: {_scalar(p.default)}"
            lines.append(f"{entry:<40} # {p.help()}")
        return "\n".join(lines) + "\n"


def _error(message: str) -> Exception:
    from .robot import ConfigError  # here: robot.py loads MuJoCo, a node's --help needs none

    return ConfigError(message)


def _scalar(value: Value) -> str:
    if isinstance(value, float):
        text = repr(value)
        mantissa, _, exponent = text.partition("e")
        if exponent and "." not in mantissa:  # YAML 1.1 (PyYAML) reads 1e-07 as a string
            text = f"{mantissa}.0e{exponent}"
        return text
    return yaml.safe_dump(value, default_flow_style=True).removesuffix("\n...\n").strip()


def schemas() -> dict[str, Schema]:
    """params file name -> the schema it is generated from."""
    from .task_manager_params import TASK_MANAGER_PARAMS

    return {"task_manager.yaml": TASK_MANAGER_PARAMS}


def main() -> int:
    """Rewrite the source tree's config/*.yaml from the definitions."""
    from pathlib import Path

    for file_name, schema in schemas().items():
        path = Path(__file__).resolve().parents[2] / "config" / file_name
        path.write_text(schema.params_file())
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
