"""The backend API on real rclpy (ROS 2 Jazzy installed): thin, the node code uses rclpy itself."""

from __future__ import annotations

import importlib
import threading
import time

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.time import Time
from rclpy.utilities import remove_ros_args

from . import signals
from .profiles import CLOCK, LATCHED, STATE, QosSpec

NAME = "rclpy"
__all__ = ["Node", "Time", "remove_ros_args"]
CONFIG_ERRORS = (ParameterException,)  # a bad parameter override, e.g. of another type: exit 2


def qos_of(spec: QosSpec) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=spec.depth,
        reliability=ReliabilityPolicy.RELIABLE if spec.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local else DurabilityPolicy.VOLATILE,
    )


QOS_STATE, QOS_CLOCK, QOS_LATCHED = qos_of(STATE), qos_of(CLOCK), qos_of(LATCHED)


# Set by SIGINT/SIGTERM (or shutdown()): spin returns while the rcl context is still valid, so the
# node's last log lines and publications go out; rclpy's own handlers would shut the context down
# under the running callbacks (errors from publish, wait sets and /rosout at every exit).
_stop: threading.Event | None = None


# A guard condition per node spun: a stop triggers them, so a spin_once waiting on that node
# returns (the executor's own wake() only restarts its wait).
_stop_guards: dict = {}


def _on_signal():
    stop = _stop
    if stop is not None and not stop.is_set():
        stop.set()
        for guard in list(_stop_guards.values()):
            guard.trigger()


def init(args: list[str] | None = None):
    global _stop
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except _rclpy.UnknownROSArgsError as e:  # a --ros-args item rcl refuses: the one-line configuration error
        raise ValueError(f"unsupported ROS argument(s) {e}") from e
    except _rclpy.RCLError as e:
        raise ValueError(str(e).splitlines()[0]) from e
    _stop = threading.Event()
    signals.install(_on_signal)


def ok() -> bool:
    return rclpy.ok() and _stop is not None and not _stop.is_set()


def shutdown():
    global _stop
    _on_signal()
    _stop = None
    _stop_guards.clear()
    executor = rclpy.get_global_executor()
    for node in executor.get_nodes():
        executor.remove_node(node)
        node.destroy_node()
    rclpy.try_shutdown()


def create_node(node_name: str, namespace: str | None = None) -> Node:
    return Node(node_name, namespace=namespace)


def spin(node):
    """Run callbacks until SIGINT/SIGTERM or shutdown; returns normally then (exit code 0)."""
    while ok():
        spin_once(node)


def spin_once(node, timeout_sec: float | None = None):
    """Run at most one ready callback, waiting up to `timeout_sec` (None: until one, or a stop).

    A stop returns it through the node's stop guard condition (not `spin_once_until_future_complete`
    on a stop future: that adds a done-callback to the future at every call, a list that grows at
    the loop's rate).
    """
    executor = rclpy.get_global_executor()
    if node not in _stop_guards:
        _stop_guards[node] = node.create_guard_condition(lambda: None)
        if _stop is None or _stop.is_set():
            _stop_guards[node].trigger()
    executor.add_node(node)
    try:
        executor.spin_once(timeout_sec)
    except ExternalShutdownException:
        pass


def create_draining_subscription(node, msg_type, topic: str, callback, qos, limit: int):
    """A subscription whose callback also runs on the messages already waiting in its reader (up to
    `limit`), as the DDS backend's dispatch does. rclpy's executor takes one message per
    subscription per wait, so a burst on a topic would otherwise interleave one for one with the
    node's other callbacks."""
    sub = None

    def on_message(msg):
        callback(msg)
        for _ in range(limit):
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, sub.raw)
            if taken is None:
                return
            callback(taken[0])

    sub = node.create_subscription(msg_type, topic, on_message, qos)
    return sub


def spin_until(node, condition, timeout_sec: float) -> bool:
    deadline = time.monotonic() + timeout_sec
    while ok():
        if condition():
            return True
        left = deadline - time.monotonic()
        if left <= 0:
            return False
        spin_once(node, timeout_sec=min(left, 0.05))
    return bool(condition())


def message(ros_type: str):
    pkg, kind, name = ros_type.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
