"""Goals users send to the task manager, and their validation.

Every rejection is a `GoalRejected` whose `reason` says, in words, what is wrong. The checks that
need only the goal and the robot description are `GoalValidator.check`; those that depend on the
current support (which soles touch the ground, where they are) take that support as an argument.
Times in trajectory goals are from the goal's start (ROS `time_from_start`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.robot.state import quat_wxyz_to_rot
from .trajectory import check_waypoint_times

WORLD = "world"


class GoalRejected(ValueError):
    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


@dataclass(frozen=True)
class ComGoal:
    position: tuple  # (3,) world
    frame_id: str = WORLD
    duration: float | None = None  # None: the default duration, stretched to the limits
    interpolation: str = "lspb"  # "lspb" or "step" (a Constant set point, as the paper's bowing)


@dataclass(frozen=True)
class PoseGoal:
    task: str
    position: tuple  # (3,) world
    orientation: tuple  # quaternion (x, y, z, w), ROS order
    frame_id: str = WORLD
    duration: float | None = None
    interpolation: str = "lspb"


@dataclass(frozen=True)
class PostureGoal:
    """Joint waypoints (a JointTrajectory): joints not named keep their current reference."""

    joint_names: tuple
    times: tuple  # (k,) from start, strictly increasing
    positions: tuple  # (k, len(joint_names))


@dataclass(frozen=True)
class PoseTrajectoryGoal:
    """Timed pose waypoints for one task (a MultiDOFJointTrajectory)."""

    task: str
    times: tuple  # (k,)
    positions: tuple  # (k, 3)
    orientations: tuple  # (k, 4) quaternions (x, y, z, w)
    frame_id: str = WORLD


@dataclass(frozen=True)
class ReleaseContact:
    """Lift a sole off the ground (a scenario step): done once the CoM is over the other sole."""

    sole: str


INTERPOLATIONS = ("lspb", "step")


def finite_array(name: str, value, shape: tuple) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise GoalRejected(f"{name}: not numeric") from None
    if a.shape != shape:
        want = "x".join(str(n) for n in shape) or "a scalar"
        raise GoalRejected(f"{name}: expected {want} values, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise GoalRejected(f"{name}: contains NaN or inf")
    return a


def check_frame(frame_id: str) -> None:
    if frame_id != WORLD:
        raise GoalRejected(f"frame_id '{frame_id}': goals must be given in frame '{WORLD}'")


def quaternion_to_rotation(name: str, q_xyzw, tolerance: float) -> np.ndarray:
    q = finite_array(name, q_xyzw, (4,))
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > tolerance:
        raise GoalRejected(f"{name}: quaternion norm {norm:.6g} is not 1 (tolerance {tolerance:g})")
    x, y, z, w = q / norm
    return quat_wxyz_to_rot(w, x, y, z)


def check_times(name: str, times) -> np.ndarray:
    try:
        return check_waypoint_times(times)
    except ValueError as e:
        raise GoalRejected(f"{name}: {str(e).removeprefix('waypoints: ')}") from None


def check_duration(duration) -> float | None:
    if duration is None:
        return None
    d = float(duration)
    if not np.isfinite(d) or d <= 0:
        raise GoalRejected(f"duration {d:g} s: must be finite and > 0")
    return d


def _cross(u, v) -> float:
    return float(u[0] * v[1] - u[1] * v[0])


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise hull of 2-D points (Andrew's monotone chain)."""
    pts = sorted(map(tuple, np.asarray(points, dtype=float)))
    if len(pts) <= 2:
        return np.array(pts)

    def half(seq):
        out = []
        for p in seq:
            while len(out) >= 2 and _cross(np.subtract(out[-1], out[-2]), np.subtract(p, out[-2])) <= 0:
                out.pop()
            out.append(p)
        return out[:-1]

    return np.array(half(pts) + half(reversed(pts)))


def polygon_depth(polygon: np.ndarray, point) -> float:
    """Signed distance from a point to the edges of a ccw convex polygon (> 0 inside)."""
    p = np.asarray(point, dtype=float)[:2]
    depth = np.inf
    for a, b in zip(polygon, np.roll(polygon, -1, axis=0)):
        edge = b - a
        depth = min(depth, _cross(edge, p - a) / np.linalg.norm(edge))
    return float(depth)


