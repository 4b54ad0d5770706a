"""Safety policies shared by the controller and the simulator bridge (no middleware here).

SafeHold: the safe command. Joint impedance around the posture where trust was lost, on top of
the last good torque, clipped to the torque limits:

    tau = clip(tau_hold + Kp (q_hold - q) - Kd qdot, -tau_max, tau_max),
    Kp_j = tau_max_j / full_torque_error,  Kd_j = Kp_j * damping_time.

At engagement (q = q_hold, qdot ~ 0) it equals the last good command, so entering it makes no
torque jump; the last good command already carries gravity and the contact-force distribution of a
standing robot (a pure damping or gravity-only law lets a humanoid sag onto its knees); the stiffness
is that of a joint PD that holds the robot up at a 5 ms period (full torque at 0.1 rad).

StateWatch: whether the state stream can be trusted: a state older than `stale_periods` periods,
or an invalid one, makes it untrusted; `resume_states` valid fresh states in a row make it trusted
again. FallLatch: base below the robot's min height or tilted beyond its max tilt, latched.

SafetySupervisor puts them together for the controller node: which command goes out (no
middleware: it is given values and returns decisions; the node publishes them).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from hrp_qp_control.params.controller import CONTROLLER_NODE_PARAMS
from hrp_qp_control.params.schema import FROM_SCHEMA


class SafeHold:
    def __init__(self, torque_limits, full_torque_error: float = 0.1, damping_time: float = 0.01):
        if not full_torque_error > 0 or not damping_time >= 0:
            raise ValueError("safe hold: full_torque_error must be > 0 and damping_time >= 0")
        self.limits = np.asarray(torque_limits, dtype=float)
        self.kp = self.limits / float(full_torque_error)
        self.kd = self.kp * float(damping_time)
        self.q_hold: np.ndarray | None = None
        self.tau_hold = np.zeros_like(self.limits)

    @property
    def engaged(self) -> bool:
        return self.q_hold is not None

    def engage(self, q_joints, tau_last=None) -> None:
        """Hold `q_joints` with `tau_last` (the last good command; none: zero) as feed-forward."""
        self.q_hold = np.array(q_joints, dtype=float)
        tau = np.zeros_like(self.limits) if tau_last is None else np.asarray(tau_last, dtype=float)
        self.tau_hold = np.clip(tau, -self.limits, self.limits)

    def release(self) -> None:
        self.q_hold = None

    def __call__(self, q_joints, qdot_joints) -> np.ndarray:
        if self.q_hold is None:
            raise RuntimeError("safe hold used before engage()")
        tau = self.tau_hold + self.kp * (self.q_hold - q_joints) - self.kd * qdot_joints
        return np.clip(tau, -self.limits, self.limits)


class StateWatch:
    """Trust in the state stream (stamps in integer ns)."""

    def __init__(self, period_ns: int, stale_periods: int, resume_states: int = 3):
        if stale_periods < 1 or resume_states < 1:
            raise ValueError("stale_periods and resume_states must be >= 1")
        self.max_age_ns = int(stale_periods) * int(period_ns)
        self.resume_states = int(resume_states)
        self.trusted = True
        self.reason = ""
        self.episodes = 0
        self._valid_in_row = 0

    def stale(self, state_stamp: int | None, now_ns: int) -> bool:
        return state_stamp is None or now_ns - state_stamp > self.max_age_ns

    def distrust(self, reason: str) -> bool:
        """Mark the stream untrusted; True if it was trusted (a new episode)."""
        self._valid_in_row = 0
        self.reason = reason
        if not self.trusted:
            return False
        self.trusted = False
        self.episodes += 1
        return True

    def reset(self) -> None:
        self.trusted, self.reason, self._valid_in_row = True, "", 0

    def valid(self) -> bool:
        """One valid fresh state; True when it makes the stream trusted again."""
        if self.trusted:
            return False
        self._valid_in_row += 1
        if self._valid_in_row < self.resume_states:
            return False
        self.trusted, self.reason, self._valid_in_row = True, "", 0
        return True


class FallLatch:
    """Base height below `min_height` or base tilt above `max_tilt_deg`: fallen until `reset()`."""

    def __init__(self, min_height: float, max_tilt_deg: float):
        self.min_height = float(min_height)
        self.cos_max_tilt = float(np.cos(np.deg2rad(max_tilt_deg)))
        self.fallen = False
        self.why = ""

    def check(self, base_pos, base_quat_xyzw) -> bool:
        """True only at the tick the fall is detected."""
        if self.fallen:
            return False
        x, y = base_quat_xyzw[0], base_quat_xyzw[1]
        cos_tilt = 1.0 - 2.0 * (x * x + y * y)  # world z . base z
        if base_pos[2] < self.min_height:
            self.why = f"base height {base_pos[2]:.3f} m below {self.min_height:g} m"
        elif cos_tilt < self.cos_max_tilt:
            self.why = f"base tilt {np.degrees(np.arccos(np.clip(cos_tilt, -1, 1))):.1f} deg beyond the limit"
        else:
            return False
        self.fallen = True
        return True

    def reset(self) -> None:
        self.fallen, self.why = False, ""


LOST_REPORT_PERIOD = 1.0  # wall s between reports while the state stream is lost
CLOCK_MISMATCH_NS = 60 * 1_000_000_000  # a first state this far from ROS time: another clock


@dataclass
@CONTROLLER_NODE_PARAMS.fill(complete=False)
class SafetySettings:
    """The supervisor's parameters (the controller node's, params/controller.py)."""

    stale_periods: int = FROM_SCHEMA
    resume_states: int = FROM_SCHEMA
    stream_timeout: float = FROM_SCHEMA
    resume_blend_ticks: int = FROM_SCHEMA
    safe_full_torque_error: float = FROM_SCHEMA
    safe_damping_time: float = FROM_SCHEMA


class SafetySupervisor:
    """Which command goes out for each state: the QP's, or the safe one.

    It is given values (valid states, rejections, stamps, clock readings) and returns decisions (the
    command for a state, the safe command to answer a stamp with, whether the state is stale or a
    report is due); it steps `controller` and reports through `log` (a logger: info, error).

    - A rejected state message, or in realtime a latest state older than `stale_periods` periods,
      makes the state stream untrusted: the safe command (SafeHold around the posture of the last
      valid state, on the last command) goes out until `resume_states` valid fresh states in a row
      make it trusted again; then the integral term is reset (alpha_r <- alpha) and the QP drives.
    - Hand-back (stream trusted again, QP solving again) is bumpless: the difference between the
      last safe command and the QP's first one is added to the QP's torques and faded out linearly
      over `resume_blend_ticks`.
    - QP failure: the controller answers its first `failure_hold_ticks` failures in a row itself
      (controller/controller.py); then the safe command until the QP solves again.
    - Fall (base below the robot's min_base_height or tilted beyond max_tilt_deg): the safe command,
      latched until `restart` (a new state stream).
    - Lost stream: no valid state message for `stream_timeout` wall seconds: reported once, and
      every LOST_REPORT_PERIOD while it lasts; in realtime the stream is untrusted too (in lockstep
      the simulator waits for us: nothing runs unattended, and lockstep runs stay identical).
    """

    def __init__(self, controller, desc, settings: SafetySettings, period_ns: int, realtime: bool, log):
        self.ctrl, self.log, self.period_ns, self.realtime = controller, log, int(period_ns), realtime
        self.watch = StateWatch(period_ns, settings.stale_periods, settings.resume_states)
        self.hold = SafeHold(desc.torque_limits, settings.safe_full_torque_error, settings.safe_damping_time)
        self.fall = FallLatch(desc.min_base_height, desc.max_tilt_deg)
        self.stream_timeout = float(settings.stream_timeout)
        self.blend_ticks = int(settings.resume_blend_ticks)
        self._blend: list | None = None  # [offset or None, ticks done] while fading into the QP
        self.last_valid = None  # the latest valid state stepped
        self.last_cmd = None  # the latest command of `step`
        self.last_tau: np.ndarray | None = None  # the latest torques answered
        self._answered_stamp: int | None = None
        self.qp_safe = False
        self.qp_safe_episodes = 0
        self.safe_commands = 0
        self.lost = False
        self.lost_episodes = 0
        self.last_heard = time.monotonic()  # wall time of the latest valid state message
        self.next_lost_report = 0.0
        self.cycle_max_s = 0.0  # the longest step (safety, QP) of the run
        self.cycle_window_s = 0.0  # ... since `values` was last read
        self.skipped_ticks = 0

    # -- inputs -------------------------------------------------------------------------------------
    def heard(self, now: float) -> None:
        """A valid state message arrived at wall time `now` (time.monotonic)."""
        self.last_heard = now

    def rejected(self, reason: str) -> None:
        """A state message was rejected (`reason`): the stream is untrusted."""
        self._distrust(f"rejected state: {reason}")

    def stale(self, latest_stamp: int | None, now_ns: int) -> bool:
        """Realtime: is the latest state (`latest_stamp`) stale at ROS time `now_ns`? If so the stream
        is untrusted; answer with `safe_command(last_valid.stamp)`."""
        if latest_stamp is None or not self.watch.stale(latest_stamp, now_ns):
            return False
        reason = f"latest state {(now_ns - latest_stamp) / 1e6:.1f} ms old"
        if self.last_valid is None and abs(now_ns - latest_stamp) > CLOCK_MISMATCH_NS:
            # never a fresh state, by far: the stamps and this node's ROS time are on different clocks
            reason += (
                "; no state was ever fresh: is use_sim_time the same here and in the simulator? "
                "(no command until one is; the simulator's own stale hold acts meanwhile)"
            )
        self._distrust(reason)
        return True

    def safe_command(self, stamp: int):
        """The safe command from the latest valid state, to publish under `stamp`; None if `stamp` is
        answered already or no state was stepped yet."""
        s = self.last_valid
        if s is None or self._answered_stamp == stamp:
            return None
        self._engage()
        cmd = dataclasses.replace(self.last_cmd, tau=self.hold(s.q[7:], s.v[6:]), safe=True, ok=False)
        self.safe_commands += 1
        self.last_tau = cmd.tau
        self._answered_stamp = stamp
        return cmd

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

    # -- the tick -----------------------------------------------------------------------------------
    def step(self, state):
        """The command for a valid state: the QP's, or the safe command when it must not be trusted."""
        t0 = time.perf_counter()
        prev = self.last_valid
        if self.realtime and prev is not None and state.stamp > prev.stamp + self.period_ns:
            self.skipped_ticks += (state.stamp - prev.stamp) // self.period_ns - 1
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
        if self.fall.fallen and self.last_cmd is not None:  # latched until a new stream: nothing left to solve
            cmd = dataclasses.replace(
                self.last_cmd, tau=self.hold(state.q[7:], state.v[6:]), safe=True, ok=False, stamp=state.stamp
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
        self.last_cmd, self.last_tau = cmd, cmd.tau
        self._answered_stamp = state.stamp
        cycle = time.perf_counter() - t0
        self.cycle_max_s = max(self.cycle_max_s, cycle)
        self.cycle_window_s = max(self.cycle_window_s, cycle)
        return cmd

    def _bumpless(self, tau: np.ndarray) -> np.ndarray:
        blend = self._blend
        assert blend is not None  # while fading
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

    def restart(self) -> None:
        """A new state stream (first state, or a stamp that went back: a new simulation)."""
        self.fall.reset()
        self.watch.reset()
        self.qp_safe = False
        self.hold.release()
        self._blend = None
        self.last_valid = None
        self.last_tau = None

    # -- wall clock ---------------------------------------------------------------------------------
    def poll(self, now: float) -> bool:
        """A look at the stream's wall-clock age (time.monotonic `now`); True: report now (diagnostics)."""
        if self.last_cmd is None:  # not started
            return False
        age = now - self.last_heard
        if not self.lost and age > self.stream_timeout:
            self.lost = True
            self.lost_episodes += 1
            self.next_lost_report = now
            t = self.last_valid.stamp / 1e9 if self.last_valid is not None else float("nan")
            self.log.error(f"state stream lost: no valid state for {age:.2f} s (last at t = {t:.3f} s)")
            if self.realtime:  # lockstep: the simulator waits for us, nothing runs unattended
                self._distrust("state stream lost")
        if self.lost and now >= self.next_lost_report:
            self.next_lost_report = now + LOST_REPORT_PERIOD
            return True
        return False

    # -- reporting ----------------------------------------------------------------------------------
    @property
    def condition(self) -> str:
        """Why the safe command is out ("" while the QP's is)."""
        if self.lost:
            return "state stream lost"
        if self.fall.fallen:
            return f"fallen: {self.fall.why}"
        if not self.watch.trusted:
            return f"state untrusted: {self.watch.reason}"
        if self.qp_safe:
            return "QP failing: safe command"
        return ""

    def values(self, state_rejects: int, last_state_reject: str) -> dict:
        """Its diagnostics values (ros/controller_output.py DIAGNOSTIC_KEYS); restarts the cycle window."""
        window, self.cycle_window_s = self.cycle_window_s, 0.0
        return {
            "safety": self.condition or "ok",
            "state_rejects": state_rejects,
            "last_state_reject": last_state_reject,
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
            f"untrusted episodes {self.watch.episodes}, stream lost {self.lost_episodes}, safe commands "
            f"{self.safe_commands}, QP held ticks {self.ctrl.held_ticks}, QP safe episodes {self.qp_safe_episodes}, "
            f"fell {self.fall.fallen}, skipped ticks {self.skipped_ticks}, max cycle {self.cycle_max_s * 1e3:.3f} ms"
        )
