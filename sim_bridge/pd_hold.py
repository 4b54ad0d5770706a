"""Joint PD hold with gravity compensation: the stand-in controller until the QP drives the robot.

tau = g(q) + Kp (q_ref - q) - Kd qdot, with g from the controller-side pinocchio model. Gains are
per joint, proportional to the joint's torque limit (full torque at `full_torque_error` rad), so
strong joints (knees, hips) are stiff enough to hold the body against gravity and weak ones
(wrists, neck) stay stable at a 5 ms control period.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


from hrp_qp_control.robot.model import JointMap


class JointPDHold:
    def __init__(
        self,
        model: pin.Model,
        jmap: JointMap,
        q_ref: np.ndarray,
        torque_limits: np.ndarray,
        full_torque_error: float = 0.1,
        damping_time: float = 0.01,
    ):
        """q_ref: joint positions in description order."""
        self.model, self.data = model, model.createData()
        self.q_idx, self.v_idx = jmap.q_idx, jmap.v_idx
        self.q_ref = np.asarray(q_ref, dtype=float).copy()
        self.kp = np.asarray(torque_limits, dtype=float) / full_torque_error
        self.kd = self.kp * damping_time

    def __call__(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Joint torques (description order) for a pinocchio-convention state (q, v)."""
        g = pin.computeGeneralizedGravity(self.model, self.data, q)[self.v_idx]
        return g + self.kp * (self.q_ref - q[self.q_idx]) - self.kd * v[self.v_idx]
