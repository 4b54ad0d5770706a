"""`sim_bridge` node: the MuJoCo simulator core on the topics of the contract (docs/architecture.md section 3).

Every control period it publishes the state (ros/state_topics.py StateOutput: /joint_states,
/floating_base/odom, /imu/data, /foot_wrenches/<sole>, /tf, /clock, one stamp: the state's sim time;
/joint_states carries the encoders' positions, sim_bridge/sensors.py) and it
applies /joint_commands (efforts by joint name) through the actuator model.

mode `lockstep` (default): publish the state of tick k, then advance `control_period` only once
the command stamped k has arrived. If it has not arrived within `command_timeout` wall seconds the
timeout is logged and counted and the tick is HELD: physics does not advance, the same state is
published again and the wait goes on (the controller answers a repeated state with the command it
already computed). Sim time therefore never runs on a stale or missing command, and two runs with
the same inputs give the same trajectory whatever the machine load. Before the first tick the node
waits until `wait_for_subscribers` /joint_states readers (controller, task manager, ...) and a
/joint_commands writer are matched.

mode `realtime`: wall-clock pace (`rate_factor` sim seconds per wall second); at every physics step
the latest command is applied (zero-order hold), so a command takes effect at the physics step
after it arrives. sim_bridge/realtime.py decides the pace (more than a period behind the wall
clock: the lag is dropped, an overrun) and the stale-command watchdog: a command answering a state
older than `stale_periods` periods (or none) gives way to the safe hold of this posture
(`safe_full_torque_error`, `safe_damping_time`) on top of the last fresh command, logged once per
stale episode, counted. The run's clock starts once a command answers the first state (sent
again every control period), or after `command_timeout` without one; steps before the first
command are held the same way and logged once, but are not a stale episode (no command had
arrived to go stale): the summary gives the sim time of the first command instead.

Commands are used whole or not at all (ros/controller_output.py joint_command): a stamp out of
range, names that are not exactly the robot's joints, an effort array of another length, a non-finite effort or one beyond
`effort_limit_factor` times the joint's torque limit reject the message (counted, logged at most
once a second with the count); the previous command stays in force, for at most the stale-command
time in realtime; in lockstep the tick waits for a valid command (the timeout is reported).

At exit (SIGINT/SIGTERM) it logs the run's real-time factor, the command timeouts/stale episodes
and the state -> command round trip (publish of a state to arrival of its command, wall clock).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from hrp_qp_control.ros.startup import NodeParam
from hrp_qp_control.runtime.scheduling import checked_priority, node_loop

from .commands import CommandIntake
from .param_defs import SIM_BRIDGE_PARAMS
from .realtime import Pacer, StaleWatchdog

SUMMARY = "MuJoCo simulation of the torque-controlled humanoid (lockstep or realtime)."
PARAMS_FILE, SECTION = "sim_bridge.yaml", "sim_bridge"
# The parameters not in the params file (all are defined in SIM_BRIDGE_PARAMS).
NODE_PARAMS = {p.name: NodeParam(p.default, p.help()) for p in SIM_BRIDGE_PARAMS.params if not p.in_file}


class SimBridge:
    def __init__(self, ros, node, values: dict):
        from hrp_qp_control.robot.description import RobotDescription
        from hrp_qp_control.ros import state_topics as st

        from .params import sim_params_from_dict
        from .simulator import Simulator

        self.ros, self.node = ros, node
        self.log = node.get_logger()
        params = sim_params_from_dict(values)
        self.cfg = params.extra
        self.mode = self.cfg["mode"]
        self.thread_priority = checked_priority(self.cfg["thread_priority"])
        self.desc = RobotDescription.load(params.robot)
        self.sim = Simulator(self.desc, params)
        self.period_ns = int(round(self.cfg["control_period"] * 1e9))
        self.physics_ns = int(round(params.physics_dt * 1e9))
        self.steps = self.period_ns // self.physics_ns  # a whole number (the schema checks it)
        from hrp_qp_control.controller.safety import SafeHold

        limits = self.desc.torque_limits
        self.commands = CommandIntake(self.desc.joint_names, limits, self.cfg["effort_limit_factor"])
        hold = SafeHold(limits, float(self.cfg["safe_full_torque_error"]), float(self.cfg["safe_damping_time"]))

        self.output = st.StateOutput(ros, node, self.desc, self.log, bool(self.cfg["robot_model"]))
        self.sub_cmd = ros.create_codec_subscription(  # the package's codec, as the state stream's
            node, "sensor_msgs/msg/JointState", st.JOINT_COMMANDS, self._on_command, ros.QOS_STATE
        )
        rate = float(self.cfg["rate_factor"])
        self.pacer = Pacer(self.physics_ns / 1e9 / rate, self.period_ns / 1e9 / rate, time.perf_counter())
        self.watchdog = StaleWatchdog(int(self.cfg["stale_periods"]) * self.period_ns, hold)

        self.timeouts = 0
        self.tick = 0
        self.fell = False
        self.wall0, self.sim0 = time.perf_counter(), self.sim.mj_data.time  # reset when the run starts
        self.viewer = self.sim.open_viewer(self.log.warn) if self.cfg["viewer"] else None

    # -- topics -------------------------------------------------------------------------------
    def _on_command(self, msg):
        error = self.commands.take(msg, time.perf_counter())
        if error is not None:
            self.log.error(
                f"/joint_commands rejected ({self.commands.rejects.total} so far): {error}; the previous command stays",
                throttle_duration_sec=1.0,
            )

    def stamp_ns(self) -> int:
        return int(round(self.sim.mj_data.time * 1e9))

    def publish_state(self, stamp: int) -> None:
        s = self.sim.state()
        positions, imu = self.sim.measured_joint_positions(s.q[7:]), self.sim.imu_reading()
        self.output.publish(stamp, s.q, s.v, s.tau_applied, s.sole_wrenches, positions, imu)
        self.commands.sent(stamp, time.perf_counter())

    # -- running ------------------------------------------------------------------------------
    def wait_for_peers(self) -> bool:
        want = int(self.cfg["wait_for_subscribers"])
        ready = lambda: self.output.readers() >= want and self.sub_cmd.get_publisher_count() >= 1
        while self.ros.ok():
            if self.ros.spin_until(self.node, ready, 5.0):
                return True
            self.log.info(
                f"waiting for {want} state subscriber(s) and a /joint_commands publisher "
                f"({self.output.readers()} and {self.sub_cmd.get_publisher_count()} so far)"
            )
        return False

    def done(self) -> bool:
        limit = float(self.cfg["max_sim_time"])
        return not self.ros.ok() or (limit > 0 and self.sim.mj_data.time >= limit - 1e-9)

    def run(self) -> None:
        if not self.wait_for_peers():
            return
        self.log.info(
            f"running ({self.mode}): {self.desc.summary()}, control period {self.period_ns / 1e6:g} ms, "
            f"{self.steps} physics steps per period"
        )
        self.wall0 = time.perf_counter()
        self.sim0 = self.sim.mj_data.time
        (self._run_lockstep if self.mode == "lockstep" else self._run_realtime)()

    def _run_lockstep(self) -> None:
        timeout = float(self.cfg["command_timeout"])
        while not self.done():
            stamp = self.stamp_ns()
            self.publish_state(stamp)
            if not self.ros.spin_until(self.node, lambda stamp=stamp: self.commands.stamp == stamp, timeout):
                if not self.ros.ok():
                    break
                self.timeouts += 1
                self.log.warn(
                    f"lockstep: no command for the state at t = {stamp / 1e9:.3f} s within {timeout:g} s "
                    f"(timeout {self.timeouts}); holding the tick and publishing the state again"
                )
                continue
            self.sim.step(self.commands.tau, self.steps)
            self._after_tick()

    def _await_first_command(self) -> None:
        """Realtime starts once a command answers the first state (sent again every control period),
        or after `command_timeout` without one (then held until one comes)."""
        stamp, timeout = self.stamp_ns(), float(self.cfg["command_timeout"])
        deadline = time.perf_counter() + timeout
        while self.ros.ok() and time.perf_counter() < deadline:
            self.publish_state(stamp)
            answered = lambda: self.commands.stamp == stamp
            if self.ros.spin_until(self.node, answered, min(self.period_ns * 1e-9, deadline - time.perf_counter())):
                return
        self.log.warn(f"realtime: no command answered the first state within {timeout:g} s; starting held")

    def _run_realtime(self) -> None:
        self._await_first_command()
        self.wall0 = time.perf_counter()
        self.pacer.restart(self.wall0)
        while not self.done():
            stamp = self.stamp_ns()
            self.publish_state(stamp)
            for i in range(self.steps):
                now_ns = stamp + i * self.physics_ns
                tau, event = self.watchdog.torque(now_ns, self.commands.stamp, self.commands.tau, self._joints)
                if event == "waiting":
                    self.log.info(
                        f"realtime: no command yet at t = {now_ns / 1e9:.3f} s; safe hold of this posture until the first"
                    )
                elif event == "stale":
                    self.log.warn(
                        f"realtime: command stale at t = {now_ns / 1e9:.3f} s (older than "
                        f"{int(self.cfg['stale_periods'])} periods; episode {self.watchdog.episodes}, "
                        "logged at most once a second); safe hold of this posture on the last "
                        "command until a fresh one arrives",
                        throttle_duration_sec=1.0,
                    )
                elif event == "fresh":
                    first = self.watchdog.first_command_ns == now_ns
                    self.log.info(
                        f"realtime: {'first' if first else 'fresh'} command {'' if first else 'again '}at t = "
                        f"{now_ns / 1e9:.3f} s",
                        throttle_duration_sec=1.0,
                    )
                self.sim.step(tau, 1)
                lag = self.pacer.advance(time.perf_counter())
                if lag is not None:
                    self.log.warn(
                        f"realtime: {lag * 1e3:.1f} ms behind the wall clock at t = {now_ns / 1e9:.3f} s; "
                        "dropping the lag",
                        throttle_duration_sec=5.0,
                    )
                # commands arriving meanwhile take effect at the next physics step (zero-order hold)
                self.ros.spin_until(self.node, lambda: False, self.pacer.wait(time.perf_counter()))
            self._after_tick()

    def _joints(self) -> tuple[np.ndarray, np.ndarray]:
        s = self.sim.state()
        return s.q[7:], s.v[6:]

    def _after_tick(self) -> None:
        self.tick += 1
        if self.viewer is not None and self.viewer.is_running():
            self.viewer.sync()
        if not self.fell and self.sim.fallen():
            self.fell = True
            self.log.error(f"the robot fell at t = {self.sim.mj_data.time:.3f} s")

    def _first_command(self) -> str:
        if self.mode != "realtime":
            return ""
        first = self.watchdog.first_command_ns
        if first is None:
            return " (no command arrived)"
        return f" (first command at t = {first / 1e9:.3f} s, {self.watchdog.waiting_steps} steps held before it)"

    def summary(self) -> str:
        wall = time.perf_counter() - self.wall0
        sim_s = self.sim.mj_data.time - self.sim0
        trip = self.commands.round_trip_note(self.period_ns / 1e9 / float(self.cfg["rate_factor"]))
        return (
            f"stopped at t = {self.sim.mj_data.time:.3f} s after {self.tick} ticks ({self.mode}), "
            f"wall {wall:.2f} s, real-time factor {sim_s / wall if wall > 0 else 0.0:.3f}, "
            f"command timeouts {self.timeouts}, stale episodes {self.watchdog.episodes}{self._first_command()}, "
            f"overruns {self.pacer.overruns}, bad commands {self.commands.rejects.total}, fell {self.fell}; {trip}"
        )


def main(argv: list[str] | None = None) -> int:
    from hrp_qp_control.ros.startup import run_node

    def run(ros, node, bridge):
        # the viewer's rendering thread must not run at a real-time priority
        try:
            with node_loop(
                node.get_logger().warn, bridge.mode == "realtime" and bridge.viewer is None, bridge.thread_priority
            ):
                bridge.run()
        finally:
            node.get_logger().info(bridge.summary())
            if bridge.viewer is not None:
                bridge.viewer.close()

    return run_node(
        "sim_bridge",
        SUMMARY,
        __doc__,
        PARAMS_FILE,
        SECTION,
        NODE_PARAMS,
        SimBridge,
        run,
        argv,
        descriptions={p.name: p.help() for p in SIM_BRIDGE_PARAMS.params},
    )


if __name__ == "__main__":
    sys.exit(main())
