"""What the controller publishes, built once for the node and the MCAP writer (ros/mcap_log.py):

  /joint_commands               sensor_msgs/JointState          name + effort; header.stamp = the answered state's
  /effort_controller/commands   std_msgs/Float64MultiArray      the same efforts (ros2_control's effort controller)
  /controller/com               geometry_msgs/PointStamped      frame `world`, the CoM of the controller's model
  /diagnostics                  diagnostic_msgs/DiagnosticArray one status `controller`, DIAGNOSTIC_KEYS + task errors

`joint_command` is the simulator's check of a command: used whole or not at all (ros/state_input.py's
stamp, name and array checks, and |effort| at most `effort_limit_factor` times the joint's torque
limit: a larger finite value is not a torque any actuator was asked for, it is a bug upstream).
`CommandOutput` and `DiagnosticsOutput` are the node's publishers. `diagnostics_msg` writes every key of
DIAGNOSTIC_KEYS, in that order, then `task_error.<task>` per active task: a value nobody measured
(the MCAP writer has no middleware, no safety supervisor) is "".
"""

from __future__ import annotations

import numpy as np

from .conversions import set_time_ns, set_xyz, to_sequence
from .state_input import Invalid, JointMap, finite, stamp_ns
from .state_topics import COM, EFFORT_COMMANDS, JOINT_COMMANDS, STATE_STREAM_QOS, WORLD_FRAME

COMMAND_TYPES = ("sensor_msgs/msg/JointState", "std_msgs/msg/Float64MultiArray", "geometry_msgs/msg/PointStamped")
DIAGNOSTIC_TYPES = (
    "diagnostic_msgs/msg/DiagnosticArray",
    "diagnostic_msgs/msg/DiagnosticStatus",
    "diagnostic_msgs/msg/KeyValue",
)
DIAGNOSTIC_KEYS = (
    # the tick (controller/controller.py's Command and counters)
    "integral_mode",
    "velocity",
    "state_source",
    "qp_status",
    "qp_iterations",
    "solve_time_ms",
    "solve_time_ms_median",
    "qp_failures",
    "clipped_joints",
    "clip_ticks",
    "clipped_joints_total",
    "windup_ticks",
    "ticks",
    "lambda",
    "contacts",
    # the node's inputs
    "late_references",
    "task_manager_sync_expired",
    "rejected_inputs",
    "callback_errors",
    "state_pairing_drops",
    # the safety supervisor (controller/safety.py)
    "safety",
    "state_rejects",
    "last_state_reject",
    "untrusted_episodes",
    "stream_lost_episodes",
    "safe_commands",
    "qp_held_ticks",
    "qp_safe_episodes",
    "fall_detected",
    "cycle_time_ms_max",
    "cycle_time_ms_max_run",
    "skipped_ticks",
    # realtime: the measured state -> command delay and what it did to lambda
    "delay_ms_p99",
    "delay_ticks",
    "lambda_derated",
)
COMMAND_TOPICS = (JOINT_COMMANDS, EFFORT_COMMANDS, COM)


def command_messages(types, joint_names, tau, com, stamp_ns: int) -> tuple:
    """(JointState, Float64MultiArray, PointStamped) of one command; `types`: their classes."""
    JointState, Efforts, Point = types
    efforts = to_sequence(tau)
    joints = JointState(name=list(joint_names), effort=efforts)
    set_time_ns(joints.header.stamp, stamp_ns)
    point = Point()
    set_time_ns(point.header.stamp, stamp_ns)
    point.header.frame_id = WORLD_FRAME
    set_xyz(point.point, com)
    return joints, Efforts(data=efforts), point


def joint_command(msg, joints: JointMap, torque_limits: np.ndarray, effort_limit_factor: float):
    """(stamp, efforts in robot order), or Invalid."""
    stamp = stamp_ns(msg.header)
    perm = joints.permutation(msg.name)
    tau = finite(msg.effort, len(perm), "effort")[perm]
    over = np.flatnonzero(np.abs(tau) > effort_limit_factor * torque_limits)
    if over.size:
        j = int(over[0])
        raise Invalid(
            f"effort of {joints.joint_names[j]} {tau[j]:.4g} N m beyond {effort_limit_factor:g} times its limit"
        )
    return stamp, tau


