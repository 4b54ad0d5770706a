"""The controller node's safety supervisor: which command goes out, the QP's or the safe one.

- Every /joint_states and /floating_base/odom message is validated whole (ros/validation.py); a
  rejected one is counted and logged (at most once a second, with the count) and makes the state
  stream untrusted. So does, in realtime, a latest state older than `stale_periods` periods of ROS
  time. While untrusted the node publishes the safe command (controller/safety.py SafeHold: joint
  impedance around the posture of the last valid state, on the last command, torque-limited; its
  feedback uses the latest valid state) and its diagnostics are ERROR. In lockstep a rejected state
  is answered with the safe command under the rejected message's stamp, so the simulator advances
  under it rather than timing out. `resume_states` valid fresh states in a row make the stream
  trusted again: the integral term is reset (alpha_r <- alpha) and the QP drives from that state on.
- Hand-back (stream trusted again, QP solving again): bumpless. The difference between the last
  safe command and the QP's first one is added to the QP's torques and faded out linearly over
  `resume_blend_ticks`, so the torque is continuous (the QP answers a posture that drifted under the
  safe command, with its integral term just reset; that difference is a few percent of the limits).
- QP failure: the core answers the first `qp_hold_ticks` failures in a row with the previous
  feasible solution shifted to the current tick; then the node publishes the safe command until the
  QP solves again. Counted in the diagnostics (qp_failures, qp_held_ticks, qp_safe_episodes).
- Fall (base below the robot description's min_base_height or tilted beyond max_tilt_deg): the safe
  command from then on, logged once; latched until the state stream restarts (a new simulation).
- Lost stream: no valid state message for `stream_timeout` wall seconds (the simulator died, the
  network went away): logged once, ERROR diagnostics every second of wall time while it lasts. In
  realtime the stream is then untrusted and resumes as above; in lockstep (the simulator does not
  advance without our command, so nothing runs unattended) it is only reported, which keeps lockstep
  runs identical whatever the machine load. A new simulation's first state restarts everything.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from hrp_qp_control.params.controller import CONTROLLER_PARAMS
from hrp_qp_control.params.schema import Param
from hrp_qp_control.controller.safety import FallLatch, SafeHold, StateWatch
from hrp_qp_control.ros import validation as val

SAFETY_PARAMS = (  # the controller node's (controller_node.CONTROLLER_NODE_PARAMS)
    Param("stale_periods", 4, "realtime: a latest state older than this many periods of ROS time is stale", low=1),
    Param("resume_states", 3, "valid fresh states in a row before the QP drives again", low=1),
    Param(
        "stream_timeout",
        0.5,
        "wall s without a valid state message before the state stream is reported lost (realtime: also untrusted)",
        "s",
        positive=True,
    ),
    Param("resume_blend_ticks", 10, "ticks over which the safe command's torque fades into the QP's", low=0),
    Param(
        "qp_hold_ticks",
        5,
        "the node's failure_hold_ticks: " + CONTROLLER_PARAMS["failure_hold_ticks"].description,
        low=0,
    ),
    Param(
        "safe_full_torque_error",
        0.1,
        "safe command: posture error that gives a joint its full torque",
        "rad",
        positive=True,
    ),
    Param("safe_damping_time", 0.01, "safe command: damping gain / stiffness", "s", low=0.0),
    Param("max_joint_speed", 50.0, "states with a faster joint are rejected", "rad/s", positive=True),
    Param("joint_range_tolerance", 0.2, "states with a joint this far outside its range are rejected", "rad", low=0.0),
)
LOST_REPORT_PERIOD = 1.0  # wall s between diagnostics while the state stream is lost
WATCH_PERIOD = 0.05  # wall s between two looks at the stream when nothing arrives
CLOCK_MISMATCH_NS = 60 * 1_000_000_000  # a first state this far from ROS time: another clock


MISMATCH_STATES = 3  # joint states in a row naming the same other joint set, none ever right: another robot


class ControllerSafety:
    def __init__(self, owner, own: dict):
        """`owner`: the ControllerNode (its ctrl, desc, node, publishers); `own`: its node parameters."""
        self.owner, self.ctrl, self.log = owner, owner.ctrl, owner.log
        desc = owner.desc
        self.names = val.JointNames(desc.joint_names)
        self.limits = val.StateLimits(
            np.asarray(desc.position_limits, dtype=float),
            float(own["joint_range_tolerance"]),
            float(own["max_joint_speed"]),
        )
        self.rejects = val.Rejects()
        self.watch = StateWatch(owner.period_ns, int(own["stale_periods"]), int(own["resume_states"]))
        self.hold = SafeHold(desc.torque_limits, float(own["safe_full_torque_error"]), float(own["safe_damping_time"]))
        self.fall = FallLatch(desc.min_base_height, desc.max_tilt_deg)
        self.stream_timeout = float(own["stream_timeout"])
        self.blend_ticks = int(own["resume_blend_ticks"])
        self._blend: list | None = None  # [offset or None, ticks done] while fading into the QP
        self.last_valid = None  # the latest valid paired state
        self.ever_valid = False  # a joint state with the robot's joint set has arrived
        self.robot_mismatch: str | None = None  # the simulator runs another robot: the node stops (exit 2)
        self._mismatch_run = 0  # consecutive joint states naming the same other joint set
        self._mismatch_names: tuple | None = None
        self.last_tau: np.ndarray | None = None  # the latest published torques
        self.qp_safe = False
        self.qp_safe_episodes = 0
        self.safe_commands = 0
        self.lost = False
        self.lost_episodes = 0
        self.last_valid_wall = time.monotonic()
        self.next_lost_report = 0.0
        self._answered_stamp: int | None = None
        self.cycle_max_s = 0.0  # the longest tick (validation, QP, safety) of the run
        self.cycle_window_s = 0.0  # ... since the last diagnostics
        self.skipped_ticks = 0

    # -- inputs -------------------------------------------------------------------------------------
    def accept(self, topic: str, msg) -> bool:
        """Validate one state message; False: rejected (counted, logged, answered in lockstep)."""
        try:
            if topic == "/floating_base/odom":
                val.odometry(msg, self.limits)
            else:
                val.joint_state(msg, self.names, self.limits)
                self.ever_valid = True
            self.last_valid_wall = time.monotonic()
            return True
        except val.Invalid as e:
            reason = self.rejects.add(topic, e)
            self._check_robot(topic, msg, e)
        self.log.error(f"state rejected ({self.rejects.total} so far): {reason}", throttle_duration_sec=1.0)
        self._distrust(f"rejected state: {reason}")
        if self.owner.mode == "lockstep":
            try:
                stamp = val.stamp_ns(msg.header)
            except val.Invalid:
                return False
            if self._answered_stamp != stamp and self.owner.started:
                self._publish_safe(stamp)
        return False

    def _distrust(self, reason: str) -> None:
        if self.watch.distrust(reason):
            self.log.error(
                f"state stream untrusted ({reason}): safe command until {self.watch.resume_states} "
                "valid states in a row"
            )
            self._engage()

    def _engage(self) -> None:
        if not self.hold.engaged and self.last_valid is not None:
            self.hold.engage(self.last_valid.q[7:], self.last_tau)

    def stale(self, now_ns: int) -> bool:
        """Realtime timer: True (and the safe command published) when the latest state is stale."""
        latest = self.owner.latest_state
        if latest is None or not self.watch.stale(latest.stamp, now_ns):
            return False
        reason = f"latest state {(now_ns - latest.stamp) / 1e6:.1f} ms old"
        if self.last_valid is None and abs(now_ns - latest.stamp) > CLOCK_MISMATCH_NS:
            # never a fresh state, by far: the stamps and this node's ROS time are on different clocks
            reason += (
                "; no state was ever fresh: is use_sim_time the same here and in the simulator? "
                "(no command until one is; the simulator's own stale hold acts meanwhile)"
            )
        self._distrust(reason)
        if self.last_valid is not None and self._answered_stamp != self.last_valid.stamp:
            self._publish_safe(self.last_valid.stamp)
        return True

    # -- the tick -------------------------------------------------------------------------------------
    def step(self, state):
        """The command for a valid state: the QP's, or the safe command when it must not be trusted."""
        t0 = time.perf_counter()
        prev = self.last_valid
        if self.owner.mode == "realtime" and prev is not None and state.stamp > prev.stamp + self.owner.period_ns:
            self.skipped_ticks += (state.stamp - prev.stamp) // self.owner.period_ns - 1
        self.last_valid = state
        if self.lost:
            self.lost = False
            self.log.info(f"state stream back at t = {state.stamp / 1e9:.3f} s")
        if self.fall.check(state.q[:3], state.q[3:7]):
            self.log.error(
                f"fall detected at t = {state.stamp / 1e9:.3f} s ({self.fall.why}): safe command from now on"
            )
            self._engage()
        if not self.watch.trusted and self.watch.valid():
            self.ctrl.reset_integral(state)
            self.log.info(
                f"state stream trusted again at t = {state.stamp / 1e9:.3f} s: integral term reset, the QP drives"
            )
        if self.fall.fallen:  # latched until a new stream: the QP has nothing left to do
            cmd = dataclasses.replace(
                self.owner.last_cmd, tau=self.hold(state.q[7:], state.v[6:]), safe=True, ok=False, stamp=state.stamp
            )
            return self._done(cmd, state, t0)
        cmd = self.ctrl.step(state, state.stamp * 1e-9)
        if cmd.safe and not self.qp_safe:
            self.qp_safe = True
            self.qp_safe_episodes += 1
            self.log.error(
                f"QP failed {self.ctrl.failure_streak} ticks in a row ({cmd.qp_status}): safe command "
                "until it solves again"
            )
            self._engage_at(state)
        elif cmd.ok and self.qp_safe:
            self.qp_safe = False
            self.log.info(f"QP solves again at t = {state.stamp / 1e9:.3f} s")
        if self.fall.fallen or not self.watch.trusted or self.qp_safe:
            self._engage_at(state)
            cmd = dataclasses.replace(cmd, tau=self.hold(state.q[7:], state.v[6:]), safe=True)
            self._blend = None
        else:
            if self.hold.engaged:
                self.hold.release()
                self._blend = [None, 0] if self.blend_ticks > 0 and self.last_tau is not None else None
            if self._blend is not None:
                cmd = dataclasses.replace(cmd, tau=self._bumpless(cmd.tau))
        return self._done(cmd, state, t0)

    def _done(self, cmd, state, t0: float):
        if cmd.safe:
            self.safe_commands += 1
        self.last_tau = cmd.tau
        self._answered_stamp = state.stamp
        cycle = time.perf_counter() - t0
        self.cycle_max_s = max(self.cycle_max_s, cycle)
        self.cycle_window_s = max(self.cycle_window_s, cycle)
        return cmd

    def _bumpless(self, tau: np.ndarray) -> np.ndarray:
        blend = self._blend
        if blend[0] is None:
            blend[0] = self.last_tau - tau
        blend[1] += 1
        w = 1.0 - (blend[1] - 1) / self.blend_ticks
        if blend[1] >= self.blend_ticks:
            self._blend = None
        lim = self.hold.limits
        return np.clip(tau + w * blend[0], -lim, lim)

    def _engage_at(self, state) -> None:
        if not self.hold.engaged:
            self.hold.engage(state.q[7:], self.last_tau)

    def _publish_safe(self, stamp: int) -> None:
        """The safe command from the latest valid state, under `stamp`."""
        s = self.last_valid
        if s is None:
            return
        self._engage()
        cmd = dataclasses.replace(self.owner.last_cmd, tau=self.hold(s.q[7:], s.v[6:]), safe=True, ok=False)
        self.safe_commands += 1
        self.last_tau = cmd.tau
        self._answered_stamp = stamp
        owner = self.owner
        owner._publish(*owner._command_msgs(cmd, stamp))
        if owner.next_diag is None or stamp >= owner.next_diag:
            owner.next_diag = stamp + owner.diag_ns
            owner.pub_diag.publish(owner._diagnostics(cmd, stamp))

    def restart(self) -> None:
        """A new state stream (first state, or a stamp that went back: a new simulation)."""
        self.fall.reset()
        self.watch.reset()
        self.qp_safe = False
        self.hold.release()
        self._blend = None
        self.last_valid = None
        self.last_tau = None

    def _check_robot(self, topic: str, msg, e: val.Invalid) -> None:
        """The same other joint set in every joint state from the first one on: the simulator runs another
        robot. Said once; the node stops (exit 2) instead of answering it with safe commands forever."""
        if topic == "/floating_base/odom":
            return
        names = tuple(msg.name) if isinstance(e, val.JointSetMismatch) else None
        same = names is not None and names == self._mismatch_names
        self._mismatch_run, self._mismatch_names = (self._mismatch_run + 1 if same else 1 if names else 0), names
        if not self.ever_valid and self._mismatch_run >= MISMATCH_STATES and self.robot_mismatch is None:
            self.robot_mismatch = (
                f"the simulator's joints are not those of {self.owner.desc.summary()}: {e}; "
                "run sim_bridge and controller with the same robot parameter"
            )
            self.log.fatal(self.robot_mismatch)

    # -- wall clock -----------------------------------------------------------------------------------
    def spin(self, ros) -> None:
        """ros.spin with a look at the stream's wall-clock age between callbacks."""
        while ros.ok() and self.robot_mismatch is None:
            ros.spin_once(self.owner.node, timeout_sec=WATCH_PERIOD)
            self.poll(time.monotonic())

    def poll(self, now: float) -> None:
        owner = self.owner
        if not owner.started:
            return
        age = now - self.last_valid_wall
        if not self.lost and age > self.stream_timeout:
            self.lost = True
            self.lost_episodes += 1
            self.next_lost_report = now
            t = self.last_valid.stamp / 1e9 if self.last_valid is not None else float("nan")
            self.log.error(f"state stream lost: no valid state for {age:.2f} s (last at t = {t:.3f} s)")
            if owner.mode == "realtime":  # lockstep: the simulator waits for us, nothing runs unattended
                self._distrust("state stream lost")
        if self.lost and now >= self.next_lost_report:
            self.next_lost_report = now + LOST_REPORT_PERIOD
            if owner.last_cmd is not None:
                owner.pub_diag.publish(owner._diagnostics(owner.last_cmd, owner.last_stamp or 0))

    # -- reporting ------------------------------------------------------------------------------------
    @property
    def condition(self) -> str:
        if self.lost:
            return "state stream lost"
        if self.fall.fallen:
            return f"fallen: {self.fall.why}"
        if not self.watch.trusted:
            return f"state untrusted: {self.watch.reason}"
        if self.qp_safe:
            return "QP failing: safe command"
        return ""

    def level(self, level, message: str, Status):
        """Diagnostics level and message: ERROR with the condition while the safe command is out."""
        condition = self.condition
        return (Status.ERROR, condition) if condition else (level, message)

    def values(self) -> dict:
        window, self.cycle_window_s = self.cycle_window_s, 0.0
        return {
            "safety": self.condition or "ok",
            "state_rejects": self.rejects.total,
            "last_state_reject": self.rejects.last,
            "untrusted_episodes": self.watch.episodes,
            "stream_lost_episodes": self.lost_episodes,
            "safe_commands": self.safe_commands,
            "qp_held_ticks": self.ctrl.held_ticks,
            "qp_safe_episodes": self.qp_safe_episodes,
            "fall_detected": str(self.fall.fallen).lower(),
            "cycle_time_ms_max": f"{window * 1e3:.3f}",  # since the previous diagnostics
            "cycle_time_ms_max_run": f"{self.cycle_max_s * 1e3:.3f}",
            "skipped_ticks": self.skipped_ticks,
        }

    def summary(self) -> str:
        return (
            f"state rejects {self.rejects.total}, untrusted episodes {self.watch.episodes}, stream lost "
            f"{self.lost_episodes}, safe commands {self.safe_commands}, QP held ticks {self.ctrl.held_ticks}, "
            f"QP safe episodes {self.qp_safe_episodes}, fell {self.fall.fallen}, skipped ticks "
            f"{self.skipped_ticks}, max cycle {self.cycle_max_s * 1e3:.3f} ms"
        )
