"""What the controller sees, as markers for RViz and Foxglove: /controller/markers
(visualization_msgs/MarkerArray), one array every `markers_period` of sim time (0: none).

  ns com               SPHERE      the measured CoM (the controller's model), world
  ns com_target        SPHERE      the CoM task's reference, world, while the task is active
  ns support_polygon   LINE_STRIP  the convex hull (in x, y) of the vertices of the soles the QP
                                   loads (calculated normal force > 0), closed, world
  ns force_calculated  ARROW       per sole: the QP's contact force, from the sole centre, in the
                                   sole's centre frame, FORCE_SCALE m per N
  ns force_measured    ARROW       per sole: the simulator's (/foot_wrenches/<sole>), the same way
  ns target            ARROW       per hand and foot task: its reference pose (the arrow along the
                                   target's x axis), world, while the task is active

The ids are fixed (one per marker), so each array replaces the last; a marker with nothing to show
at that time is sent with action DELETE. Message classes are handed in (the node's backend or the
MCAP writer's), so the node and the logs fill the same arrays (`MarkerSet`).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from ..conversions import set_time_ns, xyz
from ..middleware.profiles import STATE
from ..state_topics import STATE_STREAM_QOS, WORLD_FRAME, foot_wrench_topic

MARKERS = "/controller/markers"
MARKERS_QOS = STATE
MARKER_TYPES = ("visualization_msgs/msg/Marker", "visualization_msgs/msg/MarkerArray", "geometry_msgs/msg/Point")
FORCE_SCALE = 1e-3  # m of arrow per N: a 100 kg robot's weight is a 1 m arrow
TARGET_ROLES = ("left_hand", "right_hand", "left_foot", "right_foot")  # the frame roles shown as targets
# (r, g, b, a)
COLORS = {
    "com": (1.0, 0.85, 0.0, 1.0),
    "com_target": (1.0, 0.85, 0.0, 0.4),
    "support_polygon": (0.1, 0.8, 0.2, 1.0),
    "force_calculated": (0.15, 0.4, 1.0, 0.9),
    "force_measured": (1.0, 0.2, 0.1, 0.9),
    "target": (0.8, 0.2, 0.9, 0.8),
}


@dataclass
class Scene:
    """What one marker array shows (world frame unless said)."""

    com: np.ndarray  # (3,)
    com_target: np.ndarray | None = None
    support: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # vertices of the loaded soles
    calculated: dict = field(default_factory=dict)  # sole -> (3,) force in its centre frame
    measured: dict = field(default_factory=dict)  # sole -> (3,) or None (none heard yet)
    targets: dict = field(default_factory=dict)  # task -> (position (3,), quaternion xyzw (4,)) or None


def support_polygon(points) -> np.ndarray:
    """The convex hull of `points` (k, 3) in x, y (Andrew's monotone chain), counter-clockwise from
    the lowest-x vertex, each vertex with its own z; closed (the first vertex again at the end)."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(p) < 3:
        return p.copy()
    order = sorted(range(len(p)), key=lambda i: (p[i, 0], p[i, 1]))

    def cross(o, a, b) -> float:
        return float((p[a, 0] - p[o, 0]) * (p[b, 1] - p[o, 1]) - (p[a, 1] - p[o, 1]) * (p[b, 0] - p[o, 0]))

    def half(indices: Iterable[int]) -> list[int]:
        chain: list[int] = []
        for i in indices:
            while len(chain) >= 2 and cross(chain[-2], chain[-1], i) <= 0:
                chain.pop()
            chain.append(i)
        return chain

    hull = half(order)[:-1] + half(reversed(order))[:-1]
    return p[hull + hull[:1]]


class MarkerSet:
    """The marker array of one robot and controller, built once and refilled."""

    def __init__(self, types, sole_frames: dict[str, str], target_tasks):
        """`types`: the classes of MARKER_TYPES; `sole_frames`: sole -> its centre frame (a URDF link);
        `target_tasks`: the tasks shown as targets."""
        self.Marker, MarkerArray, self.Point = types
        self.array = MarkerArray()
        self.sole_frames = dict(sole_frames)
        self._by_key: dict[tuple[str, str], object] = {}
        keys = [("com", ""), ("com_target", ""), ("support_polygon", "")]
        keys += [(ns, s) for ns in ("force_calculated", "force_measured") for s in self.sole_frames]
        keys += [("target", t) for t in target_tasks]
        for i, (ns, name) in enumerate(keys):
            self._by_key[(ns, name)] = self._marker(i, ns, name)
        self.array.markers = list(self._by_key.values())

    def _marker(self, i: int, ns: str, name: str):
        M = self.Marker
        m = M()
        m.ns, m.id = ns if not name else f"{ns}/{name}", i
        m.header.frame_id = self.sole_frames[name] if ns.startswith("force") else WORLD_FRAME
        m.type = {"support_polygon": M.LINE_STRIP, "com": M.SPHERE, "com_target": M.SPHERE}.get(ns, M.ARROW)
        m.pose.orientation.w = 1.0
        m.color.r, m.color.g, m.color.b, m.color.a = COLORS[ns]
        sizes = {
            "com": (0.06,) * 3,
            "com_target": (0.08,) * 3,
            "support_polygon": (0.01, 0.0, 0.0),
            "target": (0.12, 0.02, 0.02),
        }
        m.scale.x, m.scale.y, m.scale.z = sizes.get(ns, (0.02, 0.04, 0.05))  # arrows by points: shaft, head
        return m

    def _point(self, p):
        pt = self.Point()
        pt.x, pt.y, pt.z = float(p[0]), float(p[1]), float(p[2])
        return pt

    def _show(self, m, position=None, quat_xyzw=None, points=None) -> None:
        m.action = self.Marker.ADD
        if position is not None:
            m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(x) for x in position)
        if quat_xyzw is not None:
            o = m.pose.orientation
            o.x, o.y, o.z, o.w = (float(x) for x in quat_xyzw)
        if points is not None:
            m.points = [self._point(p) for p in points]

    def fill(self, stamp_ns: int, scene: Scene):
        """The array at `stamp_ns` showing `scene`."""
        DELETE, by = self.Marker.DELETE, self._by_key
        for m in self.array.markers:
            set_time_ns(m.header.stamp, stamp_ns)
            m.action = DELETE
        self._show(by[("com", "")], scene.com)
        if scene.com_target is not None:
            self._show(by[("com_target", "")], scene.com_target)
        if len(scene.support) >= 3:
            self._show(by[("support_polygon", "")], points=support_polygon(scene.support))
        for ns, forces in (("force_calculated", scene.calculated), ("force_measured", scene.measured)):
            for sole, f in forces.items():
                if f is not None and np.all(np.isfinite(f)) and (ns, sole) in by:
                    self._show(by[(ns, sole)], points=(np.zeros(3), FORCE_SCALE * np.asarray(f, dtype=float)))
        for task, target in scene.targets.items():
            if target is not None and ("target", task) in by:
                self._show(by[("target", task)], target[0], target[1])
        return self.array