class CommandOutput:
    """The node's command publishers (the state stream's QoS)."""

    def __init__(self, ros, node, joint_names):
        # through the package's codec, as the state stream (ros/state_topics.py StateOutput)
        self.types = tuple(ros.codec_message(t) for t in COMMAND_TYPES)
        qos = ros.qos_of(STATE_STREAM_QOS)
        self._pubs = tuple(
            ros.create_codec_publisher(node, t, topic, qos) for t, topic in zip(COMMAND_TYPES, COMMAND_TOPICS)
        )
        self.joint_names = tuple(joint_names)

    def send(self, tau, com, stamp_ns: int) -> tuple:
        """Publish a command; its messages (`publish` sends them again)."""
        messages = command_messages(self.types, self.joint_names, tau, com, stamp_ns)
        self.publish(messages)
        return messages

    def publish(self, messages: tuple) -> None:
        for pub, msg in zip(self._pubs, messages):
            pub.publish(msg)


class DiagnosticsOutput:
    """The node's /diagnostics publisher, a message every `period_ns` of sim time."""

    def __init__(self, ros, node, period_ns: int):
        self.types = tuple(ros.msgs.get(t) for t in DIAGNOSTIC_TYPES)
        self._pub = node.create_publisher(self.types[0], "/diagnostics", ros.QOS_STATE)
        self.period_ns = int(period_ns)
        self.next_ns: int | None = None

    def due(self, stamp_ns: int) -> bool:
        """Is a message due at `stamp_ns`? (If so the next one is a period later.) A stamp before the
        last message's is a new simulation: its first state has one at once."""
        if self.next_ns is not None and self.next_ns - self.period_ns <= stamp_ns < self.next_ns:
            return False
        self.next_ns = stamp_ns + self.period_ns
        return True

    def message(self, stamp_ns: int, values: dict, task_errors: dict, *, ok: bool, condition: str = ""):
        return diagnostics_msg(self.types, stamp_ns, values, task_errors, ok=ok, condition=condition)

    def publish(self, msg) -> None:
        self._pub.publish(msg)


def tick_values(controller, cmd) -> dict:
    """The diagnostics values of a step: `cmd` (a Command) of `controller` (a WholeBodyController)."""
    c = controller
    lam = c.integral.settings.lambda_for(c.mode)
    return {
        "integral_mode": c.mode,
        "qp_status": cmd.qp_status,
        "qp_iterations": cmd.qp_iterations,
        "solve_time_ms": f"{cmd.solve_time_s * 1e3:.3f}",
        "qp_failures": c.qp_failures,
        "clipped_joints": cmd.clipped,
        "clip_ticks": c.clip_ticks,
        "clipped_joints_total": c.clipped_joints_total,
        "windup_ticks": c.integral.windup_ticks,
        "ticks": c.ticks,
        "lambda": "" if lam is None else lam,
        "contacts": ",".join(n for n in c.soles if c.contact_state(n) == "active"),
    }


def diagnostics_msg(types, stamp_ns: int, values: dict, task_errors: dict, *, ok: bool, condition: str = ""):
    """The /diagnostics message; `values`: some of DIAGNOSTIC_KEYS (KeyError naming any other).

    Level OK; WARN when torques were clipped; ERROR when the QP failed, or with `condition` (the
    safety supervisor's: the safe command is out) as the message. Else the message is the QP's status."""
    Array, Status, KeyValue = types
    unknown = set(values) - _KEYS
    if unknown:
        raise KeyError(f"not a diagnostics key: {sorted(unknown)}")
    pairs = [(k, values.get(k, "")) for k in DIAGNOSTIC_KEYS]
    pairs += [(f"task_error.{task}", f"{e:.6f}") for task, e in task_errors.items()]
    level = Status.ERROR if condition or not ok else Status.WARN if values.get("clipped_joints") else Status.OK
    msg = Array()
    set_time_ns(msg.header.stamp, stamp_ns)
    msg.status = [
        Status(
            level=level,
            name="controller",
            message=condition or str(values.get("qp_status", "")),
            hardware_id="hrp_qp_control",
            values=[KeyValue(key=k, value=str(v)) for k, v in pairs],
        )
    ]
    return msg


_KEYS = frozenset(DIAGNOSTIC_KEYS)
