"""A node's start-up and life: its parameters, `--help`, the one-line FATAL of a bad configuration,
callbacks that never raise.

Parameters: the packaged params file gives the names and defaults, the command line overrides.
Each node declares every parameter of its section of the packaged params file (e.g.
`config/controller.yaml`, `controller: ros__parameters:`), flattened to dotted names, plus its own
node parameters; `--ros-args --params-file F -p a:=b` override them on either backend. A key given
on the command line that neither declares is declared too, so the core's config check names it.
`--help` prints the whole table without starting any middleware.

A configuration problem found while creating the node (a ROS backend that cannot be loaded, an
unreadable or malformed params file, a bad --ros-args item) is one line on stderr and exit code 2,
never a traceback."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Callable

import yaml

from hrp_qp_control.params.errors import load_yaml
from hrp_qp_control.runtime.resources import config_path
from .middleware import signals
from .middleware.arguments import (
    RuleError,
    check_override,
    check_rules,
    flatten,
    parameter_overrides,
    parse_ros_args,
    split_ros_args,
)


@dataclass(frozen=True)
class NodeParam:
    default: object
    help: str


def node_params(schema) -> dict[str, NodeParam]:
    """A schema's parameters that are not in its params file (params/schema.py): the node's own."""
    return {p.name: NodeParam(p.default, p.help()) for p in schema.params if not p.in_file}


def packaged_defaults(file_name: str, section: str) -> dict:
    """Flat dotted defaults of `section: ros__parameters:` in the packaged params file."""
    raw = load_yaml(config_path(file_name), "params file")
    return flatten((raw.get(section) or {}).get("ros__parameters") or {})


def declare_all(node, argv: list[str], file_defaults: dict, node_params: dict[str, NodeParam]) -> dict:
    """Declare the file's and the node's parameters (and any extra override); name -> value."""
    names = dict(file_defaults)
    names.update({k: p.default for k, p in node_params.items()})
    try:
        extra = parameter_overrides(parse_ros_args(argv), node.get_fully_qualified_name())
    except ValueError:  # a ROS argument only rcl knows (rclpy backend): rcl applies the overrides itself
        extra = {}
    values = {}
    for name in list(names) + [k for k in extra if k not in names and k != "use_sim_time"]:
        default = names.get(name, extra.get(name))
        if name in extra:
            check_override(name, default, extra[name])  # before rclpy's own exception, the same line on both
        values[name] = (
            node.get_parameter(name).value if node.has_parameter(name) else node.declare_parameter(name, default).value
        )
    return values


def wants_help(argv: list[str]) -> bool:
    return any(a in ("-h", "--help") for a in split_ros_args(argv)[1][1:])


def help_text(
    exe: str,
    summary: str,
    file_name: str,
    section: str,
    node_params: dict[str, NodeParam],
    descriptions: dict[str, str] | None = None,
    notes: str = "",
) -> str:
    """`descriptions`: dotted name -> one line, for the params file's parameters that have one;
    `notes`: text after the table (e.g. the fields of a section's entries)."""
    lines = [
        f"usage: {exe} [--help] [--ros-args [--params-file FILE] [-p NAME:=VALUE] [-r __ns:=/NS] ...]",
        "",
        summary,
        "",
        "node parameters:",
    ]
    width = max([len(k) for k in node_params] + [12])
    for name, p in node_params.items():
        lines.append(f"  {name:<{width}}  {p.help} (default {p.default!r})")
    lines.append(f"  {'use_sim_time':<{width}}  follow /clock (default False)")
    lines += ["", f"parameters of config/{file_name} ({section}: ros__parameters), dotted names:"]
    for name, value in packaged_defaults(file_name, section).items():
        text = (descriptions or {}).get(name)
        lines.append(f"  {name:<{width}}  " + (f"{text} (default {value!r})" if text else f"default {value!r}"))
    if notes:
        lines += ["", notes]
    return "\n".join(lines)


def guarded(fn: Callable, on_error: Callable[[str], None], what: str = "") -> Callable:
    """`fn` as a callback that never raises: an exception is handed to `on_error` as one line
    ("what: Type: message"; `what` defaults to fn's name). A bad message must never stop a node."""

    def call(*args):
        try:
            fn(*args)
        except Exception as e:  # noqa: BLE001 - the last resort, counted by the node
            on_error(f"{what or fn.__name__}: {type(e).__name__}: {e}")

    return call


def fatal(name: str, problem: str) -> None:
    """The one-line FATAL configuration error, in the node logger's shape (there is no logger yet)."""
    print(f"[FATAL] [{name}]: configuration: {problem}".replace("\n", " "), file=sys.stderr, flush=True)


def create_node(ros, name: str):
    """`ros.create_node(name)`, or None after printing the one-line FATAL error."""
    try:
        return ros.create_node(name)
    except (OSError, ValueError, TypeError, yaml.YAMLError) as e:
        fatal(name, f"{type(e).__name__}: {e}")
        return None


def run_node(
    name: str,
    summary: str,
    doc: str,
    params_file: str,
    section: str,
    node_params: dict[str, NodeParam],
    build: Callable,
    run: Callable,
    argv: list[str] | None = None,
    descriptions: dict[str, str] | None = None,
    help_notes: str = "",
) -> int:
    """A node executable's whole life; its exit code.

    `--help` prints `summary`, the module `doc` after its first paragraph and every parameter,
    without starting any middleware (0). Otherwise: init the ROS layer, create the node, declare its
    parameters, `build(ros, node, values)` the node object and `run(ros, node, obj)` it until
    shutdown (SIGINT/SIGTERM make it return: 0). A bad configuration (the backend included) is one
    FATAL line and 2.
    """
    argv = list(sys.argv if argv is None else argv)
    if wants_help(argv):
        print(
            help_text(
                name,
                summary + "\n\n" + doc.split("\n\n", 1)[1],
                params_file,
                section,
                node_params,
                descriptions,
                help_notes,
            )
        )
        return 0
    from hrp_qp_control import ros
    from hrp_qp_control.robot.description import ConfigError

    try:
        check_rules(argv)  # the same line on both backends (rcl would add its own ERROR line first)
    except RuleError as e:
        fatal(name, str(e))
        return 2
    try:
        ros.init(argv)  # the first use of the ROS layer: where the backend is loaded
    except (ros.BackendError, ValueError) as e:  # ValueError: a --ros-args item the backend refuses
        fatal(name, str(e))
        return 2
    try:
        node = create_node(ros, name)
        if node is None:
            return 2
        try:
            values = declare_all(node, argv, packaged_defaults(params_file, section), node_params)
            obj = build(ros, node, values)
        except (ConfigError, ValueError, TypeError, *ros.CONFIG_ERRORS) as e:
            node.get_logger().fatal(f"configuration: {e}")
            return 2
        code = run(ros, node, obj)  # None: a normal stop; a node may end with 2 (a fatal mismatch)
    finally:
        ros.shutdown()
        signals.ignore_from_now()  # the process is ending: a late SIGINT must not make it exit -2
    return int(code or 0)