def _quat_xyzw(R: np.ndarray) -> np.ndarray:
    import pinocchio as pin

    return pin.Quaternion(np.asarray(R, dtype=float)).normalized().coeffs()


def controller_scene(ctrl, cmd, t: float, measured: dict, target_tasks) -> Scene:
    """The scene of a WholeBodyController `ctrl` after the step that answered `cmd` at time `t`
    (its model at that state), with the latest `measured` sole forces."""
    from hrp_qp_control.controller.tasks import ComTask

    tasks = ctrl.tasks
    com_task = next((task for task in tasks.values() if isinstance(task, ComTask) and task.active), None)
    support = []
    for sole, c in ctrl.soles.items():
        if cmd.expected_wrenches[sole][2] > 0:
            oMs = ctrl.dyn.placement(c.frame_id)
            support.append(c.vertices @ oMs.rotation.T + oMs.translation)
    targets: dict[str, tuple | None] = {}  # Scene.targets
    for name in target_tasks:
        task = tasks[name]
        if task.active:
            s = task.sample(t)
            targets[name] = (s.pos, _quat_xyzw(s.rot) if s.rot is not None else (0.0, 0.0, 0.0, 1.0))
        else:
            targets[name] = None
    return Scene(
        com=cmd.com,
        com_target=None if com_task is None else com_task.sample(t).pos,
        support=np.concatenate(support) if support else np.zeros((0, 3)),
        calculated={s: w[:3] for s, w in cmd.expected_wrenches.items()},
        measured=measured,
        targets=targets,
    )


def target_tasks(ctrl) -> tuple[str, ...]:
    """The controller's tasks on a hand or foot frame (TARGET_ROLES)."""
    return tuple(n for n, task in ctrl.tasks.items() if getattr(task, "frame", None) in TARGET_ROLES)


class MarkerOutput:
    """The controller node's /controller/markers: an array every `period_s` of sim time while the
    topic has a reader (0: off, nothing built or subscribed). The measured forces come from
    /foot_wrenches/<sole>, subscribed once a reader first shows up (so a controller nobody watches
    pays one comparison a tick and a matched-readers query a period)."""

    def __init__(self, ros, node, ctrl, period_s: float, log):
        self.period_ns = int(round(float(period_s) * 1e9))
        self.next_ns: int | None = None
        self.on = self.period_ns > 0
        if not self.on:
            return
        try:
            types = tuple(ros.msgs.get(t) for t in MARKER_TYPES)
        except ImportError:  # a minimal ROS 2 without visualization_msgs: said once, the rest unaffected
            self.on = False
            log.info("visualization_msgs is not installed: /controller/markers is not published")
            return
        self.ros, self.node = ros, node
        self.ctrl, self.targets = ctrl, target_tasks(ctrl)
        self.frames = {s: ctrl.desc.soles[s].center_site for s in ctrl.soles}
        self.markers = MarkerSet(types, self.frames, self.targets)
        self._pub = node.create_publisher(types[1], MARKERS, ros.qos_of(MARKERS_QOS))
        self.measured: dict | None = None  # sole -> the latest force heard, once subscribed

    def _listen(self) -> None:
        self.measured = {s: None for s in self.frames}
        Wrench, stream = self.ros.msgs.get("geometry_msgs/msg/WrenchStamped"), self.ros.qos_of(STATE_STREAM_QOS)
        for s in self.frames:
            self.node.create_subscription(Wrench, foot_wrench_topic(s), lambda m, s=s: self._heard(s, m), stream)

    def _heard(self, sole: str, msg) -> None:
        f = xyz(msg.wrench.force)
        self.measured[sole] = f if np.all(np.isfinite(f)) else None  # type: ignore[index]  # set by _listen

    def publish(self, cmd, stamp_ns: int) -> None:
        """After the step answering `cmd` (the state stamped `stamp_ns`): the array, when due (a
        stamp that goes back, a new simulation, has one at once) and read."""
        if not self.on or (self.next_ns is not None and self.next_ns - self.period_ns <= stamp_ns < self.next_ns):
            return
        self.next_ns = stamp_ns + self.period_ns
        if not self._pub.get_subscription_count():
            return
        if self.measured is None:
            self._listen()
        scene = controller_scene(self.ctrl, cmd, stamp_ns * 1e-9, dict(self.measured or {}), self.targets)
        self._pub.publish(self.markers.fill(stamp_ns, scene))
