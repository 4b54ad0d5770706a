"""`controller` node: the whole-body QP with integral gains (controller/controller.py) on the contract topics.

Subscribes /joint_states + /floating_base/odom (paired by stamp) and the task manager's references
and settings (ros/reference_topics.py); publishes /joint_commands (header.stamp = the answered
state's stamp), /effort_controller/commands (Float64MultiArray, same efforts), /controller/com
(PointStamped, frame `world`, the CoM of the controller's model at the measured state) and
/diagnostics (DiagnosticArray, every `diagnostics_period` of sim time).

mode `lockstep`: one controller step per received state; a repeated state (the simulator re-sends
it after a command timeout) is answered with the command already computed, never stepped twice.
mode `realtime`: a 200 Hz timer on ROS time (sim time under use_sim_time) steps on the latest
state. The state -> command delay is measured (ROS time at publish minus the state's stamp) and,
with `derate_lambda`, lambda is lowered to what that delay tolerates: with the error recursion
s_{k+1} = s_k - lambda T s_{k-d} (d ticks of delay; the simulator applies a command at the
physics step after it arrives, so d >= 1 in realtime) stability needs lambda T < 2 sin(pi / (2 (2d + 1)));
half of that bound is used, which is the paper's lambda T = 1 at d = 0 and lambda = 100 at d = 1.
Diagnostics say when and why lambda was derated.

References and settings take effect at their stamp (sim time), before the step of the first state
at or after it, so lockstep runs are repeatable; one arriving after its stamp is applied at once
and counted as late in the diagnostics. In lockstep, while a task manager is matched, the state
at t is stepped only once its sync heartbeat says everything taking effect by t is published and
those messages have arrived (at most `task_manager_timeout` wall seconds, then logged and counted):
two lockstep runs are then identical whatever the machine load.

A state stamp that goes back is a new simulation. On its first state the controller drops the
references and settings still pending (timed on the old simulation, they would act at those times
on the new one), its record of the settings seen, so that the task manager's, which follows the new
simulation and re-publishes its settings with every update, are taken again, and the task
manager's heartbeat (lockstep waits for the new timeline's); the step of that state resets the
controller, which holds the new state.
"""

from __future__ import annotations

import math
import sys
import time
from collections import deque
from dataclasses import replace

import numpy as np

from hrp_qp_control.params.controller import descriptions, task_fields_help
from hrp_qp_control.params.schema import Param, Schema
from hrp_qp_control.runtime.determinism import reexec_with_aligned_heap
from .controller_safety import SAFETY_PARAMS, ControllerSafety
from hrp_qp_control.ros.node_params import NodeParam
from hrp_qp_control.runtime.scheduling import PRIORITY_HELP, checked_priority, node_loop

SUMMARY = "Whole-body QP torque controller with integral gains (Cisneros et al., IROS 2018)."
PARAMS_FILE, SECTION = "controller.yaml", "controller"
# The node's own parameters (not in the params file; the controller's are CONTROLLER_PARAMS).
CONTROLLER_NODE_PARAMS = Schema(
    node="controller",
    header="",
    params=(
        Param(
            "mode",
            "lockstep",
            "lockstep (one step per state) | realtime (timer on ROS time)",
            choices=("lockstep", "realtime"),
            in_file=False,
        ),
        Param(
            "mass_error",
            0.10,
            "link-mass error of the controller's model (fraction, seeded)",
            low=0.0,
            below=1.0,
            in_file=False,
        ),
        Param("seed", 0, "seed of the link-mass error", low=0, in_file=False),
        Param("diagnostics_period", 0.1, "sim time between /diagnostics messages", "s", positive=True, in_file=False),
        Param(
            "velocity",
            "measured",
            "the controller's alpha: measured (the state's velocity) | finite_difference "
            "(backward difference of the measured configuration over the time since the "
            "previous state, as the paper)",
            in_file=False,
        ),
        Param("derate_lambda", True, "realtime: lower lambda to what the measured delay tolerates", in_file=False),
        Param("thread_priority", 50, PRIORITY_HELP, in_file=False),
        *(replace(p, in_file=False) for p in SAFETY_PARAMS),
        Param(
            "task_manager_timeout",
            0.5,
            "lockstep: wall s to wait for a matched task manager's sync before stepping without it (logged, counted)",
            "s",
            positive=True,
            in_file=False,
        ),
    ),
)
NODE_PARAMS = {p.name: NodeParam(p.default, p.help()) for p in CONTROLLER_NODE_PARAMS.params}
REFERENCE_QOS_DEPTH = 100
SETTINGS_QOS_DEPTH = 20


