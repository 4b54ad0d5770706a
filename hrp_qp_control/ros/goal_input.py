"""The task manager's goal topics, decoded into the goals of tasking/goals.py.

  /task_manager/com_goal              geometry_msgs/PointStamped          CoM goal, frame `world`, default duration
  /task_manager/<task>/pose_goal      geometry_msgs/PoseStamped           one per pose task of the robot description
  /task_manager/<task>/trajectory     trajectory_msgs/MultiDOFJointTrajectory  timed pose waypoints
                                      (`com/trajectory`: one waypoint = a CoM goal reached at its time_from_start)
  /task_manager/posture_goal          trajectory_msgs/JointTrajectory     timed joint waypoints (named joints only)
  /task_manager/scenario              std_msgs/String                     `NAME` or `NAME:GAIN_SET` of config/scenarios
                                      (names only: letters, digits, `_`, `-`; never a path)

Reliable, queued up to GOAL_DEPTH per topic so that a flood loses none, taken whole before the next
state (one reference message for a whole burst). A message that is no goal is a rejection with its
reason; whether a goal is feasible is the task manager core's to say.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from typing import Any, Callable

from hrp_qp_control.tasking.goals import ComGoal, PoseGoal, PoseTrajectoryGoal, PostureGoal
from .conversions import time_to_ns

GOAL_DEPTH = 1000  # a second of a 1 kHz goal flood waits in the reader rather than being overwritten
SCENARIO_NAME = re.compile(r"[A-Za-z0-9_-]+")


class Rejected(ValueError):
    """A goal message that is no goal; str() is the whole reason."""


def _times(m) -> tuple:
    return tuple(time_to_ns(p.time_from_start) * 1e-9 for p in m.points)


def _waypoints(m):
    if any(len(p.transforms) != 1 for p in m.points):
        raise ValueError("every waypoint needs exactly one transform")
    tfs = [p.transforms[0] for p in m.points]
    pos = tuple((t.translation.x, t.translation.y, t.translation.z) for t in tfs)
    rot = tuple((t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w) for t in tfs)
    return _times(m), pos, rot


def com_goal(m) -> ComGoal:
    p = m.point
    return ComGoal((p.x, p.y, p.z), frame_id=m.header.frame_id)


def com_trajectory(m) -> ComGoal:
    times, pos, _ = _waypoints(m)
    if len(times) != 1:
        raise Rejected(f"com trajectory: one waypoint (the goal and its time) expected, got {len(times)}")
    return ComGoal(pos[0], frame_id=m.header.frame_id, duration=times[0])


def pose_goal(task: str, m) -> PoseGoal:
    p, q = m.pose.position, m.pose.orientation
    return PoseGoal(task, (p.x, p.y, p.z), (q.x, q.y, q.z, q.w), frame_id=m.header.frame_id)


def pose_trajectory(task: str, m) -> PoseTrajectoryGoal:
    times, pos, rot = _waypoints(m)
    return PoseTrajectoryGoal(task, times, pos, rot, frame_id=m.header.frame_id)


def posture_goal(m) -> PostureGoal:
    return PostureGoal(tuple(m.joint_names), _times(m), tuple(tuple(p.positions) for p in m.points))


@dataclass(frozen=True)
class ScenarioRequest:
    name: str
    gain_set: str | None
    text: str  # as asked for


def scenario_request(text: str) -> ScenarioRequest:
    """The request of a /task_manager/scenario message's text; Rejected if malformed."""
    name, _, gain_set = text.strip().partition(":")
    if not SCENARIO_NAME.fullmatch(name) or (gain_set and not SCENARIO_NAME.fullmatch(gain_set)):
        raise Rejected(f"scenario {text[:80]!r}: not NAME or NAME:GAIN_SET (letters, digits, _ and -)")
    return ScenarioRequest(name, gain_set or None, text)


def subscribe(ros, node, pose_tasks, submit: Callable, scenario: Callable, reject: Callable, guard) -> None:
    """Subscribe every goal topic: a goal goes to `submit(goal)`, a ScenarioRequest to `scenario`,
    a Rejected message's reason to `reject`; `guard(fn, what)`
    makes each callback one that never raises (ros/startup.py guarded)."""
    msg = ros.msgs.get
    qos = ros.qos_of(ros.QosSpec(reliable=True, depth=GOAL_DEPTH))

    def taking(decode, take):
        def call(m):
            try:
                value = decode(m)
            except Rejected as e:
                return reject(str(e))
            take(value)

        return call

    topics: list[tuple[str, str, Callable[[Any], object], Callable]] = [  # (type, topic, decode, take)
        ("geometry_msgs/msg/PointStamped", "/task_manager/com_goal", com_goal, submit),
        ("trajectory_msgs/msg/JointTrajectory", "/task_manager/posture_goal", posture_goal, submit),
        ("std_msgs/msg/String", "/task_manager/scenario", lambda m: scenario_request(m.data), scenario),
        ("trajectory_msgs/msg/MultiDOFJointTrajectory", "/task_manager/com/trajectory", com_trajectory, submit),
    ]
    for task in pose_tasks:
        topics += [
            (
                "geometry_msgs/msg/PoseStamped",
                f"/task_manager/{task}/pose_goal",
                functools.partial(pose_goal, task),
                submit,
            ),
            (
                "trajectory_msgs/msg/MultiDOFJointTrajectory",
                f"/task_manager/{task}/trajectory",
                functools.partial(pose_trajectory, task),
                submit,
            ),
        ]
    for kind, topic, decode, take in topics:
        ros.create_draining_subscription(node, msg(kind), topic, guard(taking(decode, take), topic), qos, GOAL_DEPTH)
