"""The controller's velocity alpha: the simulator's exact one, or the paper's finite differences.

The paper: "As for alpha, it is computed by using finite differences." `FiniteDifferenceVelocity`
replaces a state's velocity by the backward difference of the measured configuration over the
time since the previous state, alpha_k = difference(q_{k-1}, q_k) / (t_k - t_{k-1}), the floating
base through pinocchio's `difference` on its Lie group (the body-frame twist, pinocchio's `v`
convention). With no previous state, or a stamp that goes back (a new simulation), it has nothing
to difference and reports zero: the robot starts at rest.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin

from .state import RobotState

VELOCITY_SOURCES = ("measured", "finite_difference")


class FiniteDifferenceVelocity:
    def __init__(self, model: pin.Model):
        self.model = model
        self.reset()

    def reset(self) -> None:
        self._q: np.ndarray | None = None
        self._t = 0.0

    def __call__(self, state: RobotState) -> RobotState:
        if self._q is None or state.t <= self._t:
            v = np.zeros(self.model.nv)
        else:
            v = pin.difference(self.model, self._q, state.q) / (state.t - self._t)
        self._q, self._t = state.q.copy(), state.t
        return replace(state, v=v)


def velocity_source(name: str, model: pin.Model):
    """state -> state the controller reads: `measured` passes it through; `finite_difference`."""
    if name not in VELOCITY_SOURCES:
        raise ValueError(f"velocity source must be one of {', '.join(VELOCITY_SOURCES)}, not {name!r}")
    return FiniteDifferenceVelocity(model) if name == "finite_difference" else (lambda state: state)
