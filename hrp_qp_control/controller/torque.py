"""The torque law (paper eq. 30) from a QP solution (alpha_dot_r, rho) and the integral term:

    u = M alpha_dot_r + C alpha + g - D rho + L s,      tau = actuated rows of u, clipped,

-D rho being -u_e,r of (30) (D: controller/qp/formulation.py). The unactuated rows of u are ~0 when the QP
was aware of L s (underactuation, eq. 32), and are reported as a check.
"""

from __future__ import annotations

import numpy as np

from . import tick_kernels
from hrp_qp_control.robot.dynamics import RobotDynamics


class TorqueLaw:
    def __init__(self, nv: int, act_v, unact_v, torque_limits: np.ndarray):
        """act_v, unact_v: the actuated and unactuated velocity indices (slices where consecutive)."""
        self.act_v, self.unact_v = act_v, unact_v
        self.limits = torque_limits
        self._neg_limits = -np.asarray(torque_limits, dtype=float)
        self._work = np.zeros(nv)
        self.nv = nv

    def __call__(self, dyn: RobotDynamics, D: np.ndarray, a: np.ndarray, rho: np.ndarray, Ls: np.ndarray):
        """(tau unclipped, unactuated rows of u) at the state in `dyn`: views of a new u, so
        both new data."""
        if tick_kernels.COMPILED:  # the same in one compiled call
            u = np.empty(self.nv)
            tick_kernels.torque_law(dyn.M, a, dyn.nle, D, rho, Ls, u)
        else:
            u = dyn.M.dot(a)  # (the methods: np.dot's dispatch costs more than these products)
            u += dyn.nle
            u -= D.dot(rho, out=self._work)
            u += Ls
        return u[self.act_v], u[self.unact_v]

    def warm_up(self, dyn: RobotDynamics, D: np.ndarray) -> None:
        """The compiled kernels made ready for these arrays (at construction, not in a tick)."""
        tick_kernels.warm_up_torque(dyn.M, D, len(self.limits))

    def clip(self, tau_unclipped: np.ndarray) -> tuple[np.ndarray, int]:
        """(tau within the torque limits, the number of joints clipped)."""
        lim = self.limits
        if tick_kernels.COMPILED and isinstance(tau_unclipped, np.ndarray) and tau_unclipped.dtype == float:
            tau = np.empty(len(lim))
            return tau, tick_kernels.clip(tau_unclipped, lim, tau)
        tau = np.minimum(np.maximum(tau_unclipped, self._neg_limits), lim)
        if not np.count_nonzero(tau != tau_unclipped):  # none clipped (and no NaN): one comparison
            return tau, 0
        return tau, int(np.count_nonzero(np.abs(tau_unclipped) > lim))
