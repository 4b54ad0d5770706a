"""A closed-loop run recorded as the ROS 2 messages the nodes would publish, in one MCAP file.

No middleware: messages are rosbags' Jazzy message classes, filled by the same helpers as the
nodes' (`state_topics`, `reference_topics`), serialized by the ROS layer's CDR codec (`cdr.py`,
the bytes the DDS backend puts on the wire) and written with the `mcap` writer in the `ros2`
profile (`ros2msg` schemas from rosbags' definitions, `cdr` messages, `offered_qos_profiles` per
channel). No DDS participant is created. Log and publish times are sim time (nanoseconds from
the run's start), like a bag recorded with `use_sim_time`.

The file has no `rosbag2` metadata record, so rosbag2's mcap storage plugin reads the QoS
profiles in its current (version 9) YAML form; `ros2 bag play run.mcap` plays it directly.
"""

from __future__ import annotations

import functools
from typing import Any, Callable

import numpy as np
from mcap.writer import CompressionType, Writer
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.base import Nodetype

from hrp_qp_control.params.controller import CONTROLLER_NODE_PARAMS

from .middleware import cdr
from . import reference_topics as rt
from . import state_topics as st
from .controller_output import COMMAND_TYPES, DIAGNOSTIC_TYPES, command_messages, diagnostics_msg
from .conversions import set_time_ns, set_xyz
from .middleware.profiles import CLOCK as CLOCK_QOS
from .middleware.profiles import QosSpec


def _period_default(name: str) -> float:
    """A node period's default, in s (the schema types a default as any parameter value)."""
    value = CONTROLLER_NODE_PARAMS[name].default
    assert isinstance(value, float), f"{name}: a period, got {value!r}"
    return value


DIAGNOSTICS_PERIOD_S = _period_default("diagnostics_period")
MARKERS_PERIOD_S = _period_default("markers_period")
LATCHED_1 = QosSpec(reliable=True, depth=1, transient_local=True)


@functools.cache
def typestore():
    return get_typestore(Stores.ROS2_JAZZY)


def _default(desc):
    kind, rest = desc
    if kind == Nodetype.BASE:
        name = rest[0]
        return "" if name == "string" else (0.0 if name.startswith("float") else (False if name == "bool" else 0))
    if kind == Nodetype.NAME:
        return new(rest)
    if kind == Nodetype.ARRAY:
        sub, length = rest
        return [_default(sub) for _ in range(length)]
    return []


def new(ros_type: str, **fields):
    """A rosbags message instance of `pkg/msg/Name` with ROS defaults, `fields` set."""
    ts = typestore()
    _, defs = ts.fielddefs[ros_type]
    unknown = set(fields) - {name for name, _ in defs}
    if unknown:
        raise KeyError(f"{ros_type} has no field(s) {sorted(unknown)}")
    return ts.types[ros_type](**{name: fields[name] if name in fields else _default(desc) for name, desc in defs})


def qos_profiles_yaml(spec: QosSpec) -> str:
    """rosbag2's `offered_qos_profiles` (metadata version 9: policy names as strings)."""
    return (
        "- history: keep_last\n"
        f"  depth: {spec.depth}\n"
        f"  reliability: {'reliable' if spec.reliable else 'best_effort'}\n"
        f"  durability: {'transient_local' if spec.transient_local else 'volatile'}\n"
        "  deadline:\n    sec: 0\n    nsec: 0\n"
        "  lifespan:\n    sec: 0\n    nsec: 0\n"
        "  liveliness: automatic\n"
        "  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n"
        "  avoid_ros_namespace_conventions: false\n"
    )


