"""`task_manager` node: goal topics in, sampled LSPB references and contact switches out.

Goals (reliable, queued up to 1000 per topic so that a flood loses none; handled in arrival
order per topic; rejected goals are logged with their reason and counted, the current references
stay in force, the node never dies on a bad message):
  /task_manager/com_goal              geometry_msgs/PointStamped          CoM goal, frame `world`, default duration
  /task_manager/<task>/pose_goal      geometry_msgs/PoseStamped           one per pose task of the robot description
  /task_manager/<task>/trajectory     trajectory_msgs/MultiDOFJointTrajectory  timed pose waypoints
                                      (`com/trajectory`: one waypoint = a CoM goal reached at its time_from_start)
  /task_manager/posture_goal          trajectory_msgs/JointTrajectory     timed joint waypoints (named joints only)
  /task_manager/scenario              std_msgs/String                     `NAME` or `NAME:GAIN_SET` of config/scenarios
                                      (names only: letters, digits, `_`, `-`; never a path)
Status (latched, on change):
  /task_manager/status                diagnostic_msgs/DiagnosticStatus    message = phase; values: phase, scenario,
                                      active_contacts, pending_releases, rejections, last_rejection, accepted_goals,
                                      state_rejects (states failing ros/validation.py, skipped), restarts (new
                                      simulations followed), robot (the robot file)
To the controller (ros/reference_topics.py): /controller/reference/{cartesian,posture}, /controller/task_settings.

Timing: the node reads /joint_states + /floating_base/odom (sim time) and runs the TaskManager core
every `update_period` of sim time on the state of that stamp; what an update computes from the
state at t takes effect at t + `reference_lead` (the messages' stamps), so the controller applies
it at a known sim time whatever the transport delay.

A new simulation (a state stamped before the last update: the state stream is in order, so only a
restarted simulator goes back) is said once and followed: the core drops everything timed on the
old simulation (references, scenario, pending contact switches) and holds the new state, the
node forgets its unsent references and settings, and the update grid starts again on the new
timeline. Queued goals stay. The configured `scenario` is not run again: it runs once, at the
node's first state; a new simulation is held until a goal or a scenario arrives.
"""

from __future__ import annotations

import re
import sys
import time

from hrp_qp_control.params.task_manager import TASK_MANAGER_PARAMS
from hrp_qp_control.ros.node_params import NodeParam

SUMMARY = "Task manager: goal and trajectory topics, LSPB references, contact switches, scenarios."
PARAMS_FILE, SECTION = "task_manager.yaml", "task_manager"
# The parameters not in the params file (all are defined in TASK_MANAGER_PARAMS).
NODE_PARAMS: dict[str, NodeParam] = {
    p.name: NodeParam(p.default, p.help()) for p in TASK_MANAGER_PARAMS.params if not p.in_file
}
GOAL_DEPTH = 1000  # a second of a 1 kHz goal flood waits in the reader rather than being overwritten
SCENARIO_NAME = re.compile(r"[A-Za-z0-9_-]+")
GOAL_STATUS_INTERVAL = 0.02  # wall s: a goal's status waits for the next update if one went out this recently


def manager_params(values: dict):
    """TaskManagerParams from the flat node parameters (ConfigError naming a bad key)."""
    from hrp_qp_control.params.task_manager import TaskManagerParams

    return TaskManagerParams.from_values(values)


class ControllerRelay:
    """The controller API the TaskManager core drives, recorded for publishing after each update."""

    def __init__(self):
        self.now_ns = 0
        self.references: list[tuple[str, object, int]] = []  # (task, reference, effective stamp)
        self.settings: dict[tuple, object] = {}

    def _setting(self, kind, name, values):
        from hrp_qp_control.ros.reference_topics import Setting

        self.settings[(kind, name)] = Setting(kind, name, self.now_ns, tuple(values))

    def set_reference(self, task, ref):
        self.references.append((task, ref, self.now_ns))

    def set_task_gains(self, task, kp, kv):
        self._setting("gains", task, (("kp", float(kp)), ("kv", float(kv))))

    def set_task_weight(self, task, weight):
        self._setting("weight", task, (("weight", float(weight)),))

    def set_contact(self, sole, active, t=None):
        self._setting("contact", sole, (("active", bool(active)),))


