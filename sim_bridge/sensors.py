"""What a robot senses instead of the simulator's exact floating base: an IMU at the base link and
the joint encoders, each with a seeded noise model (docs/estimation.md).

IMU, read once per control tick k at time t_k (a repeated read at the same time returns the same
reading), in the base link's axes (B), R the base's rotation world <- base:

    orientation   R (+) n_R,                 n_R ~ N(0, orientation_noise^2 I) (a rotation vector, B)
    gyro          omega_B + b_g + n_g,       n_g ~ N(0, gyro_noise_density^2 / dt I)
    accelerometer R_k^T (a_k - g) + b_a + n_a,  n_a ~ N(0, accel_noise_density^2 / dt I)
    biases        b_{k+1} = b_k + w,         w ~ N(0, random_walk^2 dt I), b_0 ~ N(0, initial^2 I)

with dt = t_k - t_{k-1} (Kalibr's discrete-time form of the continuous noise densities) and
a_k = (v_k - v_{k-1}) / dt the base origin's mean world acceleration over the tick (the velocity
increment an IMU's integrating output measures), so the zero-noise accelerometer reads -g in base
axes at rest and the velocity it integrates is the simulator's. The first read (and the first
after `reset`) has no previous sample: a = 0 (the simulator starts at rest), the turn-on biases and
no white noise.

Encoders: the joint positions quantised to `resolution` (round to the nearest step) after white
noise of std `noise`; the joint velocities are left exact (the finite-difference set-ups difference
the positions).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hrp_qp_control.estimation.imu import ImuReading
from hrp_qp_control.params.schema import FROM_SCHEMA

from .param_defs import SIM_BRIDGE_PARAMS


@dataclass(frozen=True)
@SIM_BRIDGE_PARAMS.fill("imu.")
class ImuParams:
    """The IMU's noise model (the `imu.*` parameters); all zero: the exact base-link quantities."""

    gyro_noise_density: float = FROM_SCHEMA  # rad/s/sqrt(Hz)
    gyro_bias_random_walk: float = FROM_SCHEMA  # rad/s^2/sqrt(Hz)
    gyro_bias_initial: float = FROM_SCHEMA  # rad/s
    accel_noise_density: float = FROM_SCHEMA  # m/s^2/sqrt(Hz)
    accel_bias_random_walk: float = FROM_SCHEMA  # m/s^3/sqrt(Hz)
    accel_bias_initial: float = FROM_SCHEMA  # m/s^2
    orientation_noise: float = FROM_SCHEMA  # rad
    seed: int = FROM_SCHEMA

    @classmethod
    def exact(cls) -> "ImuParams":
        """No noise, no bias."""
        return cls(*(0.0,) * 7, seed=0)


@dataclass(frozen=True)
@SIM_BRIDGE_PARAMS.fill("encoders.")
class EncoderParams:
    """The joint encoders' model (the `encoders.*` parameters)."""

    noise: float = FROM_SCHEMA  # rad
    resolution: float = FROM_SCHEMA  # rad
    seed: int = FROM_SCHEMA


class Imu:
    """The base link's IMU (the module docstring's model), read from the base's pose and twist."""

    def __init__(self, params: ImuParams, gravity):
        """Args:
        params: the noise model.
        gravity: (3,) the world's gravity acceleration (MuJoCo's opt.gravity).
        """
        self.params = params
        self.gravity = np.array(gravity, dtype=float)
        self.reset()

    def reset(self) -> None:
        """A new run: the seed's sequence again, new turn-on biases, no previous velocity."""
        p = self.params
        self._rng = np.random.default_rng(p.seed)
        self.gyro_bias = self._rng.normal(0.0, p.gyro_bias_initial, 3)
        self.accel_bias = self._rng.normal(0.0, p.accel_bias_initial, 3)
        self._last: ImuReading | None = None
        self._velocity = np.zeros(3)  # world linear velocity of the last read

    def read(self, t: float, q: np.ndarray, v: np.ndarray) -> ImuReading:
        """The sample at time t of the base pose and twist (pinocchio's free-flyer q[:7], v[:6]:
        position, quaternion x y z w, body-frame linear and angular velocity)."""
        last = self._last
        if last is not None and t == last.t:
            return last
        p, rng = self.params, self._rng
        R = pin.Quaternion(np.asarray(q[3:7], dtype=float)).normalized().toRotationMatrix()
        velocity = R @ np.asarray(v[:3], dtype=float)
        dt = t - last.t if last is not None and t > last.t else 0.0
        acc = (velocity - self._velocity) / dt if dt > 0 else np.zeros(3)
        self._velocity = velocity
        if dt > 0:
            self.gyro_bias = self.gyro_bias + rng.normal(0.0, p.gyro_bias_random_walk * np.sqrt(dt), 3)
            self.accel_bias = self.accel_bias + rng.normal(0.0, p.accel_bias_random_walk * np.sqrt(dt), 3)
        white = 1.0 / np.sqrt(dt) if dt > 0 else 0.0  # the first sample: biases only
        gyro = np.asarray(v[3:6], dtype=float) + self.gyro_bias + rng.normal(0.0, p.gyro_noise_density * white, 3)
        accel = R.T @ (acc - self.gravity) + self.accel_bias + rng.normal(0.0, p.accel_noise_density * white, 3)
        R_out = R @ pin.exp3(rng.normal(0.0, p.orientation_noise, 3)) if p.orientation_noise > 0 else R
        self._last = reading = ImuReading(
            t=float(t),
            orientation=pin.Quaternion(R_out).normalized().coeffs().copy(),
            angular_velocity=gyro,
            linear_acceleration=accel,
        )
        return reading


class Encoders:
    """The joint encoders (the module docstring's model)."""

    def __init__(self, params: EncoderParams):
        self.params = params
        self.exact = params.noise == 0.0 and params.resolution == 0.0
        self.reset()

    def reset(self) -> None:
        """A new run: the seed's sequence again."""
        self._rng = np.random.default_rng(self.params.seed)
        self._last: tuple[float, np.ndarray] | None = None

    def read(self, t: float, positions: np.ndarray) -> np.ndarray:
        """The measured joint positions at time t (the same array again for a repeated t)."""
        if self.exact:
            return np.asarray(positions, dtype=float).copy()
        if self._last is not None and self._last[0] == t:
            return self._last[1].copy()
        p = self.params
        out = np.asarray(positions, dtype=float) + self._rng.normal(0.0, p.noise, len(positions))
        if p.resolution > 0:
            out = np.round(out / p.resolution) * p.resolution
        self._last = (t, out)
        return out.copy()
