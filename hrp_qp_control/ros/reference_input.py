"""The controller's side of the task-manager contract (ros/reference_topics.py): references and
settings decoded, scheduled at their stamps, applied to the controller before the step of the first
state at or after them; and the task manager's sync heartbeat, for which a lockstep state waits.

At one stamp, settings go before references, in arrival order within each: the task manager
switches a contact (the controller then holds the foot) before it sends the foot's trajectory, and
that order must survive two topics' independent delivery. One arriving after its stamp is applied
at once and counted as late. A setting the controller has already taken at that stamp or a later
one (the task manager re-publishes its settings with every update) is not taken again.
"""

from __future__ import annotations

import heapq
import time
from typing import Callable

from . import reference_topics as rt


class StampQueue:
    """What takes effect at a sim time: a heap ordered by (stamp, settings first, arrival)."""

    def __init__(self):
        self._heap: list[tuple] = []
        self._seq = 0  # arrivals so far (unique: the heap never compares two entries' actions)

    def __len__(self) -> int:
        return len(self._heap)

    @property
    def arrivals(self) -> int:
        return self._seq

    def push(self, stamp: int, what: str, apply: Callable[[], None], setting: bool = False) -> None:
        self._seq += 1
        heapq.heappush(self._heap, (stamp, 0 if setting else 1, self._seq, what, apply))

    def pop_due(self, stamp: int):
        """(due stamp, what, apply) of each entry due at `stamp`, in order (removed as they go)."""
        while self._heap and self._heap[0][0] <= stamp:
            due, _, _, what, apply = heapq.heappop(self._heap)
            yield due, what, apply

    def clear(self) -> None:
        self._heap.clear()