class TaskManagerNode:
    def __init__(self, ros, node, values: dict):
        from hrp_qp_control.robot.description import RobotDescription
        from hrp_qp_control.tasking.task_manager import ConfigurationMeasure, TaskManager
        from hrp_qp_control.ros import reference_topics as rt
        from hrp_qp_control.ros import state_topics as st

        self.ros, self.node, self.rt, self.st = ros, node, rt, st
        self.log = node.get_logger()
        params = manager_params(values)
        self.values = values
        self.period_ns = int(round(float(values["reference_period"]) * 1e9))
        self.update_ns = int(round(float(values["update_period"]) * 1e9))
        self.lead_ns = int(round(float(values["reference_lead"]) * 1e9))
        for name, ns in (("update_period", self.update_ns), ("reference_lead", self.lead_ns)):
            if ns <= 0 or ns % self.period_ns:
                raise ValueError(f"{name} must be a positive multiple of reference_period")
        self.ref_interval_ns = int(round(float(values["min_reference_interval"]) * 1e9))
        if not 0 <= self.ref_interval_ns <= self.lead_ns - self.update_ns:
            raise ValueError("min_reference_interval must be in [0, reference_lead - update_period]")
        self._unsent: dict[str, tuple] = {}  # task -> (t0, reference): the newest one not published yet
        self._sent_at: dict[str, int] = {}  # task -> update stamp of its last published reference
        self.robot = RobotDescription.load(values["robot"])
        self.relay = ControllerRelay()
        self.rejections = 0  # malformed messages, on top of the core's rejections
        self.last_rejection: str | None = None  # the latest of either
        self.accepted = 0
        self.tm = TaskManager(self.relay, self.robot, params, on_reject=self._on_core_reject)
        self.measure = ConfigurationMeasure(self.robot)
        self.order = st.JointOrder(self.robot.joint_names)
        from hrp_qp_control.ros import validation

        self.validation, self.state_rejects = validation, validation.Rejects()
        self.state_names = validation.JointNames(self.robot.joint_names)
        self.state_limits = validation.StateLimits(self.robot.position_limits)
        self.pairing = st.StatePairing()
        self._status_key = None
        self._status_wall = -GOAL_STATUS_INTERVAL
        self.started = False
        self.last_update: int | None = None  # stamp of the state of the last update
        self.next_update: int | None = None
        self.restarts = 0
        self.sent_cartesian = self.sent_posture = 0

        msg = ros.msgs.get
        self.Multi = msg("trajectory_msgs/msg/MultiDOFJointTrajectory")
        self.multi_types = (
            self.Multi,
            msg("trajectory_msgs/msg/MultiDOFJointTrajectoryPoint"),
            msg("geometry_msgs/msg/Transform"),
            msg("geometry_msgs/msg/Twist"),
        )
        self.JT = msg("trajectory_msgs/msg/JointTrajectory")
        self.jt_types = (self.JT, msg("trajectory_msgs/msg/JointTrajectoryPoint"))
        diag = msg("diagnostic_msgs/msg/DiagnosticArray")
        self.settings_types = (diag, msg("diagnostic_msgs/msg/DiagnosticStatus"), msg("diagnostic_msgs/msg/KeyValue"))
        self.Status, self.KeyValue = self.settings_types[1], self.settings_types[2]
        ref_qos = ros.qos_of(ros.QosSpec(reliable=True, depth=100))
        latched = lambda depth: ros.qos_of(ros.QosSpec(reliable=True, depth=depth, transient_local=True))
        self.pub_cartesian = node.create_publisher(self.Multi, rt.CARTESIAN_REFERENCE, ref_qos)
        self.pub_posture = node.create_publisher(self.JT, rt.POSTURE_REFERENCE, ref_qos)
        self.pub_settings = node.create_publisher(diag, rt.TASK_SETTINGS, latched(20))
        self.pub_status = node.create_publisher(self.Status, "/task_manager/status", latched(1))

        goal_qos = ros.qos_of(ros.QosSpec(reliable=True, depth=GOAL_DEPTH))
        # a goal burst is taken whole before the next state: one reference message for all of it
        sub = lambda t, topic, fn: ros.create_draining_subscription(
            node, msg(t), topic, self._guard(topic, fn), goal_qos, GOAL_DEPTH
        )
        sub("geometry_msgs/msg/PointStamped", "/task_manager/com_goal", self._on_com)
        sub("trajectory_msgs/msg/JointTrajectory", "/task_manager/posture_goal", self._on_posture)
        sub("std_msgs/msg/String", "/task_manager/scenario", self._on_scenario)
        sub("trajectory_msgs/msg/MultiDOFJointTrajectory", "/task_manager/com/trajectory", self._on_com_trajectory)
        for task in self.tm.pose_tasks:
            sub(
                "geometry_msgs/msg/PoseStamped",
                f"/task_manager/{task}/pose_goal",
                lambda m, task=task: self._on_pose(task, m),
            )
            sub(
                "trajectory_msgs/msg/MultiDOFJointTrajectory",
                f"/task_manager/{task}/trajectory",
                lambda m, task=task: self._on_trajectory(task, m),
            )
        self.publish_status(force=True)

    # -- set-up -----------------------------------------------------------------------------------
    def wait_for_controller(self) -> bool:
        if not self.values["wait_for_controller"]:
            return True
        pubs = (self.pub_cartesian, self.pub_posture, self.pub_settings)
        ready = lambda: all(p.get_subscription_count() >= 1 for p in pubs)
        while self.ros.ok():
            if self.ros.spin_until(self.node, ready, 5.0):
                return True
            self.log.info("waiting for the controller to subscribe to the references")
        return False

    def subscribe_state(self):
        ros, st, msg = self.ros, self.st, self.ros.msgs.get
        stream = ros.qos_of(st.STATE_STREAM_QOS)
        self.node.create_subscription(
            msg("sensor_msgs/msg/JointState"),
            st.JOINT_STATES,
            self._guard("state", lambda m: self._state(st.JOINT_STATES, m)),
            stream,
        )
        self.node.create_subscription(
            msg("nav_msgs/msg/Odometry"), st.ODOM, self._guard("state", lambda m: self._state(st.ODOM, m)), stream
        )
        self.log.info(
            f"ready: {self.robot.summary()}; goal topics for com, posture and {', '.join(self.tm.pose_tasks)}"
        )

    # -- callbacks ----------------------------------------------------------------------------------
    def _guard(self, what, fn):
        def call(msg):
            try:
                fn(msg)
            except Exception as e:  # noqa: BLE001 - a bad message must never stop the node
                self._reject(f"{what}: {type(e).__name__}: {e}")

        return call

    def _state(self, topic, m):
        """A state message, validated whole (ros/validation.py): a bad one is skipped and counted."""
        v = self.validation
        try:
            if topic == self.st.ODOM:
                v.odometry(m, self.state_limits)
            else:
                v.joint_state(m, self.state_names, self.state_limits)
        except v.Invalid as e:
            reason = self.state_rejects.add(topic, e)
            self.log.warn(f"state skipped ({self.state_rejects.total} so far): {reason}", throttle_duration_sec=1.0)
            return
        self._paired(self.pairing.add_odom(m) if topic == self.st.ODOM else self.pairing.add_joints(m))

    def _on_core_reject(self, reason: str):
        self.last_rejection = reason
        self.log.warn(
            f"goal rejected: {reason} ({self._rejection_count()} so far; logged at most once a second, "
            "all in the status)",
            throttle_duration_sec=1.0,
        )

    def _reject(self, reason: str):
        self.rejections += 1
        self.last_rejection = reason
        self.log.warn(
            f"goal rejected: {reason} ({self._rejection_count()} so far; logged at most once a second, "
            "all in the status)",
            throttle_duration_sec=1.0,
        )
        self.publish_status(goal=True)

    def _rejection_count(self) -> int:
        return self.tm.status().rejections + self.rejections

    def _submit(self, goal):
        if self.tm.submit(goal):
            self.accepted += 1
        self.publish_status(goal=True)

    def _on_com(self, m):
        from hrp_qp_control.tasking.goals import ComGoal

        p = m.point
        self._submit(ComGoal((p.x, p.y, p.z), frame_id=m.header.frame_id))

    def _on_pose(self, task, m):
        from hrp_qp_control.tasking.goals import PoseGoal

        p, q = m.pose.position, m.pose.orientation
        self._submit(PoseGoal(task, (p.x, p.y, p.z), (q.x, q.y, q.z, q.w), frame_id=m.header.frame_id))

    def _waypoints(self, m):
        times = tuple(self.st.time_to_ns(p.time_from_start) * 1e-9 for p in m.points)
        if any(len(p.transforms) != 1 for p in m.points):
            raise ValueError("every waypoint needs exactly one transform")
        pos = tuple(
            (p.transforms[0].translation.x, p.transforms[0].translation.y, p.transforms[0].translation.z)
            for p in m.points
        )
        rot = tuple(
            (
                p.transforms[0].rotation.x,
                p.transforms[0].rotation.y,
                p.transforms[0].rotation.z,
                p.transforms[0].rotation.w,
            )
            for p in m.points
        )
        return times, pos, rot

    def _on_trajectory(self, task, m):
        from hrp_qp_control.tasking.goals import PoseTrajectoryGoal

        times, pos, rot = self._waypoints(m)
        self._submit(PoseTrajectoryGoal(task, times, pos, rot, frame_id=m.header.frame_id))

    def _on_com_trajectory(self, m):
        from hrp_qp_control.tasking.goals import ComGoal

        times, pos, _ = self._waypoints(m)
        if len(times) != 1:
            return self._reject(f"com trajectory: one waypoint (the goal and its time) expected, got {len(times)}")
        self._submit(ComGoal(pos[0], frame_id=m.header.frame_id, duration=times[0]))

    def _on_posture(self, m):
        from hrp_qp_control.tasking.goals import PostureGoal

        times = tuple(self.st.time_to_ns(p.time_from_start) * 1e-9 for p in m.points)
        positions = tuple(tuple(p.positions) for p in m.points)
        self._submit(PostureGoal(tuple(m.joint_names), times, positions))

    def _on_scenario(self, m):
        from hrp_qp_control.robot.description import ConfigError

        name, _, gain_set = m.data.strip().partition(":")
        if not SCENARIO_NAME.fullmatch(name) or (gain_set and not SCENARIO_NAME.fullmatch(gain_set)):
            return self._reject(f"scenario {m.data[:80]!r}: not NAME or NAME:GAIN_SET (letters, digits, _ and -)")
        try:
            self.tm.run_scenario(name, gain_set or None)
        except (ConfigError, FileNotFoundError, OSError) as e:
            return self._reject(f"scenario '{m.data}': {e}")
        self.accepted += 1
        self.log.info(f"scenario {name} starts at the next update")
        self.publish_status()

    # -- the update -----------------------------------------------------------------------------------
    def _paired(self, pair):
        if pair is None:
            return
        stamp = self.st.time_to_ns(pair[0].header.stamp)
        if self.last_update is not None and stamp < self.last_update:
            self._new_simulation(stamp)
        if self.next_update is not None and stamp < self.next_update:
            return
        # the first state on the update grid, then every update_period (a missed state delays one update)
        if self.next_update is None and stamp % self.update_ns:
            return
        self.last_update = stamp
        self.next_update = (stamp // self.update_ns + 1) * self.update_ns
        if not self.started:
            self.started = True
            if self.values["scenario"]:
                self._on_scenario(
                    self.ros.msgs.get("std_msgs/msg/String")(
                        data=self.values["scenario"]
                        + (f":{self.values['gain_set']}" if self.values["gain_set"] else "")
                    )
                )
        state = self.st.robot_state(*pair, self.order)
        self.relay.now_ns = stamp + self.lead_ns
        self.tm.update(self.relay.now_ns * 1e-9, self.measure(state.q))
        self.flush()
        self.publish_status()

    def _new_simulation(self, stamp: int):
        self.restarts += 1
        s = self.tm.status()
        dropped = [f"scenario {s.scenario}"] if s.scenario else []
        if s.pending_releases:
            dropped.append(f"pending releases {','.join(s.pending_releases)}")
        self.log.warn(
            f"state stamp went back to {stamp / 1e9:.3f} s: new simulation, holding the new state"
            + (f" (dropped: {'; '.join(dropped)})" if dropped else "")
        )
        self.tm.reset()
        # Settings are re-published with every update and stamped on the old timeline: the contact
        # switches among them would act at those times on the new one. The controller keeps the gains
        # and weights it has.
        self.relay.settings.clear()
        self._unsent.clear()
        self._sent_at.clear()
        self.last_update = self.next_update = None  # the next state on the grid is the first update

    def flush(self):
        """Publish the update's references, then the settings with the sync heartbeat: everything
        taking effect before the next update's stamps (now + update_period) is out."""
        rt, relay = self.rt, self.relay
        # A task's newest reference replaces an unsent older one, and a task gets at most one reference
        # per min_reference_interval: a flood of goals would otherwise become a flood of long
        # reference messages (a 2 s one: ~4 ms to build here, ~2 ms for the controller to take and
        # decode). A deferred reference still arrives before its stamp (interval <= lead - update period).
        for task, ref, t0 in relay.references:
            self._unsent[task] = (t0, ref)
        due = [
            task
            for task in self._unsent
            if relay.now_ns - self._sent_at.get(task, relay.now_ns - self.ref_interval_ns) >= self.ref_interval_ns
        ]
        for task in due:
            t0, ref = self._unsent.pop(task)
            self._sent_at[task] = relay.now_ns
            if task == "posture":
                self.pub_posture.publish(
                    rt.posture_reference_msg(self.jt_types, self.robot.joint_names, ref, t0, self.period_ns)
                )
                self.sent_posture += 1
            else:
                self.pub_cartesian.publish(rt.cartesian_reference_msg(self.multi_types, task, ref, t0, self.period_ns))
                self.sent_cartesian += 1
        relay.references.clear()
        sync = rt.Sync(relay.now_ns + self.update_ns - 1, self.sent_cartesian, self.sent_posture)
        self.pub_settings.publish(rt.settings_msg(self.settings_types, relay.settings.values(), relay.now_ns, sync))

    def status(self) -> dict:
        s = self.tm.status()
        return {
            "phase": s.phase,
            "scenario": s.scenario or "",
            "active_contacts": ",".join(s.active_contacts),
            "pending_releases": ",".join(s.pending_releases),
            "rejections": str(s.rejections + self.rejections),
            "last_rejection": self.last_rejection or "",
            "accepted_goals": str(self.accepted),
            "state_rejects": str(self.state_rejects.total),
            "restarts": str(self.restarts),
            "robot": str(self.robot.source),
        }

    def publish_status(self, force: bool = False, goal: bool = False):
        """On change; after a goal at most every GOAL_STATUS_INTERVAL (a goal flood would otherwise be a
        status flood), the next update or spin publishing what was held back."""
        now = time.monotonic()
        if goal and now - self._status_wall < GOAL_STATUS_INTERVAL:
            return
        values = self.status()
        key = tuple(values.items())
        if not force and key == self._status_key:
            return
        self._status_key, self._status_wall = key, now
        level = self.Status.WARN if values["phase"].startswith("aborted") else self.Status.OK
        self.pub_status.publish(
            self.Status(
                level=level,
                name="task_manager",
                message=values["phase"],
                hardware_id="hrp_qp_control",
                values=[self.KeyValue(key=k, value=v) for k, v in values.items()],
            )
        )


def main(argv: list[str] | None = None) -> int:
    from hrp_qp_control.ros.startup import run_node

    def run(ros, node, manager):
        if manager.wait_for_controller():
            manager.subscribe_state()
            while ros.ok():  # ros.spin, and the status a goal held back goes out within GOAL_STATUS_INTERVAL
                ros.spin_once(node, timeout_sec=GOAL_STATUS_INTERVAL)
                manager.publish_status()
        s = manager.status()
        node.get_logger().info(
            f"stopped: phase '{s['phase']}', rejections {s['rejections']}, accepted goals {s['accepted_goals']}"
        )

    return run_node(
        "task_manager",
        SUMMARY,
        __doc__,
        PARAMS_FILE,
        SECTION,
        NODE_PARAMS,
        TaskManagerNode,
        run,
        argv,
        descriptions={p.name: p.help() for p in TASK_MANAGER_PARAMS.params},
    )


if __name__ == "__main__":
    sys.exit(main())
