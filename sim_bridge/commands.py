"""What the simulator does with /joint_commands (no middleware: messages are handed in).

Each message is used whole or not at all (ros/controller_output.py joint_command: its stamp, the
robot's joints exactly, finite efforts within `effort_limit_factor` times the torque limits); a
rejected one is counted with its reason and the previous command stays. The newest valid command
is kept (one answering an older state than the kept one's is not applied). The state -> command
round trip is the wall time from a state's publication to the arrival of the command stamped with it.
"""

from __future__ import annotations

import numpy as np

from hrp_qp_control.ros.controller_output import joint_command
from hrp_qp_control.ros.state_input import Invalid, JointMap, Rejects

TOPIC = "/joint_commands"
MAX_UNANSWERED = 1000  # states remembered for their round trip (realtime leaves some unanswered)


class CommandIntake:
    def __init__(self, joint_names, torque_limits, effort_limit_factor: float):
        self.joints = JointMap(joint_names)
        self.torque_limits = np.asarray(torque_limits, dtype=float)
        self.effort_limit_factor = float(effort_limit_factor)
        self.stamp: int | None = None  # of the state the kept command answers
        self.tau = np.zeros(len(self.torque_limits))
        self.rejects = Rejects()
        self.round_trips: list[float] = []  # wall s
        self._sent: dict[int, float] = {}  # stamp -> wall time its state was published

    def sent(self, stamp: int, now: float) -> None:
        """The state stamped `stamp` was published at wall time `now`."""
        if len(self._sent) >= MAX_UNANSWERED:
            self._sent.pop(min(self._sent))
        self._sent[stamp] = now

    def take(self, msg, now: float) -> Invalid | None:
        """A /joint_commands message arriving at wall time `now`: None when valid (kept if the newest),
        else why it was rejected (counted; the previous command stays)."""
        try:
            stamp, tau = joint_command(msg, self.joints, self.torque_limits, self.effort_limit_factor)
        except Invalid as e:
            self.rejects.add(TOPIC, e)
            return e
        sent = self._sent.pop(stamp, None)
        if sent is not None:
            self.round_trips.append(now - sent)
        if self.stamp is None or stamp >= self.stamp:
            self.stamp, self.tau = stamp, tau
        return None

    def round_trip_note(self, period_s: float) -> str:
        """Median, p99 and max of the round trips, and how many took longer than `period_s`."""
        rt = np.array(self.round_trips) * 1e3
        if not rt.size:
            return "no command round trips"
        late = int(np.count_nonzero(rt > period_s * 1e3))
        return (
            f"round trip state -> command median {np.median(rt):.3f} ms p99 {np.percentile(rt, 99):.3f} ms "
            f"max {rt.max():.3f} ms, {late} beyond the period ({rt.size} ticks)"
        )