class McapLog:
    """An MCAP file of ROS 2 messages: `add_topic` once per topic, then `write(topic, msg, t_ns)`."""

    def __init__(self, path, compression: CompressionType = CompressionType.ZSTD):
        self.path = path
        self._file = open(path, "wb")
        self._writer = Writer(self._file, compression=compression)
        self._writer.start(profile="ros2", library="hrp_qp_control")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, Callable[[Any, bytearray], None]]] = {}  # id, serialize_into
        self.counts: dict[str, int] = {}

    def add_topic(self, topic: str, ros_type: str, qos: QosSpec = st.STATE_STREAM_QOS) -> None:
        ts = typestore()
        if ros_type not in self._schemas:
            msgdef, _ = ts.generate_msgdef(ros_type, ros_version=2)
            self._schemas[ros_type] = self._writer.register_schema(ros_type, "ros2msg", msgdef.encode())
        channel = self._writer.register_channel(
            topic,
            "cdr",
            self._schemas[ros_type],
            metadata={"offered_qos_profiles": qos_profiles_yaml(qos), "topic_type_hash": ts.hash_rihs01(ros_type)},
        )
        self._channels[topic] = (channel, cdr.serializer(ros_type, ts.fielddefs, None))
        self.counts[topic] = 0

    def write(self, topic: str, msg, t_ns: int) -> None:
        out = bytearray(cdr.HEADER)
        self._channels[topic][1](msg, out)
        self.write_bytes(topic, bytes(out), t_ns)

    def write_bytes(self, topic: str, data: bytes, t_ns: int) -> None:
        """A message already in CDR bytes (its encapsulation header included)."""
        self._writer.add_message(
            self._channels[topic][0], log_time=t_ns, data=data, publish_time=t_ns, sequence=self.counts[topic]
        )
        self.counts[topic] += 1

    def close(self) -> None:
        if not self._file.closed:
            self._writer.finish()
            self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _factory(ros_type: str):
    """A message 'class' for the nodes' fill helpers: called with keyword fields, or none; with the
    type's constants."""
    cls = typestore().types[ros_type]
    make = lambda **fields: new(ros_type, **fields)
    for name in dir(cls):
        if name.isupper():
            setattr(make, name, getattr(cls, name))
    return make


class _LoggedMarkers:
    """The controller's markers from a logged tick (the node's MarkerSet, the log's data)."""

    def __init__(self, robot, soles, sole_frames: dict, target_tasks):
        import pinocchio as pin

        from .view import markers as mk

        self.pin, self.model = pin, pin.buildModelFromMJCF(str(robot.model_path))
        self.data = self.model.createData()
        self.soles = list(soles)
        self.vertices = {s: [self.model.getFrameId(v) for v in robot.soles[s].vertex_sites] for s in self.soles}
        self.targets = tuple(target_tasks)
        self.set = mk.MarkerSet(tuple(_factory(t) for t in mk.MARKER_TYPES), sole_frames, self.targets)
        self.Scene = mk.Scene

    def fill(self, ns: int, q, com, log, k: int, desired: dict):
        self.pin.framesForwardKinematics(self.model, self.data, q)
        support = [
            self.data.oMf[f].translation
            for i, s in enumerate(self.soles)
            if log.wrench_expected[k, i, 2] > 0
            for f in self.vertices[s]
        ]
        targets = {}
        for task in self.targets:
            pos, quat = desired[task]
            ok = np.all(np.isfinite(pos[k]))
            r = quat[k] if quat is not None and np.all(np.isfinite(quat[k])) else (0.0, 0.0, 0.0, 1.0)
            targets[task] = (pos[k], r) if ok else None
        com_target = desired["com"][0][k] if "com" in desired and np.all(np.isfinite(desired["com"][0][k])) else None
        scene = self.Scene(
            com=com,
            com_target=com_target,
            support=np.array(support).reshape(-1, 3),
            calculated={s: log.wrench_expected[k, i, :3] for i, s in enumerate(self.soles)},
            measured={s: log.wrench_measured[k, i, :3] for i, s in enumerate(self.soles)},
            targets=targets,
        )
        return self.set.fill(ns, scene)


