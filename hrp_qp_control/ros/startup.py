"""Node start-up: a configuration problem found while creating the node (a ROS backend that cannot be
loaded, an unreadable or malformed params file, a bad --ros-args item) is one line on stderr and exit
code 2, never a traceback."""

from __future__ import annotations

import sys
from typing import Callable

import yaml

from .middleware import signals
from .middleware.arguments import RuleError, check_rules
from .node_params import NodeParam, declare_all, help_text, packaged_defaults, wants_help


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
