"""The state input every node that follows the robot shares: /joint_states + /floating_base/odom in,
`RobotState` out.

Each message is validated once (ros/state_topics.py) and its reading is what travels on: the two
halves of a tick are paired by stamp (`StatePairing`), made a RobotState (pinocchio convention,
robot joint order), and a state stamped before the previous one is the first of a new simulation
(the stream is in order: only a restarted simulator goes back). A rejected message is counted per
topic with its reason (`rejects`). Joint states naming the same other joint set `MISMATCH_STATES`
times in a row, before any had the robot's, are another robot's: said once (`robot_mismatch`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hrp_qp_control.robot.state import RobotState
from . import state_topics as st

MISMATCH_STATES = 3


@dataclass(frozen=True)
class Arrival:
    """What one state message brought: a state, a rejection, or neither (half a tick so far)."""

    state: RobotState | None = None
    new_simulation: bool = False  # `state` is the first of a new simulation
    rejected: str | None = None  # "topic: reason"
    stamp: int | None = None  # a rejected message's stamp, if it has a valid one
    robot_mismatch: bool = False  # this rejection showed the simulator runs another robot


HALF_TICK = Arrival()


class StatePairing:
    """Pairs the joint and odometry readings of one stamp.

    `add` returns (joints, odometry) once both halves of a stamp are in, else None. Halves older than
    a completed pair are dropped (counted): the state stream is in order. A pair older than the last
    one starts a new stream: the old stream's leftover halves are dropped too.
    """

    def __init__(self, keep: int = 50):
        self._halves: tuple[dict, dict] = ({}, {})  # joints, odometry: stamp -> reading
        self.keep = keep
        self.dropped = 0
        self.last_stamp: int | None = None

    def add(self, reading, odometry: bool):
        stamp = reading.stamp
        mine, other = self._halves[odometry], self._halves[not odometry]
        partner = other.pop(stamp, None)
        if partner is None:
            mine[stamp] = reading
            if len(mine) > self.keep:
                mine.pop(min(mine))
                self.dropped += 1
            return None
        # a pair older than the last one is a new stream (a restarted simulator): the old stream's
        # unpaired halves, stamped after its last pair, would pair with the new one's later
        last = self.last_stamp
        dead_after = last if last is not None and stamp < last else None
        self.last_stamp = stamp
        for pending in self._halves:
            for s in [s for s in pending if s < stamp or (dead_after is not None and s > dead_after)]:
                del pending[s]
                self.dropped += 1
        return (partner, reading) if odometry else (reading, partner)


def robot_state(joints: st.JointReading, odom: st.OdometryReading) -> RobotState:
    """One tick's readings as a RobotState (pinocchio convention: base pose and twist, then the joints)."""
    q = np.concatenate([odom.position, odom.quaternion_xyzw, joints.position])
    v = np.concatenate([odom.linear, odom.angular, joints.velocity])
    return RobotState(t=joints.stamp * 1e-9, q=q, v=v, tau_measured=joints.effort, stamp=joints.stamp)


class StateInput:
    def __init__(self, robot, joint_range_tolerance: float, max_joint_speed: float):
        """`robot`: the RobotDescription the states must be of."""
        self.robot = robot
        self.joints = st.JointMap(robot.joint_names)
        position_limits = np.asarray(robot.position_limits, dtype=float)
        self.limits = st.StateLimits(position_limits, joint_range_tolerance, max_joint_speed)
        self.rejects = st.Rejects()
        self.pairing = StatePairing()
        self.last_stamp: int | None = None  # of the last state
        self.ever_valid = False  # a joint state with the robot's joint set has arrived
        self.robot_mismatch: str | None = None  # the joint states are another robot's: why
        self._mismatch: tuple[tuple | None, int] = (None, 0)  # the other joint set, states in a row

    def subscribe(self, ros, node, qos, on_arrival, guard) -> None:
        """Subscribe both topics: each message's Arrival goes to `on_arrival`; `guard(fn, what)` makes
        each callback one that never raises (ros/startup.py guarded)."""
        msg = ros.msgs.get
        for kind, topic, read in (
            ("sensor_msgs/msg/JointState", st.JOINT_STATES, self.joint_state),
            ("nav_msgs/msg/Odometry", st.ODOM, self.odometry),
        ):
            node.create_subscription(msg(kind), topic, guard(lambda m, read=read: on_arrival(read(m)), topic), qos)

    def joint_state(self, msg) -> Arrival:
        try:
            reading = st.joint_state(msg, self.joints, self.limits)
        except st.Invalid as e:
            return self._rejected(st.JOINT_STATES, msg, e)
        self.ever_valid = True
        return self._paired(self.pairing.add(reading, odometry=False))

    def odometry(self, msg) -> Arrival:
        try:
            reading = st.odometry(msg, self.limits)
        except st.Invalid as e:
            return self._rejected(st.ODOM, msg, e)
        return self._paired(self.pairing.add(reading, odometry=True))

    def _paired(self, pair) -> Arrival:
        if pair is None:
            return HALF_TICK
        state = robot_state(*pair)
        new = self.last_stamp is not None and state.stamp < self.last_stamp
        self.last_stamp = state.stamp
        return Arrival(state=state, new_simulation=new)

    def _rejected(self, topic: str, msg, e: st.Invalid) -> Arrival:
        reason = self.rejects.add(topic, e)
        try:
            stamp: int | None = st.stamp_ns(msg.header)
        except st.Invalid:
            stamp = None
        return Arrival(
            rejected=reason, stamp=stamp, robot_mismatch=topic == st.JOINT_STATES and self._other_robot(msg, e)
        )

    def _other_robot(self, msg, e: st.Invalid) -> bool:
        """True once: the same other joint set in every joint state from the first one on."""
        names = tuple(msg.name) if isinstance(e, st.JointSetMismatch) else None
        seen, run = self._mismatch
        run = run + 1 if names is not None and names == seen else 1 if names is not None else 0
        self._mismatch = (names, run)
        if self.ever_valid or run < MISMATCH_STATES or self.robot_mismatch is not None:
            return False
        self.robot_mismatch = (
            f"the simulator's joints are not those of {self.robot.summary()}: {e}; "
            "run the simulator and this node with the same robot parameter"
        )
        return True
