"""`sim_bridge` node: the MuJoCo simulator core on the topics of the contract (docs/architecture.md section 3).

Every control period it publishes /joint_states, /floating_base/odom, /foot_wrenches/<sole>, /tf
(world -> base_link, when tf2_msgs is installed) and /clock, all stamped with the sim time of the state, and it applies /joint_commands (efforts by
joint name) through the actuator model.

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
after it arrives. A simulator more than a period behind the wall clock drops the lag (counted as
an overrun) rather than running a burst of steps the controller cannot follow. Stale-command watchdog: when the applied command answers a
state older than `stale_periods` control periods (or none has arrived), the joints get the safe hold
of controller/safety.py instead, at every physics step on the simulator's own state: joint impedance
around the posture where the command went stale (full torque at `safe_full_torque_error` rad,
damping time `safe_damping_time`) on top of the last fresh command, torque-limited (a pure damping
lets the robot sag onto its knees within a second; never a silent hold of a stale torque); logged
once per stale episode, counted.

Commands are used whole or not at all (ros/controller_output.py joint_command): a stamp out of range, names that are not
exactly the robot's joints, an effort array of another length, a non-finite effort or one beyond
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

from .param_defs import SIM_BRIDGE_PARAMS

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

        self.ros, self.node, self.st = ros, node, st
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
        self.nj = self.desc.nj
        from hrp_qp_control.controller.safety import SafeHold
        from hrp_qp_control.ros.state_input import JointMap, Rejects

        self.rejects = Rejects()
        self.command_joints = JointMap(self.desc.joint_names)
        self.torque_limits = np.asarray(self.desc.torque_limits, dtype=float)
        self.safe_hold = SafeHold(
            self.torque_limits, float(self.cfg["safe_full_torque_error"]), float(self.cfg["safe_damping_time"])
        )

        msg = ros.msgs.get
        self.JointState, self.Odometry = msg("sensor_msgs/msg/JointState"), msg("nav_msgs/msg/Odometry")
        self.Wrench, self.Clock = msg("geometry_msgs/msg/WrenchStamped"), msg("rosgraph_msgs/msg/Clock")
        stream = ros.qos_of(st.STATE_STREAM_QOS)
        self.pub_joints = node.create_publisher(self.JointState, st.JOINT_STATES, stream)
        self.pub_odom = node.create_publisher(self.Odometry, st.ODOM, stream)
        self.pub_wrench = {
            s: node.create_publisher(self.Wrench, st.foot_wrench_topic(s), stream) for s in self.desc.soles
        }
        self.pub_clock = node.create_publisher(self.Clock, st.CLOCK, ros.QOS_CLOCK)
        try:
            TF, self.Transform = msg("tf2_msgs/msg/TFMessage"), msg("geometry_msgs/msg/TransformStamped")
            self.pub_tf, self._tf_msg = node.create_publisher(TF, st.TF, ros.qos_of(st.TF_QOS)), TF()
        except ImportError:  # a minimal ROS 2 without tf2_msgs: the rest of the contract is unaffected
            self.pub_tf = None
            self.log.info("tf2_msgs is not installed: /tf is not published")
        self.sub_cmd = node.create_subscription(self.JointState, st.JOINT_COMMANDS, self._on_command, ros.QOS_STATE)
        self._joints_msg, self._odom_msg, self._clock_msg = self.JointState(), self.Odometry(), self.Clock()
        self._wrench_msgs = {s: self.Wrench() for s in self.desc.soles}

        self.command_stamp: int | None = None  # stamp of the state the latest command answers
        self.command_tau = np.zeros(self.nj)
        self._sent: dict[int, float] = {}  # stamp -> wall time its state was published
        self.bad_commands = 0
        self.timeouts = 0
        self.stale_episodes = 0
        self.overruns = 0
        self.round_trips: list[float] = []
        self.tick = 0
        self.fell = False
        self.wall0, self.sim0 = time.perf_counter(), self.sim.mj_data.time  # reset when the run starts
        self.viewer = self._open_viewer() if self.cfg["viewer"] else None

    # -- topics -------------------------------------------------------------------------------
    def _on_command(self, msg):
        from hrp_qp_control.ros.controller_output import joint_command
        from hrp_qp_control.ros.state_input import Invalid

        try:
            stamp, tau = joint_command(
                msg, self.command_joints, self.torque_limits, float(self.cfg["effort_limit_factor"])
            )
        except Invalid as e:
            self.bad_commands += 1
            self.rejects.add("/joint_commands", e)
            self.log.error(
                f"/joint_commands rejected ({self.bad_commands} so far): {e}; the previous command stays",
                throttle_duration_sec=1.0,
            )
            return
        now = time.perf_counter()
        sent = self._sent.pop(stamp, None)
        if sent is not None:
            self.round_trips.append(now - sent)
        if self.command_stamp is None or stamp >= self.command_stamp:
            self.command_stamp, self.command_tau = stamp, tau

    def stamp_ns(self) -> int:
        return int(round(self.sim.mj_data.time * 1e9))

    def publish_state(self, stamp: int) -> None:
        st, s = self.st, self.sim.state()
        st.fill_joint_state(self._joints_msg, stamp, self.desc.joint_names, s.q[7:], s.v[6:], s.tau_applied)
        st.fill_odometry(self._odom_msg, stamp, s.base_pos, s.base_quat, s.base_lin_vel, s.base_ang_vel)
        for name, sole in self.desc.soles.items():
            st.fill_wrench(self._wrench_msgs[name], stamp, sole.center_site, s.sole_wrenches[name])
            self.pub_wrench[name].publish(self._wrench_msgs[name])
        self.pub_joints.publish(self._joints_msg)
        self.pub_odom.publish(self._odom_msg)
        if self.pub_tf is not None:
            self.pub_tf.publish(st.fill_tf_from_odometry(self._tf_msg, self.Transform, self._odom_msg))
        self.st.set_time_ns(self._clock_msg.clock, stamp)
        self.pub_clock.publish(self._clock_msg)
        if len(self._sent) > 1000:  # states never answered (realtime): forget the oldest
            self._sent.pop(min(self._sent))
        self._sent[stamp] = time.perf_counter()

    # -- running ------------------------------------------------------------------------------
    def wait_for_peers(self) -> bool:
        want = int(self.cfg["wait_for_subscribers"])
        ready = lambda: (
            self.pub_joints.get_subscription_count() >= want
            and self.pub_odom.get_subscription_count() >= want
            and self.sub_cmd.get_publisher_count() >= 1
        )
        while self.ros.ok():
            if self.ros.spin_until(self.node, ready, 5.0):
                return True
            self.log.info(
                f"waiting for {want} state subscriber(s) and a /joint_commands publisher "
                f"({self.pub_joints.get_subscription_count()} and {self.sub_cmd.get_publisher_count()} so far)"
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
            if not self.ros.spin_until(self.node, lambda: self.command_stamp == stamp, timeout):
                if not self.ros.ok():
                    break
                self.timeouts += 1
                self.log.warn(
                    f"lockstep: no command for the state at t = {stamp / 1e9:.3f} s within {timeout:g} s "
                    f"(timeout {self.timeouts}); holding the tick and publishing the state again"
                )
                continue
            self.sim.step(self.command_tau, self.steps)
            self._after_tick()

    def _run_realtime(self) -> None:
        rate = float(self.cfg["rate_factor"])
        stale_ns = int(self.cfg["stale_periods"]) * self.period_ns
        wall_per_step = self.physics_ns / 1e9 / rate
        next_wall = time.perf_counter()
        stale = False
        while not self.done():
            stamp = self.stamp_ns()
            self.publish_state(stamp)
            for i in range(self.steps):
                now_ns = stamp + i * self.physics_ns
                fresh = self.command_stamp is not None and now_ns - self.command_stamp <= stale_ns
                if fresh:
                    if stale:
                        self.log.info(
                            f"realtime: fresh command again at t = {now_ns / 1e9:.3f} s", throttle_duration_sec=1.0
                        )
                    tau = self.command_tau
                else:
                    s = self.sim.state()
                    if not stale:
                        self.stale_episodes += 1
                        self.safe_hold.engage(s.q[7:], self.command_tau)
                        self.log.warn(
                            f"realtime: command stale at t = {now_ns / 1e9:.3f} s (older than "
                            f"{int(self.cfg['stale_periods'])} periods; episode {self.stale_episodes}, "
                            "logged at most once a second); safe hold of this posture on the last "
                            "command until a fresh one arrives",
                            throttle_duration_sec=1.0,
                        )
                    tau = self.safe_hold(s.q[7:], s.v[6:])
                stale = not fresh
                self.sim.step(tau, 1)
                next_wall += wall_per_step
                late = time.perf_counter() - next_wall
                if late > self.period_ns / 1e9 / rate:
                    # more than a period behind the wall clock: re-anchor instead of bursting to catch up
                    self.overruns += 1
                    self.log.warn(
                        f"realtime: {late * 1e3:.1f} ms behind the wall clock at t = {now_ns / 1e9:.3f} s; "
                        "dropping the lag",
                        throttle_duration_sec=5.0,
                    )
                    next_wall = time.perf_counter()
                # commands arriving meanwhile take effect at the next physics step (zero-order hold)
                self.ros.spin_until(self.node, lambda: False, max(0.0, next_wall - time.perf_counter()))
            self._after_tick()

    def _after_tick(self) -> None:
        self.tick += 1
        if self.viewer is not None and self.viewer.is_running():
            self.viewer.sync()
        if not self.fell and self.sim.fallen():
            self.fell = True
            self.log.error(f"the robot fell at t = {self.sim.mj_data.time:.3f} s")

    def summary(self) -> str:
        wall = time.perf_counter() - self.wall0
        sim_s = self.sim.mj_data.time - self.sim0
        rt = np.array(self.round_trips) * 1e3
        late = int(np.count_nonzero(rt > self.period_ns / 1e6 / float(self.cfg["rate_factor"])))
        trip = (
            f"round trip state -> command median {np.median(rt):.3f} ms p99 {np.percentile(rt, 99):.3f} ms "
            f"max {rt.max():.3f} ms, {late} beyond the period ({rt.size} ticks)"
            if rt.size
            else "no command round trips"
        )
        return (
            f"stopped at t = {self.sim.mj_data.time:.3f} s after {self.tick} ticks ({self.mode}), "
            f"wall {wall:.2f} s, real-time factor {sim_s / wall if wall > 0 else 0.0:.3f}, "
            f"command timeouts {self.timeouts}, stale episodes {self.stale_episodes}, overruns {self.overruns}, "
            f"bad commands {self.bad_commands}, fell {self.fell}; {trip}"
        )

    def _open_viewer(self):
        import os

        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            self.log.warn("viewer: no display; running headless")
            return None
        import mujoco.viewer

        return mujoco.viewer.launch_passive(self.sim.mj_model, self.sim.mj_data)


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
