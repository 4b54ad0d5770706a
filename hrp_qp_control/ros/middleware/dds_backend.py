"""An rclpy-shaped node API over Eclipse Cyclone DDS, on the wire like rmw_cyclonedds_cpp (Jazzy).

What a ROS 2 Jazzy node on rmw_cyclonedds_cpp sees from us:
- one DomainParticipant per process, USER_DATA `enclave=/;`, on ROS_DOMAIN_ID, with the
  loopback-only config rmw_cyclonedds builds for ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST;
- topics `rt/<fully qualified name>`, types `pkg::msg::dds_::Name_`, XCDR1 data representation,
  endpoint USER_DATA `typehash=RIHS01_<hex>;`;
- `ros_discovery_info` (rmw_dds_common/msg/ParticipantEntitiesInfo, reliable, transient-local,
  keep-last 1) listing our nodes with the gids (DDS GUIDs) of their readers and writers, which is
  what `ros2 node list` / `ros2 node info` read.

Not provided: parameter services, /rosout, services and actions.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import sys
import tempfile
import threading
import time as _time
from collections.abc import Sequence
from typing import Protocol, cast

from cyclonedds.core import (
    DDSException,
    GuardCondition,
    InstanceState,
    Policy,
    Qos,
    ReadCondition,
    SampleState,
    ViewState,
    WaitSet,
)
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from .. import BackendError
from . import dds_messages, signals
from .arguments import check_override, parse_ros_args, parameter_overrides, split_ros_args
from .cyclone_config import UserConfigError, participant_config
from ..launch_support import domain_id
from .profiles import CLOCK, LATCHED, STATE, QosSpec

NAME = "dds"
QOS_STATE, QOS_CLOCK, QOS_LATCHED = STATE, CLOCK, LATCHED
CONFIG_ERRORS = ()  # the DDS look-alike raises TypeError/ValueError, caught with the others

_DISCOVERY_TOPIC = "ros_discovery_info"
_DISCOVERY_TYPE = "rmw_dds_common/msg/ParticipantEntitiesInfo"
_TAKE_BATCH = 64


def qos_of(spec: QosSpec) -> QosSpec:
    """The backend's profile for a QosSpec (here the spec itself; rclpy's backend builds a QoSProfile)."""
    return spec


def _dds_qos(spec: QosSpec | int, ros_type: str) -> Qos:
    if isinstance(spec, int):
        spec = QosSpec(reliable=True, depth=spec)
    return Qos(
        Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100))
        if spec.reliable
        else Policy.Reliability.BestEffort,
        Policy.Durability.TransientLocal if spec.transient_local else Policy.Durability.Volatile,
        Policy.History.KeepLast(depth=spec.depth),
        Policy.DataRepresentation(use_cdrv0_representation=True),
        Policy.Userdata(data=f"typehash={dds_messages.type_hash(ros_type)};".encode()),
    )


# --- time ------------------------------------------------------------------------------------


class Time:
    """rclpy.time.Time look-alike (nanoseconds since the epoch of its clock)."""

    __slots__ = ("nanoseconds",)

    def __init__(self, seconds: float = 0, nanoseconds: int = 0):
        self.nanoseconds = int(seconds * 1_000_000_000) + int(nanoseconds)

    def seconds_nanoseconds(self) -> tuple[int, int]:
        return divmod(self.nanoseconds, 1_000_000_000)

    def __eq__(self, other):
        return isinstance(other, Time) and other.nanoseconds == self.nanoseconds

    def __lt__(self, other):
        return self.nanoseconds < other.nanoseconds

    def __repr__(self):
        return f"Time(nanoseconds={self.nanoseconds})"


class Clock:
    """ROS time: system time, or the last /clock value when use_sim_time is set (0 before any)."""

    def __init__(self) -> None:
        self._sim_ns: int | None = None
        self._on_jump_back: list = []  # callables(now_ns), run when sim time goes back

    @property
    def ros_time_is_active(self) -> bool:
        return self._sim_ns is not None

    def now(self) -> Time:
        return Time(nanoseconds=_time.time_ns() if self._sim_ns is None else self._sim_ns)

    def _enable_sim_time(self):
        self._sim_ns = 0

    def _set_sim_time(self, ns: int):
        went_back = self._sim_ns is not None and ns < self._sim_ns
        self._sim_ns = ns
        if went_back:
            for handler in list(self._on_jump_back):
                handler(ns)


# --- logging ---------------------------------------------------------------------------------

_LEVELS = {"DEBUG": 10, "INFO": 20, "WARN": 30, "WARNING": 30, "ERROR": 40, "FATAL": 50}


class Logger:
    """rclpy-style logger: `[LEVEL] [stamp] [name]: message` on stderr, with throttle/once."""

    def __init__(self, name: str, level: str = "INFO"):
        self.name = name
        self._level = _LEVELS[level.upper()]
        self._last: dict[tuple, float] = {}

    def _log(
        self,
        level: str,
        message: str,
        throttle_duration_sec: float | None = None,
        once: bool = False,
        skip_first: bool = False,
    ):
        if _LEVELS[level] < self._level:
            return
        if once or throttle_duration_sec or skip_first:
            site = sys._getframe(2)  # the caller of info()/warn()/...: one state per call site
            key = (site.f_code.co_filename, site.f_lineno)
            now = _time.monotonic()
            last = self._last.get(key)
            if last is None:
                self._last[key] = now
                if skip_first:
                    return
            elif once:
                return
            elif throttle_duration_sec:
                if now - last < throttle_duration_sec:
                    return
                self._last[key] = now
        print(f"[{level}] [{_time.time():.9f}] [{self.name}]: {message}", file=sys.stderr, flush=True)

    def debug(self, message, **kw):
        self._log("DEBUG", message, **kw)

    def info(self, message, **kw):
        self._log("INFO", message, **kw)

    def warning(self, message, **kw):
        self._log("WARN", message, **kw)

    warn = warning

    def error(self, message, **kw):
        self._log("ERROR", message, **kw)

    def fatal(self, message, **kw):
        self._log("FATAL", message, **kw)


# --- parameters ------------------------------------------------------------------------------


class Parameter:
    """rclpy.parameter.Parameter look-alike: `.name`, `.value`."""

    __slots__ = ("name", "value")

    def __init__(self, name: str, value=None):
        self.name, self.value = name, value

    def __repr__(self):
        return f"Parameter({self.name!r}, {self.value!r})"


# --- context: participant, discovery info, signals, wait set ---------------------------------


_CYCLONE_LOG_PREFIX = re.compile(r"^\s*\d+\.\d+\s+\[\d+\]\s+[^:]*:\s*")  # "<time> [<domain>] <thread>: "


class ParticipantError(BackendError):
    """The DDS participant cannot be created: the user's configuration (CYCLONEDDS_URI, the discovery
    range, the domain id), reported in one line by the nodes and by `hrpqp` (exit 2)."""


def create_participant(did: int, qos: Qos | None = None) -> tuple[Domain | None, DomainParticipant]:
    """The configured domain (kept alive by the caller) and a participant on it.

    Cyclone says why it fails only on stderr (its log), and cyclonedds raises a "Non specific
    error": the log lines written meanwhile are caught and the last one is the reason given.
    """
    try:
        config = participant_config()
    except UserConfigError as e:
        raise ParticipantError(f"cannot create the DDS participant: {e}") from e
    with _stderr_captured() as log:
        try:
            domain = Domain(did, config) if config else None
            return domain, DomainParticipant(did, qos=qos)
        except DDSException as e:
            cause = next((line for line in reversed(log()) if line.strip()), str(e))
            cause = _CYCLONE_LOG_PREFIX.sub("", cause)
            uri = os.environ.get("CYCLONEDDS_URI", "")
            raise ParticipantError(
                f"cannot create the DDS participant on domain {did}: {cause.strip()}"
                + (f" (CYCLONEDDS_URI={uri!r})" if uri else "")
            ) from None


@contextlib.contextmanager
def _stderr_captured():
    """Redirect file descriptor 2 (the C library's stderr) to a file; yields a function that reads
    what was written. That text goes on to the real stderr unless the block fails (its error then
    carries the cause, in one line)."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as sink:
        os.dup2(sink.fileno(), 2)

        def read() -> list[str]:
            sink.flush()
            sink.seek(0)
            return sink.read().decode("utf-8", "replace").splitlines()

        failed = False
        try:
            yield read
        except BaseException:
            failed = True
            raise
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            text = [] if failed else read()
            if text:
                print("\n".join(text), file=sys.stderr, flush=True)


class Context:
    def __init__(self, argv: list[str]):
        self.argv = list(argv)
        self.ros_args = parse_ros_args(self.argv)
        self.domain_id = domain_id()
        self._domain, self.participant = create_participant(self.domain_id, Qos(Policy.Userdata(data=b"enclave=/;")))
        self.gid = self.participant.guid.bytes
        self.nodes: list[Node] = []
        self.waitset = WaitSet(self.participant)
        self.guard = GuardCondition(self.participant)
        self.waitset.attach(self.guard)
        self.subscriptions: dict = {}  # ReadCondition -> Subscription
        self._topics: dict[tuple[str, type], Topic] = {}
        self._shutdown = threading.Event()
        self._lock = threading.RLock()
        info_type = dds_messages.get(_DISCOVERY_TYPE)
        qos = _dds_qos(LATCHED, _DISCOVERY_TYPE)
        self.info_topic = Topic(self.participant, _DISCOVERY_TOPIC, info_type)
        self._info_writer = DataWriter(self.participant, self.info_topic, qos)
        self._info_type = info_type

    def topic(self, ros_name: str, msg_type) -> Topic:
        """One DDS topic per name and message class in this participant, shared by its readers and
        writers (a wire class and the decoded class of one ROS type are the same DDS type, each
        with its own Topic entity: the entity's class decodes what its readers take)."""
        with self._lock:
            same_name = [t for (name, _), t in self._topics.items() if name == ros_name]
            if same_name and same_name[0].data_type.__ros_type__ != msg_type.__ros_type__:
                raise TypeError(f"topic {ros_name} already used with type {same_name[0].data_type.__ros_type__}")
            topic = self._topics.get((ros_name, msg_type))
            if topic is None:
                topic = self._topics[(ros_name, msg_type)] = Topic(self.participant, dds_topic_name(ros_name), msg_type)
            return topic

    def ok(self) -> bool:
        return not self._shutdown.is_set()

    def request_shutdown(self):
        self._shutdown.set()
        self.guard.set(True)

    def publish_graph(self):
        """Publish ParticipantEntitiesInfo for all nodes of this process (rmw_dds_common's format)."""
        Gid = dds_messages.get("rmw_dds_common/msg/Gid")
        Info = dds_messages.get("rmw_dds_common/msg/NodeEntitiesInfo")
        gid = lambda raw: Gid(data=list(raw))
        nodes = [
            Info(
                node_namespace=n.get_namespace(),
                node_name=n.get_name(),
                reader_gid_seq=[gid(s._gid) for s in n._subscriptions],
                writer_gid_seq=[gid(p._gid) for p in n._publishers],
            )
            for n in self.nodes
        ]
        self._info_writer.write(self._info_type(gid=gid(self.gid), node_entities_info_seq=nodes))

    def attach(self, subscription):
        with self._lock:
            cond = ReadCondition(subscription._reader, SampleState.NotRead | ViewState.Any | InstanceState.Alive)
            self.waitset.attach(cond)
            self.subscriptions[cond] = subscription
            subscription._condition = cond

    def detach(self, subscription):
        with self._lock:
            cond = subscription._condition
            self.waitset.detach(cond)
            del self.subscriptions[cond]

    def spin_once(self, timeout_sec: float | None):
        """Wait for data, a due wall-clock timer or shutdown; run the callbacks that are ready."""
        wait = math.inf if timeout_sec is None else max(0.0, timeout_sec)
        for node in self.nodes:
            for timer in node._timers:
                wait = min(wait, timer._wall_wait())
        if self.ok():
            self.waitset.wait(duration(seconds=min(wait, 3600.0)))
        for cond, sub in list(self.subscriptions.items()):
            if cond.triggered:
                sub._dispatch(cond)
        for node in list(self.nodes):
            for timer in list(node._timers):
                timer._fire_if_due()

    def close(self):
        for node in list(self.nodes):
            node.destroy_node()
        self.participant = None
        self._domain = None


def endpoint_info(endpoint) -> dict:
    """What a DDS endpoint announces: DDS topic and type names and its USER_DATA."""
    user_data = endpoint.qos[Policy.Userdata] if endpoint.qos is not None else None
    return {
        "topic": endpoint.topic_name,
        "type": endpoint.type_name,
        "user_data": bytes(user_data.data).decode("utf-8", "replace") if user_data else "",
        "participant": endpoint.participant_key.bytes.hex(),
        "gid": endpoint.key.bytes.hex(),
    }


class _Gid(Protocol):
    data: Sequence[int]


class _NodeEntitiesInfo(Protocol):
    node_namespace: str
    node_name: str
    reader_gid_seq: Sequence[_Gid]
    writer_gid_seq: Sequence[_Gid]


class _ParticipantEntitiesInfo(Protocol):
    """The fields of `rmw_dds_common/msg/ParticipantEntitiesInfo` read here: the class is generated at
    run time (dds_messages), so the reader's samples are typed only as IdlStruct."""

    gid: _Gid
    node_entities_info_seq: Sequence[_NodeEntitiesInfo]


class GraphListener:
    """Reads `ros_discovery_info`: the ROS nodes of every participant, as `ros2 node list` does."""

    def __init__(self, ctx: Context):
        qos = _dds_qos(QosSpec(reliable=True, depth=100, transient_local=True), _DISCOVERY_TYPE)
        self._reader = DataReader(ctx.participant, ctx.info_topic, qos)
        self.participants: dict[str, list] = {}

    def update(self) -> dict[str, list]:
        """participant gid (hex) -> [(namespace, name, reader gids, writer gids)], newest info."""
        for info in cast(list[_ParticipantEntitiesInfo], self._reader.take(_TAKE_BATCH)):
            self.participants[bytes(info.gid.data).hex()] = [
                (
                    n.node_namespace,
                    n.node_name,
                    [bytes(g.data).hex() for g in n.reader_gid_seq],
                    [bytes(g.data).hex() for g in n.writer_gid_seq],
                )
                for n in info.node_entities_info_seq
            ]
        return self.participants

    def node_names(self) -> set[str]:
        return {_join(ns, name) for nodes in self.update().values() for ns, name, _, _ in nodes}


_context: Context | None = None


def _on_signal():
    if _context is not None:
        _context.request_shutdown()


def init(args: list[str] | None = None) -> Context:
    """Create the process's participant; SIGINT/SIGTERM request a clean shutdown (spin returns)."""
    global _context
    if _context is not None:
        raise RuntimeError("ros already initialised")
    _context = Context(sys.argv if args is None else args)
    signals.install(_on_signal)
    return _context


def ok() -> bool:
    return _context is not None and _context.ok()


def shutdown():
    global _context
    if _context is not None:
        _context.request_shutdown()
        _context.close()
        _context = None


def context() -> Context:
    if _context is None:
        raise RuntimeError("call ros.init() first")
    return _context


def spin_once(node=None, timeout_sec: float | None = None):
    context().spin_once(timeout_sec)


def create_draining_subscription(node, msg_type, topic: str, callback, qos, limit: int):
    """A subscription (its dispatch already takes every waiting message; rclpy's needs this)."""
    return node.create_subscription(msg_type, topic, callback, qos)


def spin(node=None):
    """Run callbacks until shutdown is requested (SIGINT, SIGTERM or ros.shutdown())."""
    ctx = context()
    while ctx.ok():
        ctx.spin_once(None)


def spin_until(node, condition, timeout_sec: float) -> bool:
    """Spin until `condition()` holds (True) or `timeout_sec` of wall time pass (False)."""
    deadline = _time.monotonic() + timeout_sec
    ctx = context()
    while ctx.ok():
        if condition():
            return True
        left = deadline - _time.monotonic()
        if left <= 0:
            return False
        ctx.spin_once(min(left, 0.05))
    return bool(condition())


# --- names -----------------------------------------------------------------------------------


def _join(ns: str, name: str) -> str:
    return (ns.rstrip("/") + "/" + name) if ns != "/" else "/" + name


def resolve_topic(node: "Node", topic: str) -> str:
    if topic.startswith("~"):
        name = _join(node.get_fully_qualified_name(), topic[1:].lstrip("/"))
    elif topic.startswith("/"):
        name = topic
    else:
        name = _join(node.get_namespace(), topic)
    remaps = node.context.ros_args.remaps
    for src in (name, topic):
        if src in remaps:
            dst = remaps[src]
            return dst if dst.startswith("/") else _join(node.get_namespace(), dst)
    return name


def dds_topic_name(ros_name: str) -> str:
    """ROS topic `/a/b` -> DDS topic `rt/a/b` (rmw_cyclonedds's prefix for topics)."""
    return "rt" + ros_name


# --- endpoints -------------------------------------------------------------------------------


class Publisher:
    def __init__(self, node: "Node", msg_type, topic: str, qos):
        self.msg_type = msg_type
        self.topic_name = topic
        participant = node.context.participant
        dds_qos = _dds_qos(qos, msg_type.__ros_type__)
        self._writer = DataWriter(participant, node.context.topic(topic, msg_type), dds_qos)
        self._gid = self._writer.guid.bytes

    def publish(self, msg):
        self._writer.write(msg)

    def get_subscription_count(self) -> int:
        return len(self._writer.get_matched_subscriptions())

    def matched_subscriptions(self) -> list[dict]:
        found = (self._writer.get_matched_subscription_data(h) for h in self._writer.get_matched_subscriptions())
        return [endpoint_info(ep) for ep in found if ep is not None]

    @property
    def dds_writer(self) -> DataWriter:
        return self._writer

    def destroy(self):
        self._writer = None


class Subscription:
    def __init__(self, node: "Node", msg_type, topic: str, callback, qos):
        self.msg_type = msg_type
        self.topic_name = topic
        self.callback = callback
        participant = node.context.participant
        dds_qos = _dds_qos(qos, msg_type.__ros_type__)
        self._reader = DataReader(participant, node.context.topic(topic, msg_type), dds_qos)
        self._gid = self._reader.guid.bytes
        self._condition = None

    def _dispatch(self, cond):
        while True:
            samples = self._reader.take(_TAKE_BATCH, condition=cond)
            for msg in samples:
                self.callback(msg)
            if len(samples) < _TAKE_BATCH:
                return

    def get_publisher_count(self) -> int:
        return len(self._reader.get_matched_publications())

    def matched_publications(self) -> list[dict]:
        """`endpoint_info` of each matched writer (type name, typehash USER_DATA as sent on the wire)."""
        found = (self._reader.get_matched_publication_data(h) for h in self._reader.get_matched_publications())
        return [endpoint_info(ep) for ep in found if ep is not None]

    def destroy(self):
        self._reader = None


class Timer:
    """Periodic callback on the node's ROS time (follows /clock under use_sim_time)."""

    def __init__(self, clock: Clock, period_sec: float, callback):
        self.clock = clock
        self.period_ns = int(round(period_sec * 1e9))
        self.callback = callback
        self._last = clock.now().nanoseconds  # last call (or start): rcl's last_call_time
        self._next = self._last + self.period_ns
        self._cancelled = False
        clock._on_jump_back.append(self._time_went_back)

    def _wall_wait(self) -> float:
        if self._cancelled or self.clock.ros_time_is_active:
            return math.inf  # sim time: data on /clock wakes the wait set
        return max(0.0, (self._next - self.clock.now().nanoseconds) / 1e9)

    def _fire_if_due(self):
        now = self.clock.now().nanoseconds
        if self._cancelled or now < self._next:
            return
        # like rcl: a late timer runs once and skips the periods it missed
        self._next += ((now - self._next) // self.period_ns + 1) * self.period_ns
        self._last = now
        self.callback()

    def _time_went_back(self, now: int):
        # like rcl: ROS time back beyond the last call (a new simulation) -> one period from the new time
        if now < self._last:
            self._last = now
            self._next = now + self.period_ns

    def cancel(self):
        self._cancelled = True

    def reset(self):
        self._cancelled = False
        self._last = self.clock.now().nanoseconds
        self._next = self._last + self.period_ns

    def _detach(self):
        self.cancel()
        if self._time_went_back in self.clock._on_jump_back:
            self.clock._on_jump_back.remove(self._time_went_back)


class Node:
    def __init__(self, node_name: str, namespace: str | None = None, ctx: Context | None = None):
        self.context = ctx or context()
        args = self.context.ros_args
        self._name = args.node_name or node_name
        ns = args.namespace or namespace or "/"
        self._namespace = ns if ns.startswith("/") else "/" + ns
        self._publishers: list[Publisher] = []
        self._subscriptions: list[Subscription] = []
        self._timers: list[Timer] = []
        self._parameters: dict[str, Parameter] = {}
        self._overrides = parameter_overrides(args, self.get_fully_qualified_name())
        logger_name = (self._namespace.strip("/").replace("/", ".") + "." + self._name).lstrip(".")
        self._logger = Logger(logger_name, args.log_level or "INFO")
        self._clock = Clock()
        self.context.nodes.append(self)
        use_sim_time = self.declare_parameter("use_sim_time", False).value
        if use_sim_time:
            self._clock._enable_sim_time()
            Clock_ = dds_messages.get("rosgraph_msgs/msg/Clock")
            self.create_subscription(
                Clock_,
                "/clock",
                lambda m: self._clock._set_sim_time(m.clock.sec * 1_000_000_000 + m.clock.nanosec),
                CLOCK,
            )
        self.context.publish_graph()

    # identity
    def get_name(self) -> str:
        return self._name

    def get_namespace(self) -> str:
        return self._namespace

    def get_fully_qualified_name(self) -> str:
        return _join(self._namespace, self._name)

    def get_logger(self) -> Logger:
        return self._logger

    def get_clock(self) -> Clock:
        return self._clock

    # parameters
    def declare_parameter(self, name: str, value=None, descriptor=None, ignore_override: bool = False) -> Parameter:
        if name in self._parameters:
            raise ValueError(f"parameter {name!r} already declared")
        if not ignore_override and name in self._overrides:
            override = self._overrides[name]
            check_override(name, value, override)
            value = override
        param = Parameter(name, list(value) if isinstance(value, tuple) else value)
        self._parameters[name] = param
        return param

    def has_parameter(self, name: str) -> bool:
        return name in self._parameters

    def get_parameter(self, name: str) -> Parameter:
        try:
            return self._parameters[name]
        except KeyError:
            raise KeyError(f"parameter {name!r} not declared") from None

    # endpoints
    def create_publisher(self, msg_type, topic: str, qos_profile) -> Publisher:
        pub = Publisher(self, msg_type, resolve_topic(self, topic), qos_profile)
        self._publishers.append(pub)
        self.context.publish_graph()
        return pub

    def create_subscription(self, msg_type, topic: str, callback, qos_profile) -> Subscription:
        sub = Subscription(self, msg_type, resolve_topic(self, topic), callback, qos_profile)
        self._subscriptions.append(sub)
        self.context.attach(sub)
        self.context.publish_graph()
        return sub

    def create_timer(self, timer_period_sec: float, callback) -> Timer:
        timer = Timer(self._clock, timer_period_sec, callback)
        self._timers.append(timer)
        return timer

    def destroy_publisher(self, pub: Publisher):
        self._publishers.remove(pub)
        pub.destroy()
        self.context.publish_graph()

    def destroy_subscription(self, sub: Subscription):
        self.context.detach(sub)
        self._subscriptions.remove(sub)
        sub.destroy()
        self.context.publish_graph()

    def destroy_timer(self, timer: Timer):
        timer._detach()
        self._timers.remove(timer)

    def destroy_node(self):
        for sub in list(self._subscriptions):
            self.destroy_subscription(sub)
        self._publishers.clear()
        for timer in self._timers:
            timer._detach()
        self._timers.clear()
        if self in self.context.nodes:
            self.context.nodes.remove(self)
            self.context.publish_graph()


def create_node(node_name: str, namespace: str | None = None) -> Node:
    return Node(node_name, namespace)


def message(ros_type: str):
    return dds_messages.get(ros_type)


# The codec topics (rclpy_backend.codec_message): here every topic goes through the codec.
codec_message = message


def create_codec_publisher(node, ros_type: str, topic: str, qos) -> Publisher:
    return node.create_publisher(message(ros_type), topic, qos)


def create_codec_subscription(node, ros_type: str, topic: str, callback, qos) -> Subscription:
    return node.create_subscription(message(ros_type), topic, callback, qos)


class WirePublisher:
    """A publisher of CDR bytes as they are (trajectory_wire encodes them)."""

    def __init__(self, node, ros_type: str, topic: str, qos):
        self._cls = dds_messages.wire_class(ros_type)
        self._pub = node.create_publisher(self._cls, topic, qos)

    def publish(self, data: bytes) -> None:
        sample = self._cls()
        sample.wire = data  # type: ignore[attr-defined]  # the wire class's one field
        self._pub.publish(sample)

    def get_subscription_count(self) -> int:
        return self._pub.get_subscription_count()


def create_wire_publisher(node, ros_type: str, topic: str, qos) -> WirePublisher:
    return WirePublisher(node, ros_type, topic, qos)


def create_wire_subscription(node, ros_type: str, topic: str, callback, qos) -> Subscription:
    """A subscription whose callback gets each message's CDR bytes, undecoded."""
    return node.create_subscription(dds_messages.wire_class(ros_type), topic, lambda m: callback(m.wire), qos)


def remove_ros_args(argv: list[str]) -> list[str]:
    return split_ros_args(argv)[1]
