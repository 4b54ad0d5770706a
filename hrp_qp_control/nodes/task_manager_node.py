"""`task_manager` node: goal topics in, sampled LSPB references and contact switches out.

Goals (ros/goal_input.py: reliable, queued up to 1000 per topic so that a flood loses none; handled
in arrival order per topic; a rejected goal is logged with its reason and counted, the current
references stay in force, the node never dies on a bad message) go to the TaskManager core
(tasking/task_manager.py); what it computes goes to the controller (ros/task_manager_output.py:
/controller/reference/{cartesian,posture}, /controller/task_settings).
Status (latched, on change):
  /task_manager/status                diagnostic_msgs/DiagnosticStatus    message = phase; values: phase, scenario,
                                      active_contacts, pending_releases, rejections, last_rejection, accepted_goals,
                                      state_rejects (states failing their checks, skipped), restarts (new
                                      simulations followed), robot (the robot file)

Timing: the node reads the state (ros/state_input.py, sim time) and runs the core every
`update_period` of sim time on the state of that stamp (the states between are not decoded); what an update computes from the state at
t takes effect at t + `reference_lead` (the messages' stamps), so the controller applies it at a
known sim time whatever the transport delay.

A new simulation (a state stamped before the last one: the state stream is in order, so only a
restarted simulator goes back) is said once and followed: the core drops everything timed on the
old simulation (references, scenario, pending contact switches) and holds the new state, the
node forgets its unsent references and settings, and the update grid starts again on the new
timeline. Queued goals stay. The configured `scenario` is not run again: it runs once, at the
node's first state; a new simulation is held until a goal or a scenario arrives.
"""

from __future__ import annotations

import sys
import time

from hrp_qp_control.params.task_manager import TASK_MANAGER_PARAMS
from hrp_qp_control.ros.startup import node_params

SUMMARY = "Task manager: goal and trajectory topics, LSPB references, contact switches, scenarios."
PARAMS_FILE, SECTION = "task_manager.yaml", "task_manager"
NODE_PARAMS = node_params(TASK_MANAGER_PARAMS)  # the parameters not in the params file
GOAL_STATUS_INTERVAL = 0.02  # wall s: a goal's status waits for the next update if one went out this recently


