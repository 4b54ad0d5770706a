"""Task references: what a task tracks at time t (desired value, its rate, its acceleration).

A reference is any object with `sample(t) -> Sample`. Vector tasks (posture, positions, CoM) use
pos/vel/acc; orientation tasks use rot/omega/domega (world frame); pose tasks use both.
Trajectories (tasking/trajectory.py) produce Samples; `Constant` holds a set point.

A reference may also have `sample_many(ts) -> Samples`, the same at many times at once (the task
manager sends hundreds of samples per reference); `sample_many(ref, ts)` uses it when there is one,
else `sample` at each time.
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


@dataclass
class Samples:
    """A reference at n times: each of Sample's fields with one row per time ((n, k) vectors,
    (n, 3, 3) rotations), None where the task has no such part (a rate's None reads as zero)."""

    pos: np.ndarray | None = None
    vel: np.ndarray | None = None
    acc: np.ndarray | None = None
    rot: np.ndarray | None = None
    omega: np.ndarray | None = None
    domega: np.ndarray | None = None


def sample_many(ref, ts) -> Samples:
    """`ref` at each of the times `ts` (s): its `sample_many` if it has one, else one `sample` each."""
    ts = np.asarray(ts, dtype=float).reshape(-1)
    many = getattr(ref, "sample_many", None)
    if many is not None:
        return many(ts)
    return stack_samples([ref.sample(float(t)) for t in ts])


def stack_samples(samples: list[Sample]) -> Samples:
    """Samples of one reference stacked by field: a value (pos, rot) all or none; rates zero where None."""
    out = Samples()
    for value, rates in (("pos", ("vel", "acc")), ("rot", ("omega", "domega"))):
        have = [getattr(s, value) is not None for s in samples]
        if not any(have):
            continue
        if not all(have):
            raise ValueError(f"a reference's samples have '{value}' at some times only")
        stacked = np.array([getattr(s, value) for s in samples], dtype=float)
        setattr(out, value, stacked)
        shape = stacked.shape[1:] if value == "pos" else (3,)
        for rate in rates:
            rows = [getattr(s, rate) for s in samples]
            setattr(out, rate, np.array([np.zeros(shape) if r is None else r for r in rows], dtype=float))
    return out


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

    def sample_many(self, ts) -> Samples:
        """The set point at each of the times `ts`."""
        n, s = len(ts), self._s
        rows = lambda a: None if a is None else np.repeat(a[None], n, axis=0)
        return Samples(rows(s.pos), rows(s.vel), rows(s.acc), rows(s.rot), rows(s.omega), rows(s.domega))
