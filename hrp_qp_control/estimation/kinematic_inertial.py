"""The floating base from what a robot senses: a kinematic-inertial estimator (docs/estimation.md).

Inputs each tick: the joint positions and velocities, an IMU sample at the base link (gyro
omega_m, accelerometer f: the specific force, both in the base axes B) and the soles in contact
(the controller knows them). The soles in contact are taken to stay where they touched down: that
is what makes the base's velocity, height and heading observable from the leg kinematics. The
tilt observer is that of Benallegue et al., "Lyapunov-stable orientation estimator for humanoid
robots" (RA-L 2020), the orientation's filter the explicit complementary filter of Mahony et al.
(IEEE TAC 2008); mc_rtc's kinematic-inertial observer is the same split.

With T the time since the previous update, g0 = |g|, e_z the world's up axis, R_hat (world <- B),
and for each sole c in contact its pose in B from the joints (p_c, R_c) and its velocity relative
to the base dp_c = omega x p_c + J_c(q) qdot (B axes):

    (E1) omega = omega_m - b_g                                   gyro less its estimated bias
         y_v   = -mean_c dp_c                                    the base velocity (B) the still soles give
    (E2) x1 <- x1 + T (-omega x x1 - g0 x2 + f + alpha (y_v - x1))
    (E3) x2 <- x2 + T (-omega x x2 - (beta / g0) (y_v - x1))
    (E4) e_yaw  = (mean_c log3(R_hat^T A_c R_c^T) . u) u,        u = R_hat^T e_z
    (E5) e_tilt = (x2 / |x2|) x u,  k = k_a e_tilt + k_y e_yaw,  R_hat <- R_hat exp3(T (omega + k))
    (E6) b_g <- b_g - k_b T k
    (E7) p <- p + T R_hat x1,  p <- p + min(1, k_p T) (mean_c (a_c - R_hat p_c) - p)

x1 is the base's linear velocity in B: the accelerometer integrated (v_B' = f - g0 R^T e_z -
omega x v_B) and corrected towards the legs' y_v; x2 is the tilt, the world's up axis seen in B
(R^T e_z), corrected by what the velocity error says of it: the accelerations that the
accelerometer measures are explained by x1, so a moving robot does not tilt the estimate (a plain
complementary filter on f / |f| would read a 0.5 m/s^2 sway as 50 mrad of tilt). The error
dynamics of (E2, E3) are e1' = -alpha e1 - g0 e2, e2' = (beta / g0) e1: s^2 + alpha s + beta,
critically damped for alpha = 2 sqrt(beta) (the defaults: 10 1/s, 25 1/s^2). R_hat integrates the
gyro, its up axis pulled to x2 (Mahony's correction v_measured x v_estimated) and its heading
to that of the soles in contact, whose world orientations A_c and positions a_c were anchored
from the estimate when each touched down; b_g integrates the correction. The position
integrates the velocity and is pulled to the one the anchored soles give. Without a sole in
contact the legs' terms drop out (the accelerometer alone: a drift, not a failure).

The world frame is the start's: `reset` takes the base position (the robot's start pose), the
IMU's orientation for the heading and, at rest, the accelerometer for the tilt.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from hrp_qp_control.params.controller import CONTROLLER_PARAMS
from hrp_qp_control.params.schema import FROM_SCHEMA
from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.robot.dynamics import has_floating_base
from hrp_qp_control.robot.model import joint_map
from hrp_qp_control.robot.state import RobotState

from .imu import ImuReading

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_UP = np.array([0.0, 0.0, 1.0])


@dataclass
@CONTROLLER_PARAMS.fill("estimator.")
class EstimatorSettings:
    """The `estimator.*` parameters: the gains of (E2)-(E7)."""

    velocity_gain: float = FROM_SCHEMA  # alpha, 1/s
    tilt_gain: float = FROM_SCHEMA  # beta, 1/s^2
    attitude_gain: float = FROM_SCHEMA  # k_a, 1/s
    yaw_gain: float = FROM_SCHEMA  # k_y, 1/s
    gyro_bias_gain: float = FROM_SCHEMA  # k_b, 1/s
    position_gain: float = FROM_SCHEMA  # k_p, 1/s


@dataclass(frozen=True)
class BaseEstimate:
    """The estimated floating base (pinocchio's free-flyer convention).

    Attributes:
        position: (3,) world.
        orientation: (4,) quaternion x, y, z, w, world <- base.
        linear_velocity: (3,) base axes.
        angular_velocity: (3,) base axes (the gyro less its estimated bias).
        gyro_bias: (3,) the estimated gyro bias.
        contacts: the soles the legs' terms used.
    """

    position: np.ndarray
    orientation: np.ndarray
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray
    gyro_bias: np.ndarray
    contacts: tuple[str, ...]


class KinematicInertialEstimator:
    """The base's pose and twist from the joints, an IMU and the contacts (the module docstring's
    equations E1-E7). `reset` once (and for a new run), then `update` each tick."""

    def __init__(self, desc: RobotDescription, model: pin.Model, settings: EstimatorSettings | None = None):
        """Args:
            desc: the robot description (its joints and soles).
            model: a pinocchio model of the robot with a free-flyer base (the controller's: only
                its kinematics is read).
            settings: the gains (default: the estimator.* parameters' defaults).

        Raises:
            ValueError: the model has no floating base.
        """
        if not has_floating_base(model):
            raise ValueError("the estimator needs a floating-base model")
        self.settings = settings if settings is not None else EstimatorSettings()
        self.model, self.data = model, model.createData()
        jm = joint_map(desc, model)
        self._q_idx, self._v_idx = jm.q_idx, jm.v_idx
        self.sole_frames = dict(jm.sole_frame_ids)
        self._q = pin.neutral(model)  # the base at the world's origin: frames come out in B
        self._v = np.zeros(model.nv)
        self.g0 = float(np.linalg.norm(model.gravity.linear))
        self.reset(0.0, np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3))

    def reset(self, t: float, orientation_xyzw, position, specific_force=None) -> None:
        """Start from a base at rest.

        Args:
            t: the time of the start.
            orientation_xyzw: the IMU's orientation (x, y, z, w), world <- base.
            position: the base's position (world).
            specific_force: the accelerometer's reading at rest, if given: the tilt is taken from it
                (the orientation turned by the least rotation that makes its up axis f / |f|), the
                heading from the orientation.
        """
        R = pin.Quaternion(np.asarray(orientation_xyzw, dtype=float)).normalized().toRotationMatrix()
        if specific_force is not None and np.linalg.norm(specific_force) > 0:
            f = np.asarray(specific_force, dtype=float) / np.linalg.norm(specific_force)
            u = R.T @ _UP
            axis = np.cross(f, u)
            angle = np.arctan2(np.linalg.norm(axis), f @ u)
            R = R @ pin.exp3(axis / np.linalg.norm(axis) * angle) if angle > 0 else R
        self.R = R
        self.p = np.array(position, dtype=float)
        self.x1 = np.zeros(3)
        self.x2 = self.R.T @ _UP
        self.gyro_bias = np.zeros(3)
        self.anchors: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # sole -> (a_c, A_c), world
        self._t: float | None = None
        self._t0 = float(t)
        self.estimate: BaseEstimate | None = None

    def update(self, state: RobotState, imu: ImuReading, contacts) -> RobotState:
        """One tick: the state with its floating base (q[:7], v[:6]) replaced by the estimate.

        Args:
            state: the measured joints (q[7:], v[6:], description order) at time state.t; its base is
                not read.
            imu: the IMU sample of that tick.
            contacts: the soles in contact (names of the description's soles).

        Returns:
            a new RobotState (its extras with "base_estimate": the BaseEstimate).
        """
        s = self.settings
        T = 0.0 if self._t is None or state.t <= self._t else state.t - self._t
        self._t = state.t
        omega = np.asarray(imu.angular_velocity, dtype=float) - self.gyro_bias  # (E1)
        f = np.asarray(imu.linear_acceleration, dtype=float)
        soles = tuple(c for c in self.sole_frames if c in set(contacts))
        legs = self._legs(state, omega, soles)
        if T > 0:
            self._propagate(T, omega, f, legs, s)
        for c in tuple(self.anchors):
            if c not in soles:
                del self.anchors[c]
        for c, (p_c, R_c, _) in legs.items():
            if c not in self.anchors:  # touched down: anchored where the estimate puts it
                self.anchors[c] = (self.p + self.R @ p_c, self.R @ R_c)
        quat = pin.Quaternion(self.R).normalized().coeffs().copy()
        self.estimate = BaseEstimate(self.p.copy(), quat, self.x1.copy(), omega, self.gyro_bias.copy(), soles)
        q = np.concatenate([self.p, quat, np.asarray(state.q, dtype=float)[7:]])
        v = np.concatenate([self.x1, omega, np.asarray(state.v, dtype=float)[6:]])
        return replace(state, q=q, v=v, extras={**state.extras, "base_estimate": self.estimate})

    def _legs(self, state: RobotState, omega: np.ndarray, soles) -> dict:
        """sole -> (p_c, R_c, dp_c) in B: the joints' forward kinematics with the base at the origin."""
        if not soles:
            return {}
        model, data, q, v = self.model, self.data, self._q, self._v
        q[self._q_idx] = np.asarray(state.q, dtype=float)[7:]
        v[3:6] = omega
        v[self._v_idx] = np.asarray(state.v, dtype=float)[6:]
        pin.forwardKinematics(model, data, q, v)
        out = {}
        for c in soles:
            fid = self.sole_frames[c]
            oMf = pin.updateFramePlacement(model, data, fid)
            dp = pin.getFrameVelocity(model, data, fid, _LWA).linear
            out[c] = (oMf.translation.copy(), oMf.rotation.copy(), dp.copy())
        return out

    def _propagate(self, T: float, omega, f, legs: dict, s: EstimatorSettings) -> None:
        g0 = self.g0
        x1, x2 = self.x1, self.x2
        if legs:
            err = -np.mean([dp for _, _, dp in legs.values()], axis=0) - x1  # y_v - x1
            alpha, beta_g = s.velocity_gain, s.tilt_gain / g0
        else:
            err, alpha, beta_g = np.zeros(3), 0.0, 0.0
        self.x1 = x1 + T * (-np.cross(omega, x1) - g0 * x2 + f + alpha * err)  # (E2)
        self.x2 = x2 + T * (-np.cross(omega, x2) - beta_g * err)  # (E3)
        u = self.R.T @ _UP
        anchored = [c for c in legs if c in self.anchors]
        e_yaw = np.zeros(3)
        if anchored:  # (E4)
            phi = np.mean([pin.log3(self.R.T @ self.anchors[c][1] @ legs[c][1].T) for c in anchored], axis=0)
            e_yaw = float(phi @ u) * u
        tilt = self.x2 / np.linalg.norm(self.x2)
        k = s.attitude_gain * np.cross(tilt, u) + s.yaw_gain * e_yaw  # (E5)
        self.R = self.R @ pin.exp3(T * (omega + k))
        self.gyro_bias = self.gyro_bias - s.gyro_bias_gain * T * k  # (E6)
        self.p = self.p + T * (self.R @ self.x1)  # (E7)
        if anchored:
            y_p = np.mean([self.anchors[c][0] - self.R @ legs[c][0] for c in anchored], axis=0)
            self.p = self.p + min(1.0, s.position_gain * T) * (y_p - self.p)
