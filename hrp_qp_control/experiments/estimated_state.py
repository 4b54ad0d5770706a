"""The closed loop's `estimated` state source: the controller reads the floating base the
kinematic-inertial estimator (estimation/kinematic_inertial.py) makes of the simulator's IMU, the
joints and the controller's own contacts, never the simulator's base. The truth is kept beside it
for the run's `estimation_error` (docs/estimation.md).

The estimate starts at the simulator's base position at `ClosedLoop.start` (the world frame is the
start's, as a robot defines it), the IMU's heading and the tilt of its accelerometer at rest.
"""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.estimation.errors import estimation_errors
from hrp_qp_control.estimation.kinematic_inertial import KinematicInertialEstimator
from hrp_qp_control.params.controller import STATE_SOURCES
from hrp_qp_control.robot.state import RobotState

TRUE_BASE = "true_base"  # a state's extras key: the simulator's (q[:7], v[:6]) of that tick


def check_state_source(name: str) -> str:
    """`name` if it is a state source, else ValueError."""
    if name not in STATE_SOURCES:
        raise ValueError(f"state source must be one of {', '.join(STATE_SOURCES)}, not {name!r}")
    return name


class EstimatedState:
    """state -> the same state, its base the estimate's (`__call__`), for one closed loop."""

    def __init__(self, sim, ctrl: WholeBodyController):
        self.sim, self.ctrl = sim, ctrl
        self.estimator = KinematicInertialEstimator(ctrl.desc, ctrl.dyn.model, ctrl.config.estimator)

    def reset(self) -> None:
        """From the simulator's base position now, the IMU's heading and its accelerometer's tilt."""
        s, imu = self.sim.state(), self.sim.imu_reading()
        self.estimator.reset(s.t, imu.orientation, s.q[:3], imu.linear_acceleration)

    def __call__(self, state: RobotState) -> RobotState:
        return self.estimator.update(state, self.sim.imu_reading(), self.ctrl.soles_in_contact())

    @staticmethod
    def record(k: int, q: np.ndarray, v: np.ndarray, estimate: np.ndarray, state: RobotState) -> None:
        """Tick k's rows: the truth's base into q and v (the log's configurations stay the true
        ones), the estimate's pose and twist into `estimate` (13,)."""
        estimate[:7], estimate[7:] = state.q[:7], state.v[:6]
        q[:7], v[:6] = state.extras[TRUE_BASE]

    def summary(self, q: np.ndarray, v: np.ndarray, estimate: np.ndarray) -> dict:
        """The run's estimation_error (estimation/errors.py) and the IMU and encoder models it ran with."""
        params = self.sim.params
        return {
            "estimation_error": estimation_errors(q[:, :7], v[:, :6], estimate[:, :7], estimate[:, 7:]),
            "imu": asdict(params.imu),
            "encoders": asdict(params.encoders),
        }
