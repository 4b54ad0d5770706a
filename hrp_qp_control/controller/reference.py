"""Task references: what a task tracks at time t (desired value, its rate, its acceleration).

A reference is any object with `sample(t) -> Sample`. Vector tasks (posture, positions, CoM) use
pos/vel/acc; orientation tasks use rot/omega/domega (world frame); pose tasks use both.
Trajectories (tasking/trajectory.py) produce Samples; `Constant` holds a set point.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass
class Sample:
    """A reference at one time: a vector quantity's (pos, vel, acc) and/or an orientation's
    (rot, omega, domega); None where the task has no such part (a rate's None reads as zero)."""

    pos: np.ndarray | None = None
    vel: np.ndarray | None = None
    acc: np.ndarray | None = None
    rot: np.ndarray | None = None  # (3, 3) desired orientation in world
    omega: np.ndarray | None = None  # (3,) desired angular velocity, world frame
    domega: np.ndarray | None = None  # (3,) desired angular acceleration, world frame


class Reference(Protocol):
    """What a task tracks: any object with `sample(t)` (a trajectory, a Constant, your own)."""

    def sample(self, t: float) -> Sample:
        """The desired value, rate and acceleration at time t (s)."""
        ...


class Constant:
    """A set point with zero rate: the step command of the paper's bowing scenario."""

    def __init__(self, pos=None, rot=None):
        """A set point.

        Args:
            pos: the desired vector value (a position, joint angles), or None.
            rot: the desired (3, 3) rotation (world), or None.
        """
        self._s = Sample()
        if pos is not None:
            p = np.asarray(pos, dtype=float).copy()
            self._s.pos, self._s.vel, self._s.acc = p, np.zeros_like(p), np.zeros_like(p)
        if rot is not None:
            self._s.rot = np.asarray(rot, dtype=float).copy()
            self._s.omega, self._s.domega = np.zeros(3), np.zeros(3)

    def sample(self, t: float) -> Sample:
        """The set point, with zero rate and acceleration, whatever t."""
        return self._s
