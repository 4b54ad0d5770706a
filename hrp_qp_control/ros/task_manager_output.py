"""What the task manager publishes: the references and settings its core computes, for the controller
(ros/reference_topics.py), and its status.

The TaskManager core drives a controller API (`ControllerRelay`); what it calls during one update is
recorded, stamped `now_ns` (the update's state + reference_lead), and `flush` publishes it: the
references, then the full set of settings with the sync heartbeat (everything taking effect before
the next update's stamps is out). A task's newest reference replaces an unsent older one, and a task
gets at most one reference per `min_reference_interval`: a flood of goals would otherwise become a
flood of long reference messages. A deferred reference still arrives before its stamp
(interval <= lead - update period).

  /task_manager/status    diagnostic_msgs/DiagnosticStatus  latched, on change: message = phase
"""

from __future__ import annotations

from . import reference_topics as rt
from .middleware.profiles import QosSpec

STATUS = "/task_manager/status"
STATUS_QOS = QosSpec(reliable=True, depth=1, transient_local=True)
CARTESIAN_TYPE = "trajectory_msgs/msg/MultiDOFJointTrajectory"
POSTURE_TYPE = "trajectory_msgs/msg/JointTrajectory"
SETTINGS_TYPES = (
    "diagnostic_msgs/msg/DiagnosticArray",
    "diagnostic_msgs/msg/DiagnosticStatus",
    "diagnostic_msgs/msg/KeyValue",
)


class ControllerRelay:
    """The controller API the TaskManager core drives, recorded for publishing after each update."""

    def __init__(self) -> None:
        self.now_ns = 0  # the stamp of what the update in progress computes
        self.references: list[tuple[str, object, int]] = []  # (task, reference, effective stamp)
        self.settings: dict[tuple, rt.Setting] = {}

    def _setting(self, kind, name, values):
        self.settings[(kind, name)] = rt.Setting(kind, name, self.now_ns, tuple(values))

    def set_reference(self, task, ref):
        self.references.append((task, ref, self.now_ns))

    def set_task_gains(self, task, kp, kv):
        self._setting("gains", task, (("kp", float(kp)), ("kv", float(kv))))

    def set_task_weight(self, task, weight):
        self._setting("weight", task, (("weight", float(weight)),))

    def set_contact(self, sole, active, t=None):
        self._setting("contact", sole, (("active", bool(active)),))


class ReferenceOutput:
    """The three publishers of the task manager -> controller contract, and what `relay` recorded."""

    def __init__(self, ros, node, joint_names, period_ns: int, update_ns: int, min_interval_ns: int):
        # a reference is hundreds of points: its bytes are written straight from the sample arrays
        # (ros/middleware/trajectory_wire.py); the settings go through the package's codec
        self.settings_types = tuple(ros.codec_message(t) for t in SETTINGS_TYPES)
        refs = ros.qos_of(rt.REFERENCE_QOS)
        self.pub_cartesian = ros.create_wire_publisher(node, CARTESIAN_TYPE, rt.CARTESIAN_REFERENCE, refs)
        self.pub_posture = ros.create_wire_publisher(node, POSTURE_TYPE, rt.POSTURE_REFERENCE, refs)
        self.pub_settings = ros.create_codec_publisher(
            node, SETTINGS_TYPES[0], rt.TASK_SETTINGS, ros.qos_of(rt.SETTINGS_QOS)
        )
        self.joint_names = tuple(joint_names)
        self.period_ns, self.update_ns, self.min_interval_ns = int(period_ns), int(update_ns), int(min_interval_ns)
        self.relay = ControllerRelay()
        self._unsent: dict[str, tuple] = {}  # task -> (t0, reference): the newest one not published yet
        self._sent_at: dict[str, int] = {}  # task -> update stamp of its last published reference
        self.sent_cartesian = self.sent_posture = 0

    def controller_subscribed(self) -> bool:
        pubs = (self.pub_cartesian, self.pub_posture, self.pub_settings)
        return all(p.get_subscription_count() >= 1 for p in pubs)

    def forget(self) -> None:
        """A new simulation: the settings are stamped on the old timeline (the contact switches among
        them would act at those times on the new one), so are the unsent references. The controller
        keeps the gains and weights it has."""
        self.relay.settings.clear()
        self._unsent.clear()
        self._sent_at.clear()

    def flush(self) -> None:
        """Publish the update's references, then the settings with the sync heartbeat."""
        relay, interval = self.relay, self.min_interval_ns
        for task, ref, t0 in relay.references:
            self._unsent[task] = (t0, ref)
        due = [
            task for task in self._unsent if relay.now_ns - self._sent_at.get(task, relay.now_ns - interval) >= interval
        ]
        for task in due:
            t0, ref = self._unsent.pop(task)
            self._sent_at[task] = relay.now_ns
            if task == "posture":
                self.pub_posture.publish(rt.posture_reference_bytes(self.joint_names, ref, t0, self.period_ns))
                self.sent_posture += 1
            else:
                self.pub_cartesian.publish(rt.cartesian_reference_bytes(task, ref, t0, self.period_ns))
                self.sent_cartesian += 1
        relay.references.clear()
        sync = rt.Sync(relay.now_ns + self.update_ns - 1, self.sent_cartesian, self.sent_posture)
        self.pub_settings.publish(rt.settings_msg(self.settings_types, relay.settings.values(), relay.now_ns, sync))


def status_msg(types, values: dict):
    """/task_manager/status: `values` (str -> str); WARN while the phase says aborted."""
    Status, KeyValue = types
    phase = str(values.get("phase", ""))
    return Status(
        level=Status.WARN if phase.startswith("aborted") else Status.OK,
        name="task_manager",
        message=phase,
        hardware_id="hrp_qp_control",
        values=[KeyValue(key=k, value=str(v)) for k, v in values.items()],
    )
