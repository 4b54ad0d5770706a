"""`hrpqp goal`: send a goal to the running task manager, like `ros2 topic pub --once`.

  hrpqp goal com X Y Z [--duration S]             /task_manager/com_goal (PointStamped, frame world);
                                                  with --duration: /task_manager/com/trajectory, one waypoint at S
  hrpqp goal pose TASK X Y Z [--rpy R P Y] [--duration S]
                                                  /task_manager/TASK/pose_goal (PoseStamped); --rpy in degrees,
                                                  world axes (R = Rz Ry Rx); without it the task's current
                                                  orientation (read from one /joint_states + odom) is kept;
                                                  with --duration: /task_manager/TASK/trajectory
  hrpqp goal posture JOINT=RAD ... [--duration S]  /task_manager/posture_goal (JointTrajectory, one waypoint)
  hrpqp goal scenario NAME [--gains SET]          /task_manager/scenario (String)

Reads the task manager's latched /task_manager/status, waits for its subscription, publishes, waits
for the acknowledgement, then for a status that counts the goal: `accepted` (exit 0) when
accepted_goals grew, `rejected: REASON` (exit 1) when rejections grew. Accepted means it passed the
checks made on arrival and is queued: those that need the robot's state (the support polygon, lifting
the only support foot) are made at the task manager's next update, and a rejection there shows on
/task_manager/status (`hrpqp topic echo /task_manager/status`). Exit 1 as well when a wait outlasts
--timeout (each wait gets that long): no task manager, or no status counting the goal.
"""

from __future__ import annotations

import argparse
import sys

STATUS = "/task_manager/status"
TIMEOUT_HELP = (
    "seconds for each wait: the task manager's status and subscription, its answer (default 10); "
    "before or after the goal kind and its arguments"
)


def add_arguments(parser):
    parser.add_argument("--timeout", type=float, default=10.0, help=TIMEOUT_HELP)
    sub = parser.add_subparsers(dest="goal_kind", metavar="{com,pose,posture,scenario}", required=True)
    com = sub.add_parser("com", help="CoM goal in the world frame (m)")
    for axis in "xyz":
        com.add_argument(axis, type=float, help=f"{axis} (m, world frame)")
    com.add_argument("--duration", type=float, help="seconds to reach it (default: the task manager's)")
    pose = sub.add_parser("pose", help="pose goal of a task frame in the world frame")
    pose.add_argument("task", help="pose task: chest, base, left_hand, right_hand, left_foot, right_foot")
    for axis in "xyz":
        pose.add_argument(axis, type=float, help=f"{axis} (m, world frame)")
    pose.add_argument("--rpy", type=float, nargs=3, metavar=("R", "P", "Y"), help="orientation, degrees (world axes)")
    pose.add_argument("--duration", type=float, help="seconds to reach it (default: the task manager's)")
    pose.add_argument(
        "--robot",
        default=None,
        help="robot (for the current orientation; default: the running task manager's, from its status)",
    )
    posture = sub.add_parser("posture", help="joint positions (rad) for the named joints")
    posture.add_argument("joints", nargs="+", metavar="JOINT=RAD")
    posture.add_argument("--duration", type=float, default=2.0, help="seconds to reach them (default 2)")
    scenario = sub.add_parser("scenario", help="run a named scenario (config/scenarios)")
    scenario.add_argument("name")
    scenario.add_argument("--gains", default="", help="gain set (bowing: a or b)")
    for kind in (com, pose, posture, scenario):
        # also after the goal's arguments; SUPPRESS: no default here to override a --timeout given before
        kind.add_argument("--timeout", type=float, default=argparse.SUPPRESS, help=TIMEOUT_HELP)


def _duration(msg, seconds: float):
    msg.sec, msg.nanosec = divmod(int(round(seconds * 1e9)), 1_000_000_000)


def _single_waypoint(ros, task: str, xyz, quat, seconds: float):
    from hrp_qp_control.ros.conversions import set_quat_xyzw, set_xyz

    get = ros.msgs.get
    traj = get("trajectory_msgs/msg/MultiDOFJointTrajectory")()
    traj.header.frame_id = "world"
    traj.joint_names = [task]
    tf = get("geometry_msgs/msg/Transform")()
    set_xyz(tf.translation, xyz)
    set_quat_xyzw(tf.rotation, quat)
    point = get("trajectory_msgs/msg/MultiDOFJointTrajectoryPoint")(transforms=[tf])
    _duration(point.time_from_start, seconds)
    traj.points = [point]
    return traj


def _current_orientation(ros, node, robot_file: str, task: str, timeout: float):
    """The task frame's orientation (xyzw) at one state read from /joint_states + /floating_base/odom."""
    from hrp_qp_control.robot.description import RobotDescription
    from hrp_qp_control.robot.state import rotation_to_quaternion
    from hrp_qp_control.tasking.task_manager import ConfigurationMeasure
    from hrp_qp_control.params.common import state_check_defaults
    from hrp_qp_control.ros.state_input import StateInput

    robot = RobotDescription.load(robot_file)
    if task not in robot.frames:
        raise ValueError(f"unknown pose task '{task}' (pose tasks: {', '.join(robot.frames)})")
    states, got = StateInput(robot, **state_check_defaults()), []
    keep = lambda arrival: got.append(arrival.state) if arrival.state is not None else None
    states.subscribe(ros, node, ros.QOS_STATE, keep, guard=lambda fn, what: fn)
    if not ros.spin_until(node, lambda: bool(got), timeout):
        raise TimeoutError(f"no robot state within {timeout:g} s to read the {task} orientation from; pass --rpy")
    rot = ConfigurationMeasure(robot)(got[0].q)[task].rot
    assert rot is not None  # a frame's measure is a pose
    return rotation_to_quaternion(rot)