def _stamped_point(t_ns: int, p):
    msg = new("geometry_msgs/msg/PointStamped")
    set_time_ns(msg.header.stamp, t_ns)
    msg.header.frame_id = st.WORLD_FRAME
    set_xyz(msg.point, p)
    return msg


def _stamped_pose(t_ns: int, p, quat_xyzw):
    msg = new("geometry_msgs/msg/PoseStamped")
    set_time_ns(msg.header.stamp, t_ns)
    msg.header.frame_id = st.WORLD_FRAME
    set_xyz(msg.pose.position, p)
    msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z, msg.pose.orientation.w = (
        float(c) for c in quat_xyzw
    )
    return msg


def _key_values(values: dict) -> list:
    return [new("diagnostic_msgs/msg/KeyValue", key=k, value=str(v)) for k, v in values.items()]


def _controller_diagnostics(types, t_ns, mode, k, log, clipped, cumulative, contacts):
    """The controller node's /diagnostics (its keys, ros/controller_output.py), from what the tick log
    holds: the QP's outcome, the counters, the controller step's time; what a node alone measures
    (its inputs, the safety supervisor's counters) is left empty."""
    ok = bool(log.ok[k])
    values = {
        "integral_mode": mode,
        "qp_status": "solved" if ok else "failed",
        "qp_iterations": int(log.qp_iterations[k]),
        "qp_failures": cumulative["qp_failures"],
        "clipped_joints": int(clipped[k]),
        "clip_ticks": cumulative["clip_ticks"],
        "ticks": k + 1,
        "contacts": contacts,
        "cycle_time_ms_max": f"{cumulative['cycle_window_s'] * 1e3:.3f}",
        "cycle_time_ms_max_run": f"{cumulative['cycle_max_s'] * 1e3:.3f}",
    }
    errors = {
        name: log.task_errors[k, i] for i, name in enumerate(log.task_names) if np.isfinite(log.task_errors[k, i])
    }
    return diagnostics_msg(types, t_ns, values, errors, ok=ok)


