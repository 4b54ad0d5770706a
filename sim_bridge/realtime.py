"""The realtime mode's two decisions, apart from the node (no middleware, no clock of their own:
times are handed in, so tests drive them step by step).

`Pacer`: the wall-clock deadline of each physics step at `rate_factor` sim seconds per wall second.
A step found more than a control period (in wall time) behind its deadline re-anchors the
schedule at now (an overrun) rather than running a burst of steps the controller cannot follow.

`StaleWatchdog`: the torque of each physics step. The latest command while it answers a state at
most `stale_periods` control periods old; else (or before any command) the safe hold of
controller/safety.py, engaged once per stale episode at the posture where the command went stale,
on top of that last command (never a silent hold of a stale torque). The steps before the first
command are held the same way but are not a stale episode: no command stream existed to go stale
(they are counted apart, `waiting_steps`, and end at `first_command_ns`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hrp_qp_control.controller.safety import SafeHold


class Pacer:
    def __init__(self, step_wall_s: float, max_lag_s: float, now: float):
        """Steps `step_wall_s` wall seconds apart from `now`; more than `max_lag_s` late is an overrun."""
        self.step_wall_s, self.max_lag_s = float(step_wall_s), float(max_lag_s)
        self.deadline = float(now)
        self.overruns = 0

    def restart(self, now: float) -> None:
        """The next step's deadline counts from `now` (the run starts)."""
        self.deadline = float(now)

    def advance(self, now: float) -> float | None:
        """A step was taken, at wall time `now`: the next deadline; the lag (s) dropped when the step
        was an overrun (the schedule then restarts at `now`), else None."""
        self.deadline += self.step_wall_s
        late = now - self.deadline
        if late > self.max_lag_s:
            self.overruns += 1
            self.deadline = now
            return late
        return None

    def wait(self, now: float) -> float:
        """Wall seconds from `now` to the next step's deadline (0 when it has passed)."""
        return max(0.0, self.deadline - now)


class StaleWatchdog:
    def __init__(self, stale_ns: int, hold: SafeHold):
        self.stale_ns = int(stale_ns)
        self.hold = hold
        self.stale = False
        self.episodes = 0  # a command stream that went stale, each time
        self.waiting_steps = 0  # steps held before the first command
        self.first_command_ns: int | None = None  # the sim time the first command took effect

    def torque(
        self,
        now_ns: int,
        command_stamp: int | None,
        command_tau: np.ndarray,
        joints: Callable[[], tuple[np.ndarray, np.ndarray]],
    ) -> tuple[np.ndarray, str | None]:
        """The torque of the physics step at sim time `now_ns`, and what changed: "waiting" (the
        first step, no command yet: the hold engaged), "stale" (an episode starts: the hold engaged),
        "fresh" (the first command, or one after either) or None.

        Args:
            now_ns: the step's sim time.
            command_stamp: the stamp of the state the latest command answers (None: no command yet).
            command_tau: that command's efforts.
            joints: () -> (joint positions, joint velocities) now; read only while stale.
        """
        fresh = command_stamp is not None and now_ns - command_stamp <= self.stale_ns
        event = None
        if fresh:
            event = "fresh" if self.stale or self.first_command_ns is None else None
            if self.first_command_ns is None:
                self.first_command_ns = int(now_ns)
            tau = command_tau
        else:
            q, qdot = joints()
            waiting = self.first_command_ns is None
            self.waiting_steps += waiting
            if not self.stale:
                self.episodes += not waiting
                self.hold.engage(q, command_tau)
                event = "waiting" if waiting else "stale"
            tau = self.hold(q, qdot)
        self.stale = not fresh
        return tau, event
