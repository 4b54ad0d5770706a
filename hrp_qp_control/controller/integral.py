"""The integral term L s of eq. (30): s = alpha_r - alpha, alpha_r the integral of alpha_dot_r.

Modes:
  none        L = 0 (inverse dynamics, eq. 2)
  decoupled   L = lambda diag(M) on the actuated rows (the DRC-style baseline: the term is added
              to the joint torques only, its unactuated rows would not be applicable anyway)
  passivity   L = C + K with K = lambda M (Remark 2) or K = lambda I (section II-B)
`aware` says whether the QP sees L s in (32)-(34); by default passivity is aware, decoupled is not.

Anti-windup (`anti_windup`; the paper has none): the bound is `windup_fraction` of each joint's
torque limit on the actuated |(L s)_j|, and alpha_r is moved back to alpha + s after a clamp
(back-calculation) so the stored integral never grows beyond what is applied.
  none        no bound (the paper's controller)
  vector      s scaled down as a whole (direction kept, as mc_rtc's IntegralTermAntiWindup does
              with the torque) until the worst joint's ratio is exactly 1: one joint beyond its
              bound shrinks the term on every joint
  per_joint   each joint beyond its bound clamped to it on its own, the other joints kept; the
              joints' s back-calculated from that (decoupled: row by row; passivity: a solve
              with C + K, the floating base's s kept)
`over_bound_ticks` counts the ticks where some joint was beyond its bound before any clamp (in
every setting), `windup_ticks` those where the clamp acted (0 with none): when a run's
over_bound_ticks is 0 its settings did not matter. alpha_r is reset to alpha on start-up, on mode
switches and (optionally) on contact changes.

Delay: with d ticks between a state and the torque that answers it, s_{k+1} = s_k - lambda T s_{k-d};
`DelayDerating` lowers lambda to what the measured delay tolerates (`tolerated_lambda`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from . import tick_kernels
from hrp_qp_control.params.controller import ANTI_WINDUPS, CONTROLLER_PARAMS, GAINS, MODES
from hrp_qp_control.params.schema import FROM_SCHEMA
from hrp_qp_control.robot.dynamics import RobotDynamics

__all__ = ["ANTI_WINDUPS", "GAINS", "MODES", "DelayDerating", "IntegralSettings", "IntegralTerm", "tolerated_lambda"]


@dataclass
@CONTROLLER_PARAMS.fill(
    "integral.",
    names={
        "lambda_passivity": "integral.passivity.lambda",
        "lambda_decoupled": "integral.decoupled.lambda",
        "aware_passivity": "integral.passivity.aware",
        "aware_decoupled": "integral.decoupled.aware",
    },
)
class IntegralSettings:
    """The `integral.*` parameters (params/controller.py: their definitions)."""

    mode: str = FROM_SCHEMA
    lambda_passivity: float = FROM_SCHEMA
    lambda_decoupled: float = FROM_SCHEMA
    gain: str = FROM_SCHEMA  # passivity K: "mass" (K = lambda M) or "identity" (K = lambda I)
    aware_passivity: bool = FROM_SCHEMA
    aware_decoupled: bool = FROM_SCHEMA
    anti_windup: str = FROM_SCHEMA
    windup_fraction: float = FROM_SCHEMA
    reset_on_contact_change: bool = FROM_SCHEMA

    def lambda_for(self, mode: str) -> float | None:
        """The mode's lambda (none: None)."""
        return {"passivity": self.lambda_passivity, "decoupled": self.lambda_decoupled}.get(mode)