def write_closed_loop(
    path,
    log,
    *,
    joint_names,
    sole_frames: dict,
    tau_measured,
    mode: str,
    period: float,
    reference_changes=(),
    statuses=(),
    desired=None,
    robot=None,
) -> dict[str, int]:
    """Write a closed-loop run (a `TickLog`, duck-typed) as the nodes' topics; returns the number
    of messages per topic.

    The nodes' topics: sim_bridge's /clock, /joint_states (effort: `tau_measured`, the applied
    torques), /floating_base/odom, /foot_wrenches/<sole> (frames `sole_frames`); the controller's
    /joint_commands, /effort_controller/commands, /controller/com, /diagnostics (every
    DIAGNOSTICS_PERIOD_S); the task manager's /controller/reference/{cartesian,posture} (each
    `reference_changes` entry (tick, task, reference) sampled on the controller's grid from that
    tick, as the node sends it) and /task_manager/status (`statuses`: (tick, {key: value}), on
    change). Two additions no node publishes, for plotting in Foxglove / PlotJuggler:
    /controller/expected_wrenches/<sole> (the QP's sole wrenches, Fig. 9's "calculated") and
    /controller/desired/<task> (`desired`: task -> (pos (n, k), quat xyzw (n, 4) or None), the
    reference each tick, NaN rows while inactive; PointStamped for the CoM, PoseStamped else).
    With `robot` (its RobotDescription) the robot for viewers as the simulator publishes it
    (ros/view/robot_model.py): /robot_description and /tf_static once at the start, every link on
    /tf each tick; and the controller's /controller/markers (ros/view/markers.py) every
    MARKERS_PERIOD_S: the CoM and its target (`desired`), the support polygon (the vertex sites of
    the soles with a calculated normal force > 0, at the logged configuration), the calculated and
    measured sole forces, the targets of the `desired` tasks named as a hand or foot role.
    """
    n = log.n
    names = list(joint_names)
    soles = list(log.sole_names)
    period_ns = int(round(period * 1e9))
    diag_ns = int(round(DIAGNOSTICS_PERIOD_S * 1e9))
    t_ns = np.round(np.asarray(log.t[:n]) * 1e9).astype(np.int64)
    clipped = np.count_nonzero(np.abs(log.tau_unclipped[:n]) > np.abs(log.tau[:n]) + 1e-12, axis=1)
    desired = {task: v for task, v in (desired or {}).items() if task != "posture"}
    changes: dict[int, list] = {}
    for k, task, ref in reference_changes:
        changes.setdefault(k, []).append((task, ref))
    status_at = dict(statuses)
    commands = tuple(_factory(t) for t in COMMAND_TYPES)
    diag_types = tuple(_factory(t) for t in DIAGNOSTIC_TYPES)
    tree = None
    if robot is not None:
        from hrp_qp_control.robot.urdf import UrdfTree

        from .view import markers as mk
        from .view import robot_model as rm

        urdf = UrdfTree(robot, st.BASE_FRAME)
        tree = rm.TfTree(
            urdf, names, _factory("geometry_msgs/msg/TransformStamped"), _factory("tf2_msgs/msg/TFMessage")
        )
        marks = _LoggedMarkers(robot, soles, sole_frames, [t for t in desired if t in mk.TARGET_ROLES])
        markers_ns, next_markers = int(round(MARKERS_PERIOD_S * 1e9)), None

    with McapLog(path) as out:
        out.add_topic(st.CLOCK, "rosgraph_msgs/msg/Clock", CLOCK_QOS)
        out.add_topic(st.JOINT_STATES, "sensor_msgs/msg/JointState")
        out.add_topic(st.ODOM, "nav_msgs/msg/Odometry")
        for s in soles:
            out.add_topic(st.foot_wrench_topic(s), "geometry_msgs/msg/WrenchStamped")
        out.add_topic(st.JOINT_COMMANDS, "sensor_msgs/msg/JointState")
        out.add_topic(st.EFFORT_COMMANDS, "std_msgs/msg/Float64MultiArray")
        out.add_topic(st.COM, "geometry_msgs/msg/PointStamped")
        out.add_topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
        out.add_topic(rt.CARTESIAN_REFERENCE, "trajectory_msgs/msg/MultiDOFJointTrajectory", rt.REFERENCE_QOS)
        out.add_topic(rt.POSTURE_REFERENCE, "trajectory_msgs/msg/JointTrajectory", rt.REFERENCE_QOS)
        out.add_topic("/task_manager/status", "diagnostic_msgs/msg/DiagnosticStatus", LATCHED_1)
        for s in soles:
            out.add_topic(f"/controller/expected_wrenches/{s}", "geometry_msgs/msg/WrenchStamped")
        if tree is not None:
            out.add_topic(rm.ROBOT_DESCRIPTION, "std_msgs/msg/String", rm.ROBOT_DESCRIPTION_QOS)
            out.add_topic(rm.TF_STATIC, "tf2_msgs/msg/TFMessage", rm.TF_STATIC_QOS)
            out.add_topic(st.TF, "tf2_msgs/msg/TFMessage", st.TF_QOS)
            out.add_topic(mk.MARKERS, "visualization_msgs/msg/MarkerArray", mk.MARKERS_QOS)
            t0 = int(t_ns[0]) if n else 0
            out.write(rm.ROBOT_DESCRIPTION, rm.description_msg(_factory("std_msgs/msg/String"), urdf.xml()), t0)
            out.write(rm.TF_STATIC, tree.fill_static(t0), t0)
        for task in desired:
            out.add_topic(
                f"/controller/desired/{task}",
                "geometry_msgs/msg/PointStamped" if task == "com" else "geometry_msgs/msg/PoseStamped",
            )

        cumulative = {"qp_failures": 0, "clip_ticks": 0, "cycle_max_s": 0.0, "cycle_window_s": 0.0}
        contacts, next_diag = "", None
        for k in range(n):
            ns = int(t_ns[k])
            q, v = log.q[k], log.v[k]
            if k in status_at:
                values = status_at[k]
                contacts = values.get("active_contacts", contacts)
                level = 1 if str(values.get("phase", "")).startswith("aborted") else 0
                out.write(
                    "/task_manager/status",
                    new(
                        "diagnostic_msgs/msg/DiagnosticStatus",
                        level=level,
                        name="task_manager",
                        message=str(values.get("phase", "")),
                        hardware_id="hrp_qp_control",
                        values=_key_values(values),
                    ),
                    ns,
                )
            for task, ref in changes.get(k, ()):
                if task == "posture":
                    out.write_bytes(rt.POSTURE_REFERENCE, rt.posture_reference_bytes(names, ref, ns, period_ns), ns)
                else:
                    out.write_bytes(rt.CARTESIAN_REFERENCE, rt.cartesian_reference_bytes(task, ref, ns, period_ns), ns)
            clock = new("rosgraph_msgs/msg/Clock")
            set_time_ns(clock.clock, ns)
            out.write(st.CLOCK, clock, ns)
            out.write(
                st.JOINT_STATES,
                st.fill_joint_state(new("sensor_msgs/msg/JointState"), ns, names, q[7:], v[6:], tau_measured[k]),
                ns,
            )
            out.write(st.ODOM, st.fill_odometry(new("nav_msgs/msg/Odometry"), ns, q[:3], q[3:7], v[:3], v[3:6]), ns)
            if tree is not None:
                out.write(st.TF, tree.fill(ns, q[:3], q[3:7], q[7:]), ns)
                if next_markers is None or ns >= next_markers:
                    next_markers = ns + markers_ns
                    out.write(mk.MARKERS, marks.fill(ns, q, log.com[k], log, k, desired), ns)
            for i, s in enumerate(soles):
                out.write(
                    st.foot_wrench_topic(s),
                    st.fill_wrench(
                        new("geometry_msgs/msg/WrenchStamped"), ns, sole_frames[s], log.wrench_measured[k, i]
                    ),
                    ns,
                )
            for topic, msg in zip(
                (st.JOINT_COMMANDS, st.EFFORT_COMMANDS, st.COM),
                command_messages(commands, names, log.tau[k], log.com[k], ns),
            ):
                out.write(topic, msg, ns)
            cumulative["qp_failures"] += int(not log.ok[k])
            cumulative["clip_ticks"] += int(clipped[k] > 0)
            cycle = float(log.cycle_s[k])
            cumulative["cycle_max_s"] = max(cumulative["cycle_max_s"], cycle)
            cumulative["cycle_window_s"] = max(cumulative["cycle_window_s"], cycle)
            if next_diag is None or ns >= next_diag:
                next_diag = ns + diag_ns
                out.write(
                    "/diagnostics",
                    _controller_diagnostics(diag_types, ns, mode, k, log, clipped, cumulative, contacts),
                    ns,
                )
                cumulative["cycle_window_s"] = 0.0
            for i, s in enumerate(soles):
                out.write(
                    f"/controller/expected_wrenches/{s}",
                    st.fill_wrench(
                        new("geometry_msgs/msg/WrenchStamped"), ns, sole_frames[s], log.wrench_expected[k, i]
                    ),
                    ns,
                )
            for task, (pos, quat) in desired.items():
                if not np.all(np.isfinite(pos[k])):
                    continue  # the task is inactive at this tick
                if task == "com":
                    msg = _stamped_point(ns, pos[k])
                else:
                    r = quat[k] if quat is not None and np.all(np.isfinite(quat[k])) else (0.0, 0.0, 0.0, 1.0)
                    msg = _stamped_pose(ns, pos[k], r)
                out.write(f"/controller/desired/{task}", msg, ns)
        return dict(out.counts)
