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
    _loops.clear()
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
    """Wait up to `timeout_sec` (None: until something is ready, or a stop) and run what is ready.

    Through the node's `WaitLoop`: one wait set, built again only when the node's entities change,
    instead of rclpy's executor building one (and a timeout timer) in Python at every call. What
    the loop does not serve itself (services, clients, QoS events) rclpy's executor serves: when
    one is ready, and every `WaitLoop.EXECUTOR_PERIOD` anyway.
    """
    loop = _loops.get(node)
    if loop is None:
        loop = _loops[node] = WaitLoop(node)
        _stop_guards[node] = node.create_guard_condition(lambda: None)
        if _stop is None or _stop.is_set():
            _stop_guards[node].trigger()
    loop.spin_once(timeout_sec)


def _executor_pass(node) -> None:
    """One pass of rclpy's own executor, without waiting (a stop returns it through the guard)."""
    executor = rclpy.get_global_executor()
    executor.add_node(node)
    try:
        executor.spin_once(0.0)
    except ExternalShutdownException:
        pass


class WaitLoop:
    """A node's subscriptions, timers and guard conditions in one reused rcl wait set.

    rclpy's SingleThreadedExecutor gathers every entity (with a context manager each), sizes a new
    wait set and, with a timeout, creates a timer, at every spin_once: on this machine most of each
    node's CPU time at 200 Hz (docs/performance.md). Here the handles are gathered once per entity
    set; a wait adds them (a C call each), waits, and runs every ready timer, then every ready
    subscription's callback on one taken message, in the order the node created them (rclpy's
    executor's order). Callbacks run in the calling thread, one at a time (the nodes'
    callbacks are plain functions, no coroutines). Entities are destroyed only at shutdown, in
    this thread, so no handle is in use when one goes.
    """

    EXECUTOR_PERIOD = 0.2  # wall s: rclpy's executor serves the QoS events at least this often

    def __init__(self, node):
        self.node = node
        self._key: tuple | None = None
        self._next_pass = time.monotonic() + self.EXECUTOR_PERIOD

    def _entities(self) -> tuple:
        n = self.node
        return tuple(n.subscriptions), tuple(n.timers), tuple(n.guards), tuple(n.services), tuple(n.clients)

    def _build(self, subs, timers, guards, services, clients) -> None:
        self.wait_set = _rclpy.WaitSet(
            len(subs), len(guards), len(timers), len(clients), len(services), 0, self.node.context.handle
        )
        self.subs = {s.handle.pointer: s for s in subs}
        self.timers = {t.handle.pointer: t for t in timers}
        self.guards = {g.handle.pointer: g for g in guards}
        self.adds = (
            [(self.wait_set.add_subscription, s.handle) for s in subs]
            + [(self.wait_set.add_timer, t.handle) for t in timers]
            + [(self.wait_set.add_guard_condition, g.handle) for g in guards]
            + [(self.wait_set.add_service, s.handle) for s in services]
            + [(self.wait_set.add_client, c.handle) for c in clients]
        )

    def spin_once(self, timeout_sec: float | None) -> None:
        entities = self._entities()
        key = tuple(id(e) for group in entities for e in group)
        if key != self._key:
            self._build(*entities)
            self._key = key
        ws = self.wait_set
        ws.clear_entities()
        for add, handle in self.adds:
            add(handle)
        try:
            ws.wait(-1 if timeout_sec is None else max(0, int(timeout_sec * 1e9)))
        except _rclpy.RCLError:
            if not rclpy.ok():  # the context went down meanwhile
                return
            raise
        for pointer in ws.get_ready_entities("timer"):
            timer = self.timers.get(pointer)
            if timer is not None and timer.handle.is_timer_ready():
                timer.handle.call_timer()
                timer.callback()
        for pointer in ws.get_ready_entities("subscription"):
            sub = self.subs[pointer]
            taken = sub.handle.take_message(sub.msg_type, sub.raw)
            if taken is not None:
                if sub._callback_type is sub.CallbackType.MessageOnly:
                    sub.callback(taken[0])
                else:
                    sub.callback(*taken)
        for pointer in ws.get_ready_entities("guard_condition"):
            guard = self.guards.get(pointer)
            if guard is not None and guard.callback is not None:
                guard.callback()
        now = time.monotonic()
        if ws.get_ready_entities("service") or ws.get_ready_entities("client") or now >= self._next_pass:
            self._next_pass = now + self.EXECUTOR_PERIOD
            _executor_pass(self.node)


_loops: dict = {}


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


# --- long messages through the package's own CDR codec --------------------------------------------
# rclpy converts a message between Python and C one field object at a time: a 401-point reference
# (MultiDOFJointTrajectory) took 23 ms to build, 9 ms to serialise and 22 ms to deserialise in one
# process; the generated classes and codec of the DDS backend (dds_messages, cdr) take 13, 2 and
# 4 ms for the same bytes on the wire. Topics whose messages are long go that way: rclpy publishes
# and takes the serialised bytes (`raw`), the codec makes them messages.


def codec_message(ros_type: str):
    """The class the codec topics carry (the DDS backend's generated class, same fields)."""
    from . import dds_messages

    return dds_messages.get(ros_type)


class WirePublisher:
    """An rclpy publisher of CDR bytes as they are (rclpy publishes bytes without converting them)."""

    def __init__(self, node, ros_type: str, topic: str, qos):
        self._pub = node.create_publisher(message(ros_type), topic, qos)

    def publish(self, data: bytes) -> None:
        self._pub.publish(data)

    def get_subscription_count(self) -> int:
        return self._pub.get_subscription_count()


class CodecPublisher(WirePublisher):
    """An rclpy publisher of `codec_message` instances, serialised by the package's codec."""

    def publish(self, msg) -> None:
        super().publish(msg.serialize())


def create_codec_publisher(node, ros_type: str, topic: str, qos) -> CodecPublisher:
    return CodecPublisher(node, ros_type, topic, qos)


def create_wire_publisher(node, ros_type: str, topic: str, qos) -> WirePublisher:
    return WirePublisher(node, ros_type, topic, qos)


def create_wire_subscription(node, ros_type: str, topic: str, callback, qos):
    """A subscription whose callback gets each message's CDR bytes, undecoded."""
    return node.create_subscription(message(ros_type), topic, callback, qos, raw=True)


def create_codec_subscription(node, ros_type: str, topic: str, callback, qos):
    """A subscription whose callback gets `codec_message` instances, deserialised by the codec.

    Bytes that are not a message of the type (truncated: no ROS publisher sends them) are dropped
    with a one-line error, logged at most once a second."""
    cls, log = codec_message(ros_type), node.get_logger()

    def on_bytes(raw: bytes) -> None:
        try:
            msg = cls.deserialize(raw)
        except Exception as e:  # noqa: BLE001 - whatever the bytes, the node goes on
            log.error(f"{topic}: undecodable {ros_type} dropped ({type(e).__name__}: {e})", throttle_duration_sec=1.0)
            return
        callback(msg)

    return create_wire_subscription(node, ros_type, topic, on_bytes, qos)