@dataclass(frozen=True)
class Support:
    """Which soles touch the ground and where their vertices are (world, (4, 3) each)."""

    contacts: frozenset
    vertices: dict = field(default_factory=dict)
    _hulls: dict = field(default_factory=dict, repr=False, compare=False)  # soles -> hull, computed once

    def polygon(self, soles=None) -> np.ndarray:
        key = frozenset(self.contacts if soles is None else soles)
        hull = self._hulls.get(key)
        if hull is None:
            pts = [self.vertices[s][:, :2] for s in sorted(key)]
            hull = self._hulls[key] = convex_hull(np.vstack(pts)) if pts else np.zeros((0, 2))
        return hull


def sole_vertex_offsets(desc: RobotDescription, frames: dict[str, str]) -> dict[str, np.ndarray]:
    """Sole vertices in the frame of each foot task (read once from the model's initial keyframe)."""
    m = mujoco.MjModel.from_xml_path(str(desc.model_path))
    d = mujoco.MjData(m)
    key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, desc.initial_keyframe) if desc.initial_keyframe else -1
    if key >= 0:
        mujoco.mj_resetDataKeyframe(m, d, key)
    mujoco.mj_forward(m, d)

    def placement(name):
        i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name)
        if i >= 0:
            return d.site_xpos[i].copy(), d.site_xmat[i].reshape(3, 3).copy()
        i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
        return d.xpos[i].copy(), d.xmat[i].reshape(3, 3).copy()

    out = {}
    for sole, frame in frames.items():
        p, R = placement(frame)
        verts = [placement(v)[0] for v in desc.soles[sole].vertex_sites]
        out[sole] = np.array([R.T @ (v - p) for v in verts])
    return out


def foot_tasks(desc: RobotDescription) -> dict[str, str]:
    """Foot task -> sole, for the task frames that sit at a sole centre or on a sole's body."""
    out = {}
    for task, target in desc.frames.items():
        for sole in desc.soles.values():
            if target in (sole.center_site, sole.body):
                out[task] = sole.name
    return out