class TaskManagerNode:
    def __init__(self, ros, node, values: dict):
        from hrp_qp_control.params.task_manager import TaskManagerParams
        from hrp_qp_control.robot.description import RobotDescription
        from hrp_qp_control.ros import goal_input
        from hrp_qp_control.ros.startup import guarded
        from hrp_qp_control.ros.state_input import StateInput
        from hrp_qp_control.ros.task_manager_output import STATUS, STATUS_QOS, ReferenceOutput
        from hrp_qp_control.tasking.task_manager import ConfigurationMeasure, TaskManager

        self.ros, self.node, self.log = ros, node, node.get_logger()
        params = TaskManagerParams.from_values(values)  # checked (ConfigError naming the key)
        self.values = values
        ns = lambda name: int(round(float(values[name]) * 1e9))  # checked by the schema, with the rules between them
        self.update_ns, self.lead_ns = ns("update_period"), ns("reference_lead")
        self.robot = RobotDescription.load(values["robot"])
        self.out = ReferenceOutput(
            ros, node, self.robot.joint_names, ns("control_period"), self.update_ns, ns("min_reference_interval")
        )
        self.rejections = 0  # malformed messages, on top of the core's rejections
        self.last_rejection: str | None = None  # the latest of either
        self.accepted = 0
        self.tm = TaskManager(self.out.relay, self.robot, params, on_reject=self._on_core_reject)
        self.measure = ConfigurationMeasure(self.robot)
        self.states = StateInput(self.robot, values["joint_range_tolerance"], values["max_joint_speed"])
        self._status_key: tuple | None = None
        self._status_wall = -GOAL_STATUS_INTERVAL
        self.started = False
        self.next_update: int | None = None  # the stamp of the next update, on the update grid
        self._last_seen: int | None = None  # the stamp of the last state message (read or not)
        self._decided: dict[int, bool] = {}  # the latest stamps: read or not (`_wanted`)
        self.unread_states = 0  # state messages left undecoded (off the update grid)
        self.restarts = 0

        self.status_types = (
            ros.msgs.get("diagnostic_msgs/msg/DiagnosticStatus"),
            ros.msgs.get("diagnostic_msgs/msg/KeyValue"),
        )
        self.pub_status = node.create_publisher(self.status_types[0], STATUS, ros.qos_of(STATUS_QOS))
        self.guard = lambda fn, what: guarded(fn, self._reject, what)
        goal_input.subscribe(ros, node, self.tm.pose_tasks, self._submit, self._scenario, self._reject, self.guard)
        self.publish_status(force=True)

    # -- set-up -----------------------------------------------------------------------------------
    def wait_for_controller(self) -> bool:
        if not self.values["wait_for_controller"]:
            return True
        while self.ros.ok():
            if self.ros.spin_until(self.node, self.out.controller_subscribed, 5.0):
                return True
            self.log.info("waiting for the controller to subscribe to the references")
        return False

    def subscribe_state(self):
        from hrp_qp_control.ros.state_topics import STATE_STREAM_QOS

        guard = lambda fn, what: self.guard(fn, "state")
        qos = self.ros.qos_of(STATE_STREAM_QOS)
        self.states.subscribe(self.ros, self.node, qos, self._arrived, guard, wanted=self._wanted)
        self.log.info(
            f"ready: {self.robot.summary()}; goal topics for com, posture and {', '.join(self.tm.pose_tasks)}"
        )

    # -- goals ------------------------------------------------------------------------------------
    def _on_core_reject(self, reason: str):
        self.last_rejection = reason
        self.log.warn(
            f"goal rejected: {reason} ({self._rejection_count()} so far; logged at most once a second, "
            "all in the status)",
            throttle_duration_sec=1.0,
        )

    def _reject(self, reason: str):
        self.rejections += 1
        self._on_core_reject(reason)
        self.publish_status(goal=True)

    def _rejection_count(self) -> int:
        return self.tm.status().rejections + self.rejections

    def _submit(self, goal):
        if self.tm.submit(goal):
            self.accepted += 1
        self.publish_status(goal=True)

    def _scenario(self, request):
        from hrp_qp_control.robot.description import ConfigError

        try:
            self.tm.run_scenario(request.name, request.gain_set)
        except (ConfigError, FileNotFoundError, OSError) as e:
            return self._reject(f"scenario '{request.text}': {e}")
        self.accepted += 1
        self.log.info(f"scenario {request.name} starts at the next update")
        self.publish_status()

    # -- the update -------------------------------------------------------------------------------
    def _wanted(self, stamp: int | None) -> bool:
        """Is the state of `stamp` read: one on the update grid that is due, or one stamped before the
        message before it (a new simulation)? The others (three in four at the default rates) are
        left undecoded. The first half of a stamp decides for both (the update grid moves between)."""
        if stamp is None:
            return True
        want = self._decided.get(stamp)
        if want is None:
            last = self._last_seen
            if last is None or stamp < last:
                want = True
            else:
                want = stamp % self.update_ns == 0 if self.next_update is None else stamp >= self.next_update
            self._decided[stamp] = want
            if len(self._decided) > 8:
                del self._decided[next(iter(self._decided))]
        self._last_seen = stamp
        self.unread_states += not want
        return want

    def _arrived(self, arrival):
        """A state message: a rejected one is skipped and counted; a state on the update grid updates."""
        if arrival.rejected is not None:
            total = self.states.rejects.total
            self.log.warn(f"state skipped ({total} so far): {arrival.rejected}", throttle_duration_sec=1.0)
            return
        state = arrival.state
        if state is None:
            return
        if arrival.new_simulation:
            self._new_simulation(state.stamp)
        stamp = state.stamp
        # the first state on the update grid, then every update_period (a missed state delays one update)
        if (self.next_update is not None and stamp < self.next_update) or (
            self.next_update is None and stamp % self.update_ns
        ):
            return
        self.next_update = (stamp // self.update_ns + 1) * self.update_ns
        if not self.started:
            self.started = True
            self._configured_scenario()
        self.out.relay.now_ns = stamp + self.lead_ns
        self.tm.update(self.out.relay.now_ns * 1e-9, self.measure(state.q))
        self.out.flush()
        self.publish_status()

    def _configured_scenario(self):
        from hrp_qp_control.ros.goal_input import Rejected, scenario_request

        name, gain_set = self.values["scenario"], self.values["gain_set"]
        if name:
            try:
                self._scenario(scenario_request(name + (f":{gain_set}" if gain_set else "")))
            except Rejected as e:
                self._reject(str(e))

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
        self.out.forget()
        self.next_update = None  # the next state on the grid is the first update

    # -- status -----------------------------------------------------------------------------------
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
            "state_rejects": str(self.states.rejects.total),
            "restarts": str(self.restarts),
            "robot": str(self.robot.source),
        }

    def publish_status(self, force: bool = False, goal: bool = False):
        """On change; after a goal at most every GOAL_STATUS_INTERVAL (a goal flood would otherwise be a
        status flood), the next update or spin publishing what was held back."""
        from hrp_qp_control.ros.task_manager_output import status_msg

        now = time.monotonic()
        if goal and now - self._status_wall < GOAL_STATUS_INTERVAL:
            return
        values = self.status()
        key = tuple(values.items())
        if not force and key == self._status_key:
            return
        self._status_key, self._status_wall = key, now
        self.pub_status.publish(status_msg(self.status_types, values))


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
            f"stopped: phase '{s['phase']}', rejections {s['rejections']}, accepted goals {s['accepted_goals']}, "
            f"state messages unread (off the update grid) {manager.unread_states}"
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
