"""The IMU sample an estimator reads: what sensor_msgs/Imu carries, in the base link's axes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ImuReading:
    """One IMU sample at the base link.

    Attributes:
        t: the sample's time (s).
        orientation: (4,) quaternion x, y, z, w of the base, world <- base (the IMU's own filter's).
        angular_velocity: (3,) rad/s, base axes (the gyro).
        linear_acceleration: (3,) the specific force (acceleration minus gravity), m/s^2, base axes
            (the accelerometer: +9.81 along the world's up axis at rest).
    """

    t: float
    orientation: np.ndarray
    angular_velocity: np.ndarray
    linear_acceleration: np.ndarray
