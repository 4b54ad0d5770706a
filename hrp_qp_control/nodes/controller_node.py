"""`controller` node: the whole-body QP with integral gains (controller/controller.py) on the contract topics.

Reads the state (ros/state_input.py; with state_source `estimated` the joints and the IMU, the
base estimated by nodes/base_estimate.py, never /floating_base/odom) and the task manager's
references and settings, applied at their stamps (ros/reference_input.py); publishes the commands,
/diagnostics every `diagnostics_period` of sim time (ros/controller_output.py) and
/controller/markers every `markers_period` (ros/view/markers.py). The safety supervisor (controller/safety.py) picks the QP's command or the safe one; in
lockstep a rejected state gets the safe command under its stamp (the simulator advances, no timeout).

mode `lockstep`: one controller step per received state; a repeated state (the simulator re-sends
it after a command timeout) is answered with the command already computed, never stepped twice.
While a task manager is matched, the state at t is stepped only once its sync heartbeat says
everything taking effect by t is published and those messages have arrived (at most
`task_manager_timeout` wall seconds, then logged and counted): two lockstep runs are then
identical whatever the machine load.
mode `realtime`: a 200 Hz timer on ROS time (sim time under use_sim_time) steps on the latest
state. A tick that finds no state newer than the last one stepped (the clock's message came in
before the state of its stamp) is owed: the next state to arrive is stepped on arrival, not
left for the next tick (which would skip it). A simulation's first state is stepped on arrival:
the simulator starts its clock once that command is in. The state -> command delay is measured and, with `derate_lambda`, lambda is lowered to what
that delay tolerates (controller/integral.py DelayDerating); the diagnostics say when and why.

A state stamp that goes back is a new simulation: what the task manager sent for the old one is
dropped (it follows the new one and publishes again), and the controller is reset to hold the state.
"""

from __future__ import annotations

import sys
import time
from collections import deque

import numpy as np

from hrp_qp_control.params.controller import CONTROLLER_NODE_PARAMS, descriptions, task_fields_help
from hrp_qp_control.ros.startup import node_params
from hrp_qp_control.runtime.determinism import reexec_with_aligned_heap
from hrp_qp_control.runtime.scheduling import checked_priority, node_loop

SUMMARY = "Whole-body QP torque controller with integral gains (Cisneros et al., IROS 2018)."
PARAMS_FILE, SECTION = "controller.yaml", "controller"
NODE_PARAMS = node_params(CONTROLLER_NODE_PARAMS)  # the node's own; the params file's are CONTROLLER_PARAMS
WATCH_PERIOD = 0.05  # wall s between two looks at the state stream's age when nothing arrives


