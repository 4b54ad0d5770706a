"""Joint actuator model of the paper's simulation (section IV-A, docs/architecture.md section 6).

Per joint, with gear ratio N and commanded joint torque tau_c:

    tau_c  -> saturated at the torque limit (the driver clips its reference)
    tau_m  =  scale * tau_c / N                      motor torque (unknown torque scale, 0.9)
    tau_j  =  N * tau_m - N * f(N * qdot)            joint torque after the gear

f is the motor-side friction of Table I, Simscape's continuous Rotational Friction model:

    f(w) = sqrt(2e) (T_brk - T_C) exp(-(w/w_St)^2) (w/w_St) + T_C tanh(w/w_Coul) + f_v w
    w_St = w_brk sqrt(2),  w_Coul = w_brk / 10

Its peak sits at the breakaway velocity w_brk with value ~T_brk (exactly T_brk + f_v w_brk, the
curve Simscape fits), it tends to T_C + f_v w for w >> w_brk. Rotor inertia is not here: it is
MuJoCo's joint `armature` (rotor inertia times N^2), integrated with the rest of the dynamics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hrp_qp_control.params.schema import FROM_SCHEMA

from .param_defs import SIM_BRIDGE_PARAMS

SQRT_2E = math.sqrt(2.0 * math.e)


@dataclass(frozen=True)
@SIM_BRIDGE_PARAMS.fill("actuator.friction.")
class FrictionParams:
    """Motor-side friction (Table I), applied equally to every joint."""

    breakaway_torque: float = FROM_SCHEMA  # N m
    breakaway_velocity: float = FROM_SCHEMA  # rad/s
    coulomb_torque: float = FROM_SCHEMA  # N m
    viscous_coefficient: float = FROM_SCHEMA  # N m / (rad/s)
    enable_stribeck: bool = FROM_SCHEMA
    enable_coulomb: bool = FROM_SCHEMA
    enable_viscous: bool = FROM_SCHEMA


@dataclass(frozen=True)
@SIM_BRIDGE_PARAMS.fill("actuator.", exclude=("actuator.friction.",))
class ActuatorParams:
    torque_scale: float = FROM_SCHEMA
    enable_torque_scale: bool = FROM_SCHEMA
    enable_saturation: bool = FROM_SCHEMA
    friction: FrictionParams = FrictionParams()

    @classmethod
    def ideal(cls) -> "ActuatorParams":
        """Every disturbance off: joint torque = command."""
        return cls(
            enable_torque_scale=False,
            enable_saturation=False,
            friction=FrictionParams(enable_stribeck=False, enable_coulomb=False, enable_viscous=False),
        )


def motor_friction(w: np.ndarray, p: FrictionParams) -> np.ndarray:
    """Motor-side friction torque f(w) at motor velocity w (rad/s), Simscape's formula."""
    w_st = p.breakaway_velocity * math.sqrt(2.0)
    w_coul = p.breakaway_velocity / 10.0
    f = np.zeros_like(w)
    if p.enable_stribeck:
        x = w / w_st
        f += SQRT_2E * (p.breakaway_torque - p.coulomb_torque) * np.exp(-x * x) * x
    if p.enable_coulomb:
        f += p.coulomb_torque * np.tanh(w / w_coul)
    if p.enable_viscous:
        f += p.viscous_coefficient * w
    return f


class ActuatorModel:
    """Vectorised over the joints (description order), with preallocated buffers.

    Friction is integrated implicitly. Near zero velocity the Coulomb term is very stiff (slope
    T_C / w_Coul at the motor, N^2 times that at the joint: ~5e4 N m s/rad for N = 160), far beyond
    what an explicit 1 ms step can integrate, and a tangent linearisation chatters where tanh bends.
    Every term of f is odd and passes through zero, so f(w) = c(w) w with a secant coefficient
    c(w) = f(w) / w >= 0 (when T_brk >= T_C). The simulator hands the joint-side c, N^2 c(N qdot_k),
    to MuJoCo as joint damping: the friction torque of a step is N^2 c(N qdot_k) qdot_{k+1}
    (backward Euler in the velocity, dissipative by construction), equal to N f(N qdot) once the
    velocity settles.
    """

    def __init__(self, params: ActuatorParams, gear_ratios: np.ndarray, torque_limits: np.ndarray):
        self.params = params
        self.gear = np.asarray(gear_ratios, dtype=float).copy()
        self.limits = np.asarray(torque_limits, dtype=float).copy()
        self.scale = params.torque_scale if params.enable_torque_scale else 1.0
        f = params.friction
        self.has_friction = f.enable_stribeck or f.enable_coulomb or f.enable_viscous
        # f(w) = a x e^{-x^2} + T_C tanh(w / w_Coul) + f_v w with x = w / w_St; disabled terms -> 0
        self._w_st = f.breakaway_velocity * math.sqrt(2.0)
        self._w_coul = f.breakaway_velocity / 10.0
        self._a = SQRT_2E * (f.breakaway_torque - f.coulomb_torque) if f.enable_stribeck else 0.0
        self._tc = f.coulomb_torque if f.enable_coulomb else 0.0
        self._fv = f.viscous_coefficient if f.enable_viscous else 0.0
        n = self.gear.size
        self._gear2 = self.gear**2
        self._cmd = np.empty(n)
        self._w, self._u, self._tmp, self._ratio, self._damp = (np.empty(n) for _ in range(5))

    def motor_torque_command(self, tau_cmd: np.ndarray) -> np.ndarray:
        """Saturated, scaled command as seen at the joint: N * tau_m = scale * clip(tau_c).
        Returns an internal buffer, valid until the next call."""
        out = self._cmd
        if self.params.enable_saturation:
            np.clip(tau_cmd, -self.limits, self.limits, out=out)
        else:
            out[:] = tau_cmd
        out *= self.scale
        return out

    def friction_damping(self, qdot: np.ndarray) -> np.ndarray:
        """Joint-side secant coefficient N^2 c(N qdot), c(w) = f(w)/w (an internal buffer)."""
        w, u, tmp, ratio, c = self._w, self._u, self._tmp, self._ratio, self._damp
        np.multiply(self.gear, qdot, out=w)
        # Stribeck: a x e^{-x^2} / w = (a / w_St) e^{-x^2}
        np.divide(w, self._w_st, out=tmp)
        np.multiply(tmp, tmp, out=tmp)
        np.negative(tmp, out=tmp)
        np.exp(tmp, out=tmp)
        np.multiply(tmp, self._a / self._w_st, out=c)
        # Coulomb: T_C tanh(u) / w = (T_C / w_Coul) tanh(u) / u, u = w / w_Coul (-> 1 at u = 0)
        np.divide(w, self._w_coul, out=u)
        np.tanh(u, out=tmp)
        ratio.fill(1.0)
        np.divide(tmp, u, out=ratio, where=np.abs(u) > 1e-9)
        ratio *= self._tc / self._w_coul
        c += ratio
        c += self._fv
        c *= self._gear2
        return c