def tolerated_lambda(delay_ticks: int, period: float) -> float:
    """Half the stability bound of s_{k+1} = s_k - lambda T s_{k-d}: sin(pi / (2 (2d + 1))) / T."""
    return math.sin(math.pi / (2 * (2 * delay_ticks + 1))) / period


class ControllerNode:
    def __init__(self, ros, node, values: dict):
        from hrp_qp_control.controller.controller import WholeBodyController
        from hrp_qp_control.controller.config import ControllerConfig
        from hrp_qp_control.robot.model import build_controller_model
        from hrp_qp_control.robot.description import RobotDescription
        from hrp_qp_control.robot.velocity import velocity_source
        from hrp_qp_control.ros import reference_topics as rt
        from hrp_qp_control.ros import state_topics as st

        self.ros, self.node, self.st, self.rt = ros, node, st, rt
        self.log = node.get_logger()
        own = CONTROLLER_NODE_PARAMS.read({k: values[k] for k in NODE_PARAMS})  # checked (ConfigError)
        self.mode = own["mode"]
        cfg = ControllerConfig.from_dict({k: v for k, v in values.items() if k not in NODE_PARAMS}, "controller")
        cfg.failure_hold_ticks = int(own["qp_hold_ticks"])  # the node's value (ControllerSafety checks it)
        self.desc = RobotDescription.load(cfg.robot)
        model = build_controller_model(self.desc, float(own["mass_error"]), int(own["seed"]))
        self.ctrl = WholeBodyController(self.desc, cfg, model)
        for task, why in self.ctrl.skipped_tasks.items():
            self.log.info(f"task {task} left out ({why})")
        if self.ctrl.contact_note:
            self.log.info(f"note: robot {self.desc.name}: {self.ctrl.contact_note}")
        self.velocity_name = own["velocity"]
        self.velocity = velocity_source(self.velocity_name, model)  # a stamp that goes back restarts it
        self.period_ns = int(round(cfg.period * 1e9))
        self.diag_ns = int(round(float(own["diagnostics_period"]) * 1e9))
        self.derate = bool(own["derate_lambda"])
        self.thread_priority = checked_priority(own["thread_priority"])
        self.use_sim_time = bool(node.get_parameter("use_sim_time").value)
        self.order = st.JointOrder(self.desc.joint_names)
        self.pairing = st.StatePairing()

        msg = ros.msgs.get
        JointState, Odometry = msg("sensor_msgs/msg/JointState"), msg("nav_msgs/msg/Odometry")
        self.Float64MultiArray, self.PointStamped = (
            msg("std_msgs/msg/Float64MultiArray"),
            msg("geometry_msgs/msg/PointStamped"),
        )
        self.Diag = (
            msg("diagnostic_msgs/msg/DiagnosticArray"),
            msg("diagnostic_msgs/msg/DiagnosticStatus"),
            msg("diagnostic_msgs/msg/KeyValue"),
        )
        self.JointState = JointState
        stream = ros.qos_of(st.STATE_STREAM_QOS)
        self.pub_cmd = node.create_publisher(JointState, st.JOINT_COMMANDS, stream)
        self.pub_effort = node.create_publisher(self.Float64MultiArray, st.EFFORT_COMMANDS, stream)
        self.pub_com = node.create_publisher(self.PointStamped, st.COM, stream)
        self.pub_diag = node.create_publisher(self.Diag[0], "/diagnostics", ros.QOS_STATE)
        node.create_subscription(JointState, st.JOINT_STATES, self._guard(self._on_joints), ros.QOS_STATE)
        node.create_subscription(Odometry, st.ODOM, self._guard(self._on_odom), ros.QOS_STATE)
        ref_qos = ros.qos_of(ros.QosSpec(reliable=True, depth=REFERENCE_QOS_DEPTH))
        node.create_subscription(
            msg("trajectory_msgs/msg/MultiDOFJointTrajectory"),
            rt.CARTESIAN_REFERENCE,
            self._guard(self._on_cartesian),
            ref_qos,
        )
        node.create_subscription(
            msg("trajectory_msgs/msg/JointTrajectory"), rt.POSTURE_REFERENCE, self._guard(self._on_posture), ref_qos
        )
        self.sub_settings = node.create_subscription(
            self.Diag[0],
            rt.TASK_SETTINGS,
            self._guard(self._on_settings),
            ros.qos_of(ros.QosSpec(reliable=True, depth=SETTINGS_QOS_DEPTH, transient_local=True)),
        )
        if self.mode == "realtime":
            self.timer = node.create_timer(cfg.period, self._guard(self._on_timer))

        self.started = False
        self.last_stamp: int | None = None  # of the last stepped state
        self.paired_stamp: int | None = None  # of the last paired state
        self.latest_state = None
        self._cmd_msgs = None
        self._pending: list[tuple] = []  # (stamp, settings first, arrival order, what, apply)
        self._seq = 0
        self._settings_seen: dict[tuple, int] = {}
        self.late = 0
        self.rejected_inputs = 0
        self.callback_errors = 0
        self.last_error = ""
        self.next_diag: int | None = None
        self.solve_ms = deque(maxlen=200)
        self.delays_ns = deque(maxlen=200)
        self.lambda_config = self._lambda()
        self.derated_for: int | None = None
        self.last_cmd = None
        self.safety = ControllerSafety(self, own)  # validation, stale/lost stream, QP failure, fall
        self.sync = None  # the task manager's latest heartbeat (reference_topics.Sync)
        self.received_cartesian = self.received_posture = 0
        self.waiting = None  # lockstep: the state held until the task manager's references are in
        self.wait_since: float | None = None
        self.tm_timeout = float(own["task_manager_timeout"])
        self.sync_expired = 0

    def _guard(self, fn):
        """A callback that logs and counts its errors instead of killing the node."""

        def call(*args):
            try:
                fn(*args)
            except Exception as e:  # noqa: BLE001 - a bad message must never stop the controller
                self.callback_errors += 1
                self.last_error = f"{fn.__name__}: {type(e).__name__}: {e}"
                self.log.error(self.last_error, throttle_duration_sec=1.0)

        call.__name__ = fn.__name__
        return call

    # -- state --------------------------------------------------------------------------------
    def _on_joints(self, msg):
        if self.safety.accept(self.st.JOINT_STATES, msg):
            self._paired(self.pairing.add_joints(msg))

    def _on_odom(self, msg):
        if self.safety.accept(self.st.ODOM, msg):
            self._paired(self.pairing.add_odom(msg))

    def _paired(self, pair):
        if pair is None:
            return
        state = self.st.robot_state(*pair, self.order)
        if self.paired_stamp is not None and state.stamp < self.paired_stamp:
            self._forget_old_timeline()
        self.paired_stamp = state.stamp
        if self.mode == "lockstep":
            self.waiting = state
            self._step_when_synced()
        else:
            self.latest_state = state

    def _forget_old_timeline(self) -> None:
        """At a new simulation's first state: what arrived before it was timed on the old one (the task
        manager sees the same state and only then publishes for the new timeline)."""
        self._pending.clear()
        self._settings_seen.clear()
        self.sync = None

    def _synced(self, stamp: int) -> bool:
        """Everything the task manager makes take effect by `stamp` has arrived (or there is no task manager)."""
        if self.sub_settings.get_publisher_count() == 0:
            return True
        s = self.sync
        return (
            s is not None
            and s.final_until_ns >= stamp
            and self.received_cartesian >= s.cartesian_references
            and self.received_posture >= s.posture_references
        )

    def _step_when_synced(self):
        """Lockstep: step the held state once synced; after task_manager_timeout (checked whenever a
        message arrives, e.g. the simulator re-sending the state) step anyway, logged and counted."""
        state = self.waiting
        if state is None:
            return
        if state.stamp != self.last_stamp and not self._synced(state.stamp):
            now = time.monotonic()
            if self.wait_since is None:
                self.wait_since = now
            if now - self.wait_since <= self.tm_timeout:
                return
            self.sync_expired += 1
            self.log.warn(
                f"no task-manager sync for t = {state.stamp / 1e9:.3f} s within {self.tm_timeout:g} s: "
                f"stepping without it (expired {self.sync_expired})",
                throttle_duration_sec=1.0,
            )
        self.waiting, self.wait_since = None, None
        self.step(state)

    def _on_timer(self):
        if self.safety.stale(self.node.get_clock().now().nanoseconds):
            return
        if self.latest_state is not None and self.latest_state.stamp != self.last_stamp:
            self.step(self.latest_state)

    def step(self, state) -> None:
        stamp = state.stamp
        if self.last_stamp is not None and stamp == self.last_stamp and self._cmd_msgs is not None:
            self._publish(*self._cmd_msgs)
            return
        state = self.velocity(state)
        if not self.started or (self.last_stamp is not None and stamp < self.last_stamp):
            if self.started:
                self.log.warn(f"state stamp went back to {stamp / 1e9:.3f} s: holding the new state")
            self.ctrl.reset(state)
            self.safety.restart()
            self.started = True
            self.log.info(f"first state at t = {stamp / 1e9:.3f} s: holding it ({self.ctrl.mode} mode)")
        self._apply_due(stamp)
        cmd = self.safety.step(state)
        self.last_stamp, self.last_cmd = stamp, cmd
        self.solve_ms.append(cmd.solve_time_s * 1e3)
        self._cmd_msgs = self._command_msgs(cmd, stamp)
        self._publish(*self._cmd_msgs)
        if self.mode == "realtime" and self.use_sim_time:
            self.delays_ns.append(self.node.get_clock().now().nanoseconds - stamp)
        if self.next_diag is None or stamp >= self.next_diag:
            self.next_diag = stamp + self.diag_ns
            if self.mode == "realtime":
                self._derate()
            self.pub_diag.publish(self._diagnostics(cmd, stamp))

    def _command_msgs(self, cmd, stamp):
        st = self.st
        tau = cmd.tau.tolist()
        jmsg = self.JointState(name=list(self.desc.joint_names), effort=tau)
        st.set_time_ns(jmsg.header.stamp, stamp)
        emsg = self.Float64MultiArray(data=tau)
        cmsg = self.PointStamped()
        st.set_time_ns(cmsg.header.stamp, stamp)
        cmsg.header.frame_id = st.WORLD_FRAME
        st.set_xyz(cmsg.point, cmd.com)
        return jmsg, emsg, cmsg

    def _publish(self, jmsg, emsg, cmsg):
        self.pub_cmd.publish(jmsg)
        self.pub_effort.publish(emsg)
        self.pub_com.publish(cmsg)

    # -- references and settings ---------------------------------------------------------------
    def _schedule(self, stamp: int, what: str, apply, settings: bool = False) -> None:
        """At one stamp, settings go before references, in arrival order within each: the task
        manager switches a contact (the controller then holds the foot) before it sends the foot's
        trajectory, and that order must survive two topics' independent delivery."""
        self._seq += 1
        self._pending.append((stamp, 0 if settings else 1, self._seq, what, apply))
        self._pending.sort(key=lambda p: p[:3])

    def _apply_due(self, stamp: int) -> None:
        while self._pending and self._pending[0][0] <= stamp:
            due, _, _, what, apply = self._pending.pop(0)
            if due < stamp and self.last_stamp is not None and due <= self.last_stamp:
                self.late += 1
                self.log.warn(f"{what} for t = {due / 1e9:.3f} s applied late, at t = {stamp / 1e9:.3f} s")
            try:
                apply()
            except (KeyError, ValueError) as e:
                self.rejected_inputs += 1
                self.log.error(f"{what}: {e}")

    def _reject(self, what: str, reason) -> None:
        self.rejected_inputs += 1
        self.log.error(f"{what} rejected: {reason}")

    def _on_cartesian(self, msg):
        self.received_cartesian += 1
        self._on_cartesian_reference(msg)
        self._step_when_synced()

    def _on_cartesian_reference(self, msg):
        try:
            task, ref = self.rt.decode_cartesian_reference(msg, self.period_ns)
        except ValueError as e:
            return self._reject("cartesian reference", e)
        if task not in self.ctrl.tasks or task == "posture":
            return self._reject("cartesian reference", f"unknown task '{task}'")
        self._schedule(ref.t0_ns, f"{task} reference", lambda: self.ctrl.set_reference(task, ref))

    def _on_posture(self, msg):
        self.received_posture += 1
        self._on_posture_reference(msg)
        self._step_when_synced()

    def _on_posture_reference(self, msg):
        try:
            ref = self.rt.decode_posture_reference(msg, self.order, self.period_ns)
        except (ValueError, KeyError) as e:
            return self._reject("posture reference", e)
        self._schedule(ref.t0_ns, "posture reference", lambda: self.ctrl.set_reference("posture", ref))

    def _on_settings(self, msg):
        self._on_settings_message(msg)
        self._step_when_synced()

    def _on_settings_message(self, msg):
        try:
            settings, sync = self.rt.decode_settings(msg)
        except ValueError as e:
            return self._reject("task settings", e)
        if sync is not None and (self.sync is None or sync.final_until_ns >= self.sync.final_until_ns):
            self.sync = sync
        for s in settings:
            if self._settings_seen.get(s.key, -1) >= s.stamp_ns:
                continue
            self._settings_seen[s.key] = s.stamp_ns
            self._schedule(s.stamp_ns, f"{s.kind} {s.name}", self._setter(s), settings=True)

    def _setter(self, s):
        c = self.ctrl
        if s.kind == "contact":
            return lambda: c.set_contact(s.name, s.value("active"), t=s.stamp_ns * 1e-9)
        if s.kind == "gains":
            return lambda: c.set_task_gains(s.name, s.value("kp"), s.value("kv"))
        return lambda: c.set_task_weight(s.name, s.value("weight"))

    # -- realtime delay, diagnostics -------------------------------------------------------------
    def _lambda(self) -> float | None:
        s = self.ctrl.integral.settings
        return {"passivity": s.lambda_passivity, "decoupled": s.lambda_decoupled}.get(self.ctrl.mode)

    def delay_ticks(self) -> int | None:
        """Ticks between a state and the physics step its command first acts on (realtime)."""
        if not self.delays_ns:
            return None
        return int(np.percentile(self.delays_ns, 99) // self.period_ns) + 1

    def _derate(self) -> None:
        d, lam = self.delay_ticks(), self._lambda()
        if not self.derate or d is None or lam is None:
            return
        bound = tolerated_lambda(d, self.period_ns * 1e-9)
        if lam > bound + 1e-9:
            self.ctrl.set_integral_lambda(bound)
            self.derated_for = d
            self.log.warn(f"measured state -> command delay of {d} tick(s): lambda derated from {lam:g} to {bound:g}")

    def _diagnostics(self, cmd, stamp):
        Array, Status, KeyValue = self.Diag
        ctrl = self.ctrl
        level = Status.OK if cmd.ok and not cmd.clipped else (Status.WARN if cmd.ok else Status.ERROR)
        level, message = self.safety.level(level, cmd.qp_status, Status)
        values = {
            "integral_mode": ctrl.mode,
            "velocity": self.velocity_name,
            "qp_status": cmd.qp_status,
            "qp_iterations": cmd.qp_iterations,
            "solve_time_ms": f"{cmd.solve_time_s * 1e3:.3f}",
            "solve_time_ms_median": f"{np.median(self.solve_ms):.3f}",
            "qp_failures": ctrl.qp_failures,
            "clipped_joints": cmd.clipped,
            "clip_ticks": ctrl.clip_ticks,
            "clipped_joints_total": ctrl.clipped_joints_total,
            "windup_ticks": ctrl.integral.windup_ticks,
            "ticks": ctrl.ticks,
            "lambda": self._lambda() if self._lambda() is not None else "",
            "late_references": self.late,
            "task_manager_sync_expired": self.sync_expired,
            "rejected_inputs": self.rejected_inputs,
            "callback_errors": self.callback_errors,
            "state_pairing_drops": self.pairing.dropped,
            "contacts": ",".join(n for n in ctrl.soles if ctrl.contact_state(n) == "active"),
        }
        values.update(self.safety.values())
        values.update({f"task_error.{k}": f"{v:.6f}" for k, v in cmd.task_errors.items()})
        if self.mode == "realtime":
            d = self.delay_ticks()
            values["delay_ms_p99"] = f"{np.percentile(self.delays_ns, 99) / 1e6:.3f}" if self.delays_ns else ""
            values["delay_ticks"] = "" if d is None else d
            values["lambda_derated"] = (
                f"from {self.lambda_config:g} for a {self.derated_for}-tick delay"
                if self.derated_for is not None
                else "no"
            )
        msg = Array()
        self.st.set_time_ns(msg.header.stamp, stamp)
        msg.status = [
            Status(
                level=level,
                name="controller",
                message=message,
                hardware_id="hrp_qp_control",
                values=[KeyValue(key=k, value=str(v)) for k, v in values.items()],
            )
        ]
        return msg

    def summary(self) -> str:
        return (
            f"stopped after {self.ctrl.ticks} steps ({self.mode}, {self.ctrl.mode}): QP failures "
            f"{self.ctrl.qp_failures}, clip ticks {self.ctrl.clip_ticks}, late references {self.late}, "
            f"task-manager sync expired {self.sync_expired}, "
            f"rejected inputs {self.rejected_inputs}, callback errors {self.callback_errors}"
        )


def main(argv: list[str] | None = None) -> int:
    if argv is None:  # the process's entry point (console script, python -m, ros2 run/launch)
        reexec_with_aligned_heap()
    from hrp_qp_control.ros.startup import run_node

    def run(ros, node, controller):
        with node_loop(node.get_logger().warn, controller.mode == "realtime", controller.thread_priority):
            node.get_logger().info(
                f"ready ({controller.mode}, integral mode {controller.ctrl.mode}): {controller.desc.summary()}"
            )
            controller.safety.spin(ros)
        if controller.safety.robot_mismatch is not None:
            return 2
        node.get_logger().info(controller.summary() + "; " + controller.safety.summary())

    return run_node(
        "controller",
        SUMMARY,
        __doc__,
        PARAMS_FILE,
        SECTION,
        NODE_PARAMS,
        ControllerNode,
        run,
        argv,
        descriptions=descriptions(),
        help_notes=task_fields_help(),
    )


if __name__ == "__main__":
    sys.exit(main())