class ControllerNode:
    def __init__(self, ros, node, values: dict):
        from hrp_qp_control.controller.config import ControllerConfig
        from hrp_qp_control.controller.controller import WholeBodyController
        from hrp_qp_control.controller.integral import DelayDerating
        from hrp_qp_control.controller.safety import SafetySettings, SafetySupervisor
        from hrp_qp_control.params.schema import build
        from hrp_qp_control.robot.description import RobotDescription
        from hrp_qp_control.robot.model import build_controller_model
        from hrp_qp_control.robot.velocity import velocity_source
        from hrp_qp_control.ros.controller_output import CommandOutput, DiagnosticsOutput
        from hrp_qp_control.ros.reference_input import ReferenceInput
        from hrp_qp_control.ros.startup import guarded
        from hrp_qp_control.ros.state_input import StateInput
        from hrp_qp_control.ros.view.markers import MarkerOutput

        from .base_estimate import BaseEstimate

        self.ros, self.node, self.log = ros, node, node.get_logger()
        own = CONTROLLER_NODE_PARAMS.read({k: values[k] for k in NODE_PARAMS})  # checked (ConfigError)
        self.mode = own["mode"]
        cfg = ControllerConfig.from_dict({k: v for k, v in values.items() if k not in NODE_PARAMS}, "controller")
        self.desc = desc = RobotDescription.load(cfg.robot)
        model = build_controller_model(desc, own["mass_error"], own["seed"])
        self.ctrl = WholeBodyController(desc, cfg, model)
        for task, why in self.ctrl.skipped_tasks.items():
            self.log.info(f"task {task} left out ({why})")
        if self.ctrl.contact_note:
            self.log.info(f"note: robot {self.desc.name}: {self.ctrl.contact_note}")
        self.velocity_name = own["velocity"]
        self.velocity = velocity_source(self.velocity_name, model)  # a stamp that goes back restarts it
        self.period_ns = int(round(cfg.period * 1e9))
        self.derate = own["derate_lambda"]
        self.thread_priority = checked_priority(own["thread_priority"])
        self.use_sim_time = bool(node.get_parameter("use_sim_time").value)
        realtime = self.mode == "realtime"
        estimated = cfg.state_source == "estimated"
        base = "imu" if estimated else "odometry"
        self.states = StateInput(desc, own["joint_range_tolerance"], own["max_joint_speed"], base)
        self.refs = ReferenceInput(self.ctrl, self.states.joints, self.period_ns, own["task_manager_timeout"], self.log)
        settings = build(SafetySettings, own)
        self.safety = SafetySupervisor(self.ctrl, desc, settings, self.period_ns, realtime, self.log)
        self.delays = DelayDerating(self.period_ns)
        self.lambda_config = cfg.integral.lambda_for(cfg.integral.mode)

        self.base = BaseEstimate(ros, node, self.ctrl) if estimated else None
        self.commands = CommandOutput(ros, node, desc.joint_names)
        self.diagnostics = DiagnosticsOutput(ros, node, int(round(own["diagnostics_period"] * 1e9)))
        self.markers = MarkerOutput(ros, node, self.ctrl, own["markers_period"], self.log)
        guard = lambda fn, what="": guarded(fn, self._callback_error, what)
        self.states.subscribe(ros, node, ros.QOS_STATE, self._arrived, guard)
        self.refs.subscribe(ros, node, guard, then=self._step_when_synced)
        if realtime:
            self.timer = node.create_timer(cfg.period, guard(self._on_timer))

        self.last_stamp: int | None = None  # of the last stepped state
        self._answer: tuple | None = None  # its command messages
        self.latest_state = None  # realtime: the newest state
        self.tick_owed = False  # realtime: the last tick found no new state to step
        self.waiting = None  # lockstep: the state held until the task manager's references are in
        self.callback_errors, self.last_error = 0, ""
        self.solve_ms: deque[float] = deque(maxlen=200)

    def _callback_error(self, error: str) -> None:
        self.callback_errors += 1
        self.last_error = error
        self.log.error(error, throttle_duration_sec=1.0)

    # -- inputs -----------------------------------------------------------------------------------
    def _arrived(self, arrival) -> None:
        if arrival.rejected is not None:
            return self._rejected(arrival)
        self.safety.heard(time.monotonic())
        if arrival.state is None:
            return
        if arrival.new_simulation:
            self.refs.forget()
        if self.mode == "lockstep":
            self.waiting = arrival.state
            self._step_when_synced()
        else:
            self.latest_state = arrival.state
            # owed, or a simulation's first (its simulator waits for it); never one stale at this node's time
            due = self.tick_owed or self.last_stamp is None or arrival.new_simulation
            if due and not self.safety.watch.stale(arrival.state.stamp, self.node.get_clock().now().nanoseconds):
                self.tick_owed = False
                self.step(arrival.state)

    def _rejected(self, arrival) -> None:
        if arrival.robot_mismatch:  # the node stops (exit 2)
            self.log.fatal(self.states.robot_mismatch)
        reason = arrival.rejected
        self.log.error(f"state rejected ({self.states.rejects.total} so far): {reason}", throttle_duration_sec=1.0)
        self.safety.rejected(reason)
        if self.mode == "lockstep" and arrival.stamp is not None:
            self._answer_safe(arrival.stamp)

    def _step_when_synced(self):
        """Lockstep: step the held state once the task manager's references for it are in."""
        state = self.waiting
        if state is None:
            return
        if state.stamp == self.last_stamp or self.refs.ready(state.stamp):
            self.waiting = None
            self.step(state)

    def _on_timer(self):
        now, latest = self.node.get_clock().now().nanoseconds, self.latest_state
        if self.safety.stale(None if latest is None else latest.stamp, now):
            if self.safety.last_valid is not None:
                self._answer_safe(self.safety.last_valid.stamp)
        elif latest is not None and latest.stamp != self.last_stamp:
            self.step(latest)
        else:  # owed when the state of this tick's time has not been stepped yet
            self.tick_owed = self.last_stamp is not None and self.last_stamp < now

    # -- the step and its outputs -----------------------------------------------------------------
    def step(self, state) -> None:
        stamp = state.stamp
        if stamp == self.last_stamp and self._answer is not None:
            return self.commands.publish(self._answer)
        state = self.velocity(state)
        restart = self.last_stamp is None or stamp < self.last_stamp
        if self.base is not None:
            state = self.base(state, restart)
        if restart:
            if self.last_stamp is not None:
                self.log.warn(f"state stamp went back to {stamp / 1e9:.3f} s: holding the new state")
            self.ctrl.reset(state)
            self.safety.restart()
            self.log.info(f"first state at t = {stamp / 1e9:.3f} s: holding it ({self.ctrl.mode} mode)")
        self.refs.apply_due(stamp, self.last_stamp)
        cmd = self.safety.step(state)
        self.last_stamp = stamp
        self.solve_ms.append(cmd.solve_time_s * 1e3)
        self._answer = self.commands.send(cmd.tau, cmd.com, stamp)
        self.markers.publish(cmd, stamp)
        if self.mode == "realtime" and self.use_sim_time:
            self.delays.add(self.node.get_clock().now().nanoseconds - stamp)
        self._report(cmd, stamp, derate=self.mode == "realtime")

    def _answer_safe(self, stamp: int) -> None:
        cmd = self.safety.safe_command(stamp)
        if cmd is not None:
            self.commands.send(cmd.tau, cmd.com, stamp)
            self._report(cmd, stamp)

    def _report(self, cmd, stamp: int, derate: bool = False) -> None:
        """/diagnostics every diagnostics_period of sim time (and, realtime, lambda derated first)."""
        if not self.diagnostics.due(stamp):
            return
        derated = self.delays.derate(self.ctrl) if derate and self.derate else None
        if derated:
            self.log.warn(derated)
        self.diagnostics.publish(self._diagnostics(cmd, stamp))

    def _diagnostics(self, cmd, stamp: int):
        from hrp_qp_control.ros.controller_output import tick_values

        values = {
            **tick_values(self.ctrl, cmd),
            "velocity": self.velocity_name,
            "state_source": self.ctrl.config.state_source,
            "solve_time_ms_median": f"{np.median(self.solve_ms):.3f}",
            "late_references": self.refs.late,
            "task_manager_sync_expired": self.refs.sync_expired,
            "rejected_inputs": self.refs.rejected,
            "callback_errors": self.callback_errors,
            "state_pairing_drops": self.states.pairing.dropped,
            **self.safety.values(self.states.rejects.total, self.states.rejects.last),
        }
        if self.mode == "realtime":
            values.update(self.delays.values(self.lambda_config))
        return self.diagnostics.message(stamp, values, cmd.task_errors, ok=cmd.ok, condition=self.safety.condition)

    # -- running ----------------------------------------------------------------------------------
    def spin(self) -> None:
        """ros.spin, with a look at the state stream's wall-clock age between callbacks."""
        while self.ros.ok() and self.states.robot_mismatch is None:
            self.ros.spin_once(self.node, timeout_sec=WATCH_PERIOD)
            if self.safety.poll(time.monotonic()):
                self.diagnostics.publish(self._diagnostics(self.safety.last_cmd, self.last_stamp or 0))

    def summary(self) -> str:
        c = self.ctrl
        return (
            f"stopped after {c.ticks} steps ({self.mode}, {c.mode}): QP failures {c.qp_failures}, clip ticks "
            f"{c.clip_ticks}, late references {self.refs.late}, task-manager sync expired {self.refs.sync_expired}, "
            f"rejected inputs {self.refs.rejected}, callback errors {self.callback_errors}; state rejects "
            f"{self.states.rejects.total}, {self.safety.summary()}"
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
            controller.spin()
        if controller.states.robot_mismatch is not None:
            return 2
        node.get_logger().info(controller.summary())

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
