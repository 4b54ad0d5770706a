"""The `--ros-args` command line and YAML params files, read the way rcl reads them.

Supported: `--params-file FILE`, `-p name:=value`, `-r __ns:=/ns`, `-r __node:=name`,
`-r from:=to` (topic remapping), `--log-level LEVEL`; `--` or a new `--ros-args` ends/starts a
block. Parameter values are YAML scalars or lists; nested YAML dicts become dotted names
(`integral: {mode: x}` -> `integral.mode`). Params file keys are node names with wildcards:
`/**` (any node), `/ns/node`, `node` (= `/node`), `*` (one name token).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from hrp_qp_control.params.errors import load_yaml


@dataclass
class RosArgs:
    # ("file", path) | ("p", (name, value)), in command-line order
    param_sources: list[tuple[str, str | tuple[str, Any]]] = field(default_factory=list)
    namespace: str | None = None
    node_name: str | None = None
    remaps: dict[str, str] = field(default_factory=dict)
    log_level: str | None = None


def split_ros_args(argv: list[str]) -> tuple[list[str], list[str]]:
    """(arguments inside --ros-args blocks, the others), like rclpy.utilities.remove_ros_args."""
    ros, other, inside = [], [], False
    for arg in argv:
        if arg == "--ros-args":
            inside = True
        elif arg == "--" and inside:
            inside = False
        elif inside:
            ros.append(arg)
        else:
            other.append(arg)
    return ros, other


def parse_ros_args(argv: list[str]) -> RosArgs:
    ros, _ = split_ros_args(argv)
    out = RosArgs()
    it = iter(ros)
    for arg in it:
        if arg == "--params-file":
            out.param_sources.append(("file", next(it)))
        elif arg in ("-p", "--param"):
            name, value = _rule(next(it), arg)
            out.param_sources.append(("p", (name, _yaml_value(value))))
        elif arg in ("-r", "--remap"):
            src, dst = _rule(next(it), arg)
            if src == "__ns":
                out.namespace = dst if dst.startswith("/") else "/" + dst
            elif src == "__node" or src == "__name":
                out.node_name = dst
            else:
                out.remaps[src] = dst
        elif arg == "--log-level":
            out.log_level = next(it)
        else:
            raise ValueError(f"unsupported ROS argument {arg!r}")
    return out


class RuleError(ValueError):
    """A malformed `-p`/`-r` rule, refused the same way by rcl and by us (before any middleware)."""


def _rule(text: str, flag: str) -> tuple[str, str]:
    if ":=" not in text:
        raise RuleError(f"{flag} expects name:=value, got {text!r}")
    name, value = text.split(":=", 1)
    if not name or not value.strip():  # rcl: "Couldn't parse parameter override rule"
        raise RuleError(
            f"{flag} {text!r} has no {'name' if not name else 'value'} (an empty string is {name or 'name'}:=\"''\")"
        )
    return name, value


def check_rules(argv: list[str]) -> None:
    """RuleError for the first malformed `-p`/`-r` rule of the --ros-args blocks; other items are
    left to the backend (rcl knows more arguments than we parse)."""
    ros, _ = split_ros_args(argv)
    for flag, text in zip(ros, ros[1:]):
        if flag in ("-p", "--param", "-r", "--remap"):
            _rule(text, flag)


def _yaml_value(text: str):
    value = yaml.safe_load(text)
    return "" if value is None else value


def flatten(tree: dict, prefix: str = "") -> dict:
    flat = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


def _node_pattern(key: str) -> re.Pattern:
    key = key if key.startswith("/") else "/" + key
    regex = ""
    for token in re.split(r"(\*\*|\*)", key):
        regex += {"**": ".*", "*": "[^/]*"}.get(token, re.escape(token))
    return re.compile(regex + r"\Z")


def params_from_file(path: str | Path, fq_node_name: str) -> dict:
    """The parameters a params file gives the node `fq_node_name` (e.g. `/ns/controller`)."""
    doc = load_yaml(path, "params file")
    params = {}
    for key, body in doc.items():
        if _node_pattern(str(key)).match(fq_node_name) and isinstance(body, dict):
            params.update(flatten(body.get("ros__parameters", {}) or {}))
    return params


def parameter_overrides(args: RosArgs, fq_node_name: str) -> dict:
    """All overrides for one node, later sources winning, as rcl applies them."""
    params = {}
    for _kind, source in args.param_sources:
        if isinstance(source, str):  # ("file", path)
            params.update(params_from_file(source, fq_node_name))
        else:
            name, value = source
            params[name] = value
    return params


_PARAMETER_KINDS: tuple[type | tuple[type, ...], ...] = (
    bool,
    int,
    float,
    str,
    (list, tuple),
)  # bool first: it is an int subclass


def same_kind(default, value) -> bool:
    """rclpy refuses an override of another type than the declared default (e.g. int for double)."""
    kind = lambda v: next((i for i, k in enumerate(_PARAMETER_KINDS) if isinstance(v, k)), type(v))
    return kind(default) == kind(value)


def check_override(name: str, default, override) -> None:
    """TypeError (the node's one-line configuration error) for an override of another type."""
    if default is not None and not same_kind(default, override):
        raise TypeError(
            f"parameter {name!r}: override {override!r} is not of the declared type {type(default).__name__}"
        )