class IntegralTerm:
    def __init__(
        self, nv: int, actuated_v: np.ndarray, torque_limits: np.ndarray, period: float, settings: IntegralSettings
    ):
        self.settings = settings
        self.period = float(period)
        self.actuated_v = np.asarray(actuated_v)
        self.windup_limit = settings.windup_fraction * np.asarray(torque_limits, dtype=float)
        self.alpha_r = np.zeros(nv)
        self.s = np.zeros(nv)
        self.Ls = np.zeros(nv)
        self.saturated = False  # the clamp acted this tick
        self.windup_ticks = 0
        self.over_bound_ticks = 0
        if settings.anti_windup not in ANTI_WINDUPS:
            raise ValueError(f"integral anti_windup must be one of {ANTI_WINDUPS}, got '{settings.anti_windup}'")
        self._actuated_mask = np.zeros(nv)
        self._actuated_mask[self.actuated_v] = 1.0
        self._unactuated_v = np.flatnonzero(self._actuated_mask == 0.0)
        # |(L s)_j| / windup limit_j is |L s| times this (0 on the unactuated rows)
        self._inv_windup = np.zeros(nv)
        self._inv_windup[self.actuated_v] = 1.0 / self.windup_limit
        self._work = np.zeros(nv)
        self.mode = settings.mode

    @property
    def mode(self) -> str:
        return self._mode

    @mode.setter
    def mode(self, mode: str) -> None:
        if mode not in MODES:
            raise ValueError(f"integral mode must be one of {MODES}, got '{mode}'")
        self._mode = mode

    @property
    def aware(self) -> bool:
        if self._mode == "passivity":
            return self.settings.aware_passivity
        return self.settings.aware_decoupled if self._mode == "decoupled" else False

    def reset(self, v: np.ndarray) -> None:
        self.alpha_r[:] = v
        self.s[:] = 0.0
        self.Ls[:] = 0.0

    def _apply_gain(self, dyn: RobotDynamics, s: np.ndarray, out: np.ndarray) -> None:
        """out = L s (into preallocated arrays: no temporaries)."""
        work = self._work
        if self._mode == "decoupled":
            np.multiply(np.diagonal(dyn.M), s, out=out)
            out *= self._actuated_mask
            out *= self.settings.lambda_decoupled
            return
        dyn.C.dot(s, out=out)  # (the method: np.dot's dispatch costs more than the product here)
        if self.settings.gain == "mass":
            dyn.M.dot(s, out=work)
            work *= self.settings.lambda_passivity
        else:
            np.multiply(s, self.settings.lambda_passivity, out=work)
        out += work

    def warm_up(self, dyn: RobotDynamics) -> None:
        """The compiled kernel made ready for `dyn`'s arrays (at construction, not in a tick)."""
        tick_kernels.warm_up(dyn.C, dyn.M)

    def compute(self, dyn: RobotDynamics) -> np.ndarray:
        """L s at the state in `dyn` (updated), with the anti-windup applied."""
        Ls = self.Ls
        if self._mode == "none":
            Ls[:] = 0.0
            self.saturated = False
            return Ls
        if self._mode == "passivity" and tick_kernels.COMPILED:  # the same in one compiled call
            cfg = self.settings
            ratio = tick_kernels.passivity_gain(
                dyn.C,
                dyn.M,
                self.alpha_r,
                dyn.v,
                cfg.lambda_passivity,
                cfg.gain == "mass",
                self._inv_windup,
                self.s,
                Ls,
            )
        else:
            np.subtract(self.alpha_r, dyn.v, out=self.s)
            self._apply_gain(dyn, self.s, Ls)
            ratios = np.abs(Ls, out=self._work)
            ratios *= self._inv_windup
            ratio = float(ratios[ratios.argmax()])  # the max (a NaN if any), without max()'s wrapper
        over = bool(ratio > 1.0)  # (False for a NaN: nothing to scale by)
        self.over_bound_ticks += over
        self.saturated = over and self.settings.anti_windup != "none"
        if self.saturated:
            self.windup_ticks += 1
            if self.settings.anti_windup == "vector":
                self.s /= ratio
                Ls /= ratio
            else:
                self._clamp_per_joint(dyn)
            np.add(dyn.v, self.s, out=self.alpha_r)
        return Ls

    def _clamp_per_joint(self, dyn: RobotDynamics) -> None:
        """(L s)_j beyond its bound set to the bound (sign kept), the other joints' rows as they
        are; the joints' part of s back-calculated from them with the floating base's part of s
        kept (decoupled: row by row; passivity: a solve, on the ticks that need it), the base's
        rows of L s then following from that s."""
        Ls, s = self.Ls, self.s
        ratios = np.abs(Ls) * self._inv_windup
        beyond = ratios > 1.0
        Ls[beyond] /= ratios[beyond]
        if self._mode == "decoupled":  # L diagonal on the actuated rows, zero on the others
            s[beyond] /= ratios[beyond]
            return
        lam = self.settings.lambda_passivity
        L = dyn.C + (lam * dyn.M if self.settings.gain == "mass" else lam * np.eye(len(s)))
        a, b = self.actuated_v, self._unactuated_v
        s[a] = np.linalg.solve(L[np.ix_(a, a)], Ls[a] - L[np.ix_(a, b)] @ s[b])
        np.dot(L, s, out=Ls)

    def advance(self, alpha_dot_r: np.ndarray) -> None:
        """alpha_r(t + T) = alpha_r(t) + T alpha_dot_r (zero-order hold over the period)."""
        self.alpha_r += self.period * alpha_dot_r


def tolerated_lambda(delay_ticks: int, period: float) -> float:
    """Half the stability bound of the delayed error recursion s_{k+1} = s_k - lambda T s_{k-d}
    (d ticks of delay): lambda T < 2 sin(pi / (2 (2d + 1))), so sin(pi / (2 (2d + 1))) / T; the
    paper's lambda T = 1 at d = 0, lambda = 100 at d = 1 (T = 5 ms)."""
    return math.sin(math.pi / (2 * (2 * delay_ticks + 1))) / period


class DelayDerating:
    """Realtime: the state -> command delays measured (the latest `window`), and the lambda they tolerate.

    A command is applied by the simulator at the physics step after it arrives, so a state's command
    first acts `delay_ticks` = 1 + (p99 of the delays // T) ticks later."""

    def __init__(self, period_ns: int, window: int = 200):
        self.period_ns = int(period_ns)
        self.delays_ns: deque[int] = deque(maxlen=window)
        self.derated_for: int | None = None  # the delay (ticks) lambda was last lowered for

    def add(self, delay_ns: int) -> None:
        self.delays_ns.append(int(delay_ns))

    def delay_ticks(self) -> int | None:
        if not self.delays_ns:
            return None
        return int(np.percentile(self.delays_ns, 99) // self.period_ns) + 1

    def derate(self, controller) -> str | None:
        """Lower `controller`'s lambda to tolerated_lambda for the measured delay, if it is above; what
        was done (None: nothing)."""
        d, lam = self.delay_ticks(), controller.integral.settings.lambda_for(controller.mode)
        if d is None or lam is None:
            return None
        bound = tolerated_lambda(d, self.period_ns * 1e-9)
        if not lam > bound + 1e-9:
            return None
        controller.set_integral_lambda(bound)
        self.derated_for = d
        return f"measured state -> command delay of {d} tick(s): lambda derated from {lam:g} to {bound:g}"

    def values(self, lambda_config: float | None) -> dict:
        """Its diagnostics values (ros/controller_output.py DIAGNOSTIC_KEYS)."""
        d = self.delay_ticks()
        return {
            "delay_ms_p99": f"{np.percentile(self.delays_ns, 99) / 1e6:.3f}" if self.delays_ns else "",
            "delay_ticks": "" if d is None else d,
            "lambda_derated": f"from {lambda_config:g} for a {self.derated_for}-tick delay"
            if self.derated_for is not None
            else "no",
        }