class GoalValidator:
    """The checks that need only the goal and the robot: numbers, frames, tasks, joints, times."""

    def __init__(
        self,
        joint_names,
        position_limits: np.ndarray,
        pose_tasks,
        feet: dict[str, str],
        quaternion_tolerance: float = 1e-3,
        com_margin: float = 0.02,
        ground_height: float = 0.0,
        lift_threshold: float = 0.005,
    ):
        self.joint_index = {j: i for i, j in enumerate(joint_names)}
        self.position_limits = np.asarray(position_limits, dtype=float)
        self.pose_tasks = tuple(pose_tasks)
        self.feet = dict(feet)
        self.quaternion_tolerance = quaternion_tolerance
        self.com_margin = com_margin
        self.ground_height = ground_height
        self.lift_threshold = lift_threshold

    @classmethod
    def from_robot(cls, desc: RobotDescription, **kw) -> "GoalValidator":
        return cls(desc.joint_names, desc.position_limits, tuple(desc.frames), foot_tasks(desc), **kw)

    def check(self, goal):
        """A normalised copy of the goal's numbers (arrays, rotation matrices) or GoalRejected."""
        if isinstance(goal, ComGoal):
            check_frame(goal.frame_id)
            self._interpolation(goal.interpolation)
            return dict(
                position=finite_array("com position", goal.position, (3,)),
                duration=check_duration(goal.duration),
                interpolation=goal.interpolation,
            )
        if isinstance(goal, PoseGoal):
            self._pose_task(goal.task)
            check_frame(goal.frame_id)
            self._interpolation(goal.interpolation)
            return dict(
                position=finite_array(f"{goal.task} position", goal.position, (3,)),
                rotation=quaternion_to_rotation(
                    f"{goal.task} orientation", goal.orientation, self.quaternion_tolerance
                ),
                duration=check_duration(goal.duration),
                interpolation=goal.interpolation,
            )
        if isinstance(goal, PostureGoal):
            return self._posture(goal)
        if isinstance(goal, PoseTrajectoryGoal):
            self._pose_task(goal.task)
            check_frame(goal.frame_id)
            ts = check_times(f"{goal.task} trajectory", goal.times)
            k = ts.size
            pos = finite_array(f"{goal.task} trajectory positions", goal.positions, (k, 3))
            quats = np.asarray(goal.orientations, dtype=float)
            if quats.shape != (k, 4):
                raise GoalRejected(
                    f"{goal.task} trajectory orientations: expected {k}x4 values, got shape {quats.shape}"
                )
            rots = [
                quaternion_to_rotation(f"{goal.task} trajectory orientation {i}", q, self.quaternion_tolerance)
                for i, q in enumerate(quats)
            ]
            return dict(times=ts, positions=pos, rotations=rots)
        if isinstance(goal, ReleaseContact):
            if goal.sole not in self.feet.values():
                raise GoalRejected(
                    f"release contact: unknown sole '{goal.sole}' (soles: {sorted(set(self.feet.values()))})"
                )
            return dict(sole=goal.sole)
        raise GoalRejected(f"unknown goal type {type(goal).__name__}")

    def lifts(self, height: float) -> bool:
        return height > self.ground_height + self.lift_threshold

    def check_foot(self, task: str, heights, support: Support) -> None:
        """A foot goal (`heights`: its waypoints' sole heights) must not lift the only support sole."""
        sole = self.feet[task]
        if sole not in support.contacts:
            return
        if not any(self.lifts(h) for h in heights):
            raise GoalRejected(
                f"{task}: the {sole} sole is on the ground; a goal at ground height would drag it "
                f"(lift it above {self.ground_height + self.lift_threshold:g} m first)"
            )
        if support.contacts == {sole}:
            raise GoalRejected(f"{task}: would lift the {sole} sole, the only support")

    def check_release(self, sole: str, support: Support) -> None:
        if sole not in support.contacts:
            raise GoalRejected(f"release contact: the {sole} sole is not in contact")
        if support.contacts == {sole}:
            raise GoalRejected(f"release contact: the {sole} sole is the only support")

    def check_com(self, position: np.ndarray, support: Support, soles) -> None:
        """The CoM goal must lie inside the support polygon of `soles`, `com_margin` from its edges."""
        polygon = support.polygon(soles)
        if len(polygon) < 3:
            raise GoalRejected("com goal: no support polygon (no sole in contact)")
        depth = polygon_depth(polygon, position)
        if depth < self.com_margin:
            raise GoalRejected(
                f"com goal ({position[0]:.3f}, {position[1]:.3f}) is outside the support polygon of "
                f"{'+'.join(sorted(soles))} (depth {depth:.3f} m < margin {self.com_margin:g} m)"
            )

    def _pose_task(self, task: str) -> None:
        if task not in self.pose_tasks:
            raise GoalRejected(f"unknown pose task '{task}' (pose tasks: {', '.join(self.pose_tasks)})")

    @staticmethod
    def _interpolation(kind: str) -> None:
        if kind not in INTERPOLATIONS:
            raise GoalRejected(f"interpolation '{kind}': use one of {', '.join(INTERPOLATIONS)}")

    def _posture(self, goal: PostureGoal):
        names = list(goal.joint_names)
        unknown = [j for j in names if j not in self.joint_index]
        if unknown:
            raise GoalRejected(f"posture goal: unknown joint(s) {unknown}")
        if len(set(names)) != len(names):
            raise GoalRejected("posture goal: a joint is named twice")
        if not names:
            raise GoalRejected("posture goal: no joint named")
        ts = check_times("posture goal", goal.times)
        q = finite_array("posture goal positions", goal.positions, (ts.size, len(names)))
        idx = np.array([self.joint_index[j] for j in names])
        lo, hi = self.position_limits[idx, 0], self.position_limits[idx, 1]
        for k, row in enumerate(q):
            out = np.nonzero((row < lo) | (row > hi))[0]
            if out.size:
                j = int(out[0])
                raise GoalRejected(
                    f"posture goal waypoint {k}: joint {names[j]} = {row[j]:.4g} rad is outside "
                    f"[{lo[j]:.4g}, {hi[j]:.4g}]"
                )
        return dict(indices=idx, times=ts, positions=q)