class ReferenceInput:
    """References and settings for `controller` (a WholeBodyController), on the controller's grid
    of `period_ns`; problems are counted (`rejected`, `late`) and said through `log`."""

    def __init__(self, controller, joints, period_ns: int, sync_timeout: float, log):
        """`joints`: the robot's JointMap (ros/state_input.py), for the posture references;
        `sync_timeout`: wall s a lockstep state waits for the task manager's sync (`ready`)."""
        self.ctrl, self.joints, self.period_ns, self.log = controller, joints, int(period_ns), log
        self.sync_timeout = float(sync_timeout)
        self.wait_since: float | None = None  # wall time the state `ready` was asked about began waiting
        self.sync_expired = 0
        self.pending = StampQueue()
        self._settings_seen: dict[tuple, int] = {}
        self.sync: rt.Sync | None = None  # the task manager's latest heartbeat
        self.received_cartesian = self.received_posture = 0
        self.late = 0
        self.rejected = 0
        self._settings_sub = None  # the /controller/task_settings subscription, once subscribed

    def subscribe(self, ros, node, guard, then: Callable[[], None]) -> None:
        """Subscribe the three topics; `guard(fn, what)` makes each callback one that never raises
        (ros/startup.py guarded); `then` runs after each message (the node's lockstep gate)."""
        refs, latched = ros.qos_of(rt.REFERENCE_QOS), ros.qos_of(rt.SETTINGS_QOS)
        # a reference is hundreds of points: its bytes are decoded straight into arrays
        # (ros/middleware/trajectory_wire.py), the settings by the package's codec
        for kind, topic, take in (
            ("trajectory_msgs/msg/MultiDOFJointTrajectory", rt.CARTESIAN_REFERENCE, self.cartesian),
            ("trajectory_msgs/msg/JointTrajectory", rt.POSTURE_REFERENCE, self.posture),
        ):
            ros.create_wire_subscription(node, kind, topic, guard(_then(take, then), topic), refs)
        settings = guard(_then(self.settings, then), rt.TASK_SETTINGS)
        sub = ros.create_codec_subscription(
            node, "diagnostic_msgs/msg/DiagnosticArray", rt.TASK_SETTINGS, settings, latched
        )
        self._settings_sub = sub

    @property
    def task_manager_matched(self) -> bool:
        """A task manager publishes the settings (then lockstep waits for its sync)."""
        return self._settings_sub is not None and self._settings_sub.get_publisher_count() > 0

    def synced(self, stamp: int) -> bool:
        """Everything the task manager makes take effect by `stamp` has arrived."""
        s = self.sync
        return (
            s is not None
            and s.final_until_ns >= stamp
            and self.received_cartesian >= s.cartesian_references
            and self.received_posture >= s.posture_references
        )

    def ready(self, stamp: int) -> bool:
        """Lockstep: may the state at `stamp` be stepped? Once synced, or with no task manager
        matched, or once it waited `sync_timeout` wall seconds (checked whenever a message arrives,
        e.g. the simulator re-sending the state; logged and counted)."""
        if not self.task_manager_matched or self.synced(stamp):
            self.wait_since = None
            return True
        now = time.monotonic()
        if self.wait_since is None:
            self.wait_since = now
        if now - self.wait_since <= self.sync_timeout:
            return False
        self.sync_expired += 1
        self.wait_since = None
        self.log.warn(
            f"no task-manager sync for t = {stamp / 1e9:.3f} s within {self.sync_timeout:g} s: "
            f"stepping without it (expired {self.sync_expired})",
            throttle_duration_sec=1.0,
        )
        return True

    def forget(self) -> None:
        """At a new simulation's first state: what arrived before it was timed on the old one (the task
        manager sees the same state and only then publishes for the new timeline)."""
        self.pending.clear()
        self._settings_seen.clear()
        self.sync = None

    def apply_due(self, stamp: int, last_stamp: int | None) -> None:
        """Apply what takes effect by `stamp` (the state about to be stepped; `last_stamp`: the last one)."""
        for due, what, apply in self.pending.pop_due(stamp):
            if due < stamp and last_stamp is not None and due <= last_stamp:
                self.late += 1
                self.log.warn(f"{what} for t = {due / 1e9:.3f} s applied late, at t = {stamp / 1e9:.3f} s")
            try:
                apply()
            except (KeyError, ValueError) as e:
                self.rejected += 1
                self.log.error(f"{what}: {e}")

    def _reject(self, what: str, reason) -> None:
        self.rejected += 1
        self.log.error(f"{what} rejected: {reason}")

    # -- the three topics -----------------------------------------------------------------------
    def cartesian(self, data: bytes) -> None:
        self.received_cartesian += 1
        try:
            task, ref = rt.decode_cartesian_reference(data, self.period_ns)
        except ValueError as e:
            return self._reject("cartesian reference", e)
        if task not in self.ctrl.tasks or task == "posture":
            return self._reject("cartesian reference", f"unknown task '{task}'")
        self.pending.push(ref.t0_ns, f"{task} reference", lambda: self.ctrl.set_reference(task, ref))

    def posture(self, data: bytes) -> None:
        self.received_posture += 1
        try:
            ref = rt.decode_posture_reference(data, self.joints, self.period_ns)
        except ValueError as e:
            return self._reject("posture reference", e)
        self.pending.push(ref.t0_ns, "posture reference", lambda: self.ctrl.set_reference("posture", ref))

    def settings(self, msg) -> None:
        try:
            settings, sync = rt.decode_settings(msg)
        except ValueError as e:
            return self._reject("task settings", e)
        if sync is not None and (self.sync is None or sync.final_until_ns >= self.sync.final_until_ns):
            self.sync = sync
        for s in settings:
            if self._settings_seen.get(s.key, -1) >= s.stamp_ns:
                continue
            self._settings_seen[s.key] = s.stamp_ns
            self.pending.push(s.stamp_ns, f"{s.kind} {s.name}", self._setter(s), setting=True)

    def _setter(self, s: rt.Setting) -> Callable[[], None]:
        c = self.ctrl
        if s.kind == "contact":
            return lambda: c.set_contact(s.name, s.value("active"), t=s.stamp_ns * 1e-9)
        if s.kind == "gains":
            return lambda: c.set_task_gains(s.name, s.value("kp"), s.value("kv"))
        return lambda: c.set_task_weight(s.name, s.value("weight"))


def _then(take, then):
    """`take(message)` followed by `then()`."""

    def callback(message) -> None:
        take(message)
        then()

    return callback
