"""How far an estimated floating base is from the truth over a run: the base's tilt, height, linear
velocity (what the issue of estimation errors names), heading and horizontal position."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

_UP = np.array([0.0, 0.0, 1.0])


def _rotations(q: np.ndarray) -> np.ndarray:
    return np.array([pin.Quaternion(np.asarray(x, dtype=float)).normalized().toRotationMatrix() for x in q[:, 3:7]])


def _rms_max(x: np.ndarray) -> dict:
    x = np.abs(np.asarray(x, dtype=float))
    return {"rms": float(np.sqrt(np.mean(x**2))), "max": float(x.max())} if x.size else {"rms": 0.0, "max": 0.0}


def estimation_errors(q_true: np.ndarray, v_true: np.ndarray, q_est: np.ndarray, v_est: np.ndarray) -> dict:
    """RMS and max over the ticks of each error, (n, nq) and (n, nv) arrays in pinocchio's
    free-flyer convention:

    - tilt_rad: the angle between the world's up axis as the true and the estimated orientation
      see it in the base (R^T e_z): what the controller gets wrong of gravity's direction;
    - height_m: estimated minus true base height;
    - linear_velocity_m_s: the norm of the base's world linear velocity error;
    - yaw_rad: the heading error (about the world's up axis);
    - horizontal_position_m: the norm of the base's horizontal position error.
    """
    R, R_hat = _rotations(q_true), _rotations(q_est)
    up, up_hat = R.transpose(0, 2, 1) @ _UP, R_hat.transpose(0, 2, 1) @ _UP
    tilt = np.arccos(np.clip(np.einsum("ij,ij->i", up, up_hat), -1.0, 1.0))
    vel = np.einsum("nij,nj->ni", R_hat, v_est[:, :3]) - np.einsum("nij,nj->ni", R, v_true[:, :3])
    heading = lambda Rs: np.arctan2(Rs[:, 1, 0], Rs[:, 0, 0])
    yaw = np.angle(np.exp(1j * (heading(R_hat) - heading(R))))
    return {
        "tilt_rad": _rms_max(tilt),
        "height_m": _rms_max(q_est[:, 2] - q_true[:, 2]),
        "linear_velocity_m_s": _rms_max(np.linalg.norm(vel, axis=1)),
        "yaw_rad": _rms_max(yaw),
        "horizontal_position_m": _rms_max(np.linalg.norm(q_est[:, :2] - q_true[:, :2], axis=1)),
    }
