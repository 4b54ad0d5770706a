"""Robot state in pinocchio's convention, and the conversions from MuJoCo's.

MuJoCo free joint: qpos = [p, qw, qx, qy, qz, qj], qvel = [pdot_world, omega_body, qjdot].
pinocchio free flyer: q = [p, qx, qy, qz, qw, qj], v = [R^T pdot_world, omega_body, qjdot].
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin


def quat_wxyz_to_rot(w: float, x: float, y: float, z: float) -> np.ndarray:
    return pin.Quaternion(w, x, y, z).toRotationMatrix()


def rotation_to_quaternion(R: np.ndarray) -> tuple:
    """(x, y, z, w), the ROS order."""
    return tuple(pin.Quaternion(R).normalized().coeffs())


def rotations_to_quaternions(R: np.ndarray) -> np.ndarray:
    """(n, 4) unit quaternions (x, y, z, w) of n rotation matrices (n, 3, 3): `rotation_to_quaternion`
    at each, by the same method (Eigen's, from the trace or the largest diagonal element)."""
    R = np.asarray(R, dtype=float)
    q = np.empty((len(R), 4))  # x, y, z, w
    trace = np.einsum("nii->n", R)
    pos = trace > 0
    s = np.sqrt(np.where(pos, trace, 0.0) + 1.0)
    q[:, 3] = 0.5 * s
    f = 0.5 / s
    q[:, 0] = (R[:, 2, 1] - R[:, 1, 2]) * f
    q[:, 1] = (R[:, 0, 2] - R[:, 2, 0]) * f
    q[:, 2] = (R[:, 1, 0] - R[:, 0, 1]) * f
    diag = np.einsum("nii->ni", R)
    first = np.where(diag[:, 1] > diag[:, 0], 1, 0)
    first = np.where(diag[:, 2] > diag[np.arange(len(R)), first], 2, first)
    for i in range(3):
        at = ~pos & (first == i)
        if not at.any():
            continue
        j, k = (i + 1) % 3, (i + 2) % 3
        Ri = R[at]
        s = np.sqrt(Ri[:, i, i] - Ri[:, j, j] - Ri[:, k, k] + 1.0)
        f = 0.5 / s
        rows = np.empty((len(Ri), 4))
        rows[:, i] = 0.5 * s
        rows[:, 3] = (Ri[:, k, j] - Ri[:, j, k]) * f
        rows[:, j] = (Ri[:, j, i] + Ri[:, i, j]) * f
        rows[:, k] = (Ri[:, k, i] + Ri[:, i, k]) * f
        q[at] = rows
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def mujoco_to_pinocchio(qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A MuJoCo free-joint state (qpos, qvel) as pinocchio's (q, v): quaternion wxyz -> xyzw, the
    base's world velocity rotated into its own axes (the module docstring has both conventions).

    Returns:
        (q, v), new arrays.
    """
    q = np.empty_like(qpos)
    q[:3] = qpos[:3]
    q[3:6] = qpos[4:7]
    q[6] = qpos[3]
    q[7:] = qpos[7:]
    R = quat_wxyz_to_rot(*qpos[3:7])
    v = qvel.copy()
    v[:3] = R.T @ qvel[:3]
    return q, v


def pinocchio_to_mujoco(q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    qpos = np.empty_like(q)
    qpos[:3] = q[:3]
    qpos[3] = q[6]
    qpos[4:7] = q[3:6]
    qpos[7:] = q[7:]
    R = quat_wxyz_to_rot(q[6], *q[3:6])
    qvel = v.copy()
    qvel[:3] = R @ v[:3]
    return qpos, qvel


@dataclass
class RobotState:
    """What the controller reads each tick (pinocchio convention; joints in description order).

    Attributes:
        t: the state's time (s).
        q: (7 + nj,) [p, quat xyzw, qj] with a floating base (nj without).
        v: (6 + nj,) [v_body, omega_body, qjdot]: alpha of eq. (20), the base's linear velocity in
            its own axes (pinocchio's free-flyer convention).
        tau_measured: (nj,) the applied joint torques, if known.
        stamp: the state's time in nanoseconds (the ROS header stamp's; the in-process closed loop
            stamps its sim time alike); the command answering it echoes it (`Command.stamp`).
        extras: anything a state source adds (e.g. the simulator's measured sole wrenches).
    """

    t: float
    q: np.ndarray
    v: np.ndarray
    tau_measured: np.ndarray | None = None
    stamp: int = 0
    extras: dict = field(default_factory=dict)
