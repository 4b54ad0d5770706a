"""Node parameters: the packaged params file gives the names and defaults, the command line overrides.

Each node declares every parameter of its section of the packaged params file (e.g.
`config/controller.yaml`, `controller: ros__parameters:`), flattened to dotted names, plus its own
node parameters; `--ros-args --params-file F -p a:=b` override them on either backend. A key given
on the command line that neither declares is declared too, so the core's config check names it.
`--help` prints the whole table without starting any middleware.
"""

from __future__ import annotations

from dataclasses import dataclass

from hrp_qp_control.params.errors import load_yaml
from hrp_qp_control.runtime.resources import config_path
from .middleware.arguments import check_override, flatten, parameter_overrides, parse_ros_args, split_ros_args


@dataclass(frozen=True)
class NodeParam:
    default: object
    help: str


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