def _message(ros, node, args, status: dict):
    """(type, topic, message) of the goal."""
    from hrp_qp_control.tasking.scenario import rpy_matrix
    from hrp_qp_control.robot.state import rotation_to_quaternion
    from hrp_qp_control.ros.conversions import set_quat_xyzw, set_xyz

    get = ros.msgs.get
    kind = args.goal_kind
    if kind == "com":
        if args.duration is not None:
            return (
                get("trajectory_msgs/msg/MultiDOFJointTrajectory"),
                "/task_manager/com/trajectory",
                _single_waypoint(ros, "com", (args.x, args.y, args.z), (0.0, 0.0, 0.0, 1.0), args.duration),
            )
        msg = get("geometry_msgs/msg/PointStamped")()
        msg.header.frame_id = "world"
        set_xyz(msg.point, (args.x, args.y, args.z))
        return type(msg), "/task_manager/com_goal", msg
    if kind == "pose":
        quat = (
            rotation_to_quaternion(rpy_matrix(args.rpy))
            if args.rpy is not None
            else _current_orientation(ros, node, args.robot or status.get("robot", ""), args.task, args.timeout)
        )
        if args.duration is not None:
            return (
                get("trajectory_msgs/msg/MultiDOFJointTrajectory"),
                f"/task_manager/{args.task}/trajectory",
                _single_waypoint(ros, args.task, (args.x, args.y, args.z), quat, args.duration),
            )
        msg = get("geometry_msgs/msg/PoseStamped")()
        msg.header.frame_id = "world"
        set_xyz(msg.pose.position, (args.x, args.y, args.z))
        set_quat_xyzw(msg.pose.orientation, quat)
        return type(msg), f"/task_manager/{args.task}/pose_goal", msg
    if kind == "posture":
        names, values = [], []
        for item in args.joints:
            name, sep, value = item.partition("=")
            if not sep:
                raise ValueError(f"posture: expected JOINT=RAD, got {item!r}")
            names.append(name)
            values.append(float(value))
        msg = get("trajectory_msgs/msg/JointTrajectory")(joint_names=names)
        point = get("trajectory_msgs/msg/JointTrajectoryPoint")(positions=values)
        _duration(point.time_from_start, args.duration)
        msg.points = [point]
        return type(msg), "/task_manager/posture_goal", msg
    text = args.name + (f":{args.gains}" if args.gains else "")
    return get("std_msgs/msg/String"), "/task_manager/scenario", get("std_msgs/msg/String")(data=text)


def _counts(status: dict) -> tuple[int, int]:
    return int(status["accepted_goals"]), int(status["rejections"])


def _verdict(before: dict, now: dict) -> str | None:
    """What the status `now` says of one goal sent after `before`, by the counts: the status also changes
    for other reasons (phase, contacts). Another goal sent at the same moment can be taken for this one."""
    (accepted0, rejected0), (accepted, rejected) = _counts(before), _counts(now)
    # a goal accepted on arrival and rejected at the next update can be counted in one status
    if rejected > rejected0:
        return f"rejected: {now['last_rejection']}"
    if accepted > accepted0:
        return "accepted"
    return None


def run(args) -> int:
    from hrp_qp_control import ros
    from hrp_qp_control.ros.middleware.oneshot import publish_once

    ros.init(["hrpqp", "--ros-args", "-r", "__node:=hrpqp_goal"])
    try:
        node = ros.Node("hrpqp_goal")
        statuses = []
        node.create_subscription(
            ros.msgs.get("diagnostic_msgs/msg/DiagnosticStatus"),
            STATUS,
            lambda m: statuses.append({v.key: v.value for v in m.values}),
            ros.qos_of(ros.QosSpec(reliable=True, depth=10, transient_local=True)),
        )
        try:
            if not ros.spin_until(node, lambda: bool(statuses), args.timeout):
                raise TimeoutError(f"no {STATUS} within {args.timeout:g} s: is the task manager running?")
            msg_type, topic, msg = _message(ros, node, args, statuses[-1])
            before = statuses[-1]
            publish_once(
                ros, node, msg_type, topic, msg, ros.qos_of(ros.QosSpec(reliable=True, depth=10)), args.timeout
            )
            answer = lambda: _verdict(before, statuses[-1])
            if not ros.spin_until(node, answer, args.timeout):
                raise TimeoutError(
                    f"published on {topic}, but no {STATUS} counted it (accepted or rejected) within {args.timeout:g} s"
                )
        except (ValueError, TimeoutError) as e:  # ConfigError (a bad --robot) is a ValueError
            print(f"hrpqp goal: {e}", file=sys.stderr)
            return 1
        verdict = answer()
        print(f"{topic}: {verdict}")
        return 0 if verdict == "accepted" else 1
    finally:
        ros.shutdown()
