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
"""

from __future__ import annotations

import numpy as np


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
