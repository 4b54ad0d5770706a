"""The worst tick: the benchmark scenario with pathological episodes in the middle of a run.

Each episode is its own run from the initial state (the robot may not survive one): for
`EPISODE_TICKS` ticks from the run's middle, either a CoM target 1000 km away, gains of 1e12 on
every task, or no joint allowed to move (v_max ~ 0: an infeasible QP); then the scenario again.
`max_tick_us` is the largest step time over every tick of these runs, the normal ticks included
(wall time; `cpu_max_tick_us` the same in thread CPU time, without preemption by other processes).
"""

from __future__ import annotations

import numpy as np

from hrp_qp_control.controller.reference import Constant
from .ours import SCENARIO_GAINS, Bench, current_position

EPISODE_TICKS = 20
EPISODES = ("com_1000km", "gains_1e12", "infeasible")


class Episode:
    """`on_tick` of a benchmark run: starts the episode at tick `start`, ends it EPISODE_TICKS later."""

    def __init__(self, bench: Bench, name: str, start: int):
        self.bench, self.name, self.start = bench, name, start
        self.v_max = bench.ctrl.joint_limits.v_max.copy()

    def __call__(self, k: int, state) -> None:
        ctrl = self.bench.ctrl
        if k + 1 == self.start:  # the next step is the first of the episode
            if self.name == "com_1000km":
                ctrl.set_reference("com", Constant(pos=current_position(ctrl, "com") + [1e6, 0.0, 0.0]))
            elif self.name == "gains_1e12":
                for task in ctrl.tasks:
                    ctrl.set_task_gains(task, 1e12, 1e12)
            else:
                ctrl.joint_limits.v_max = np.full_like(self.v_max, 1e-9)
        elif k + 1 == self.start + EPISODE_TICKS:
            refs = self.bench.refs
            assert refs is not None  # set when Bench.run started
            ctrl.set_reference("com", refs.refs["com"])
            for task, (kp, kv) in SCENARIO_GAINS.items():
                ctrl.set_task_gains(task, kp, kv)
            ctrl.joint_limits.v_max = self.v_max


def measure_worst_tick(mode: str, contact_model: str, steps: int) -> dict:
    """Per episode: max and p99 step (us), QP failures, whether the robot fell, the largest QP
    iteration counts; and max_tick_us over all."""
    from .ours import BenchSetup

    bench = Bench(mode, BenchSetup(contact_model=contact_model))
    out: dict[str, dict] = {}
    for name in EPISODES:
        episode = Episode(bench, name, steps // 2)
        iters: list[int] = []
        outer: list[int] = []

        def on_tick(k, state, episode=episode, iters=iters, outer=outer):
            iters.append(bench.ctrl.qp.iterations)
            outer.append(bench.ctrl.qp.outer_iterations)
            episode(k, state)

        run = bench.run(steps, on_tick=on_tick)
        step_us = run["step_s"] * 1e6
        out[name] = {
            "max_us": float(step_us.max()),
            "p99_us": float(np.percentile(step_us, 99)),
            "cpu_max_us": float(run["cpu_s"].max()) * 1e6,  # preemption by other processes left out
            "episode_max_us": float(step_us[episode.start : episode.start + EPISODE_TICKS].max(initial=0.0)),
            "qp_failures": run["qp_failures"],
            "fell": run["fell"],
            "steps": run["steps"],
            "max_qp_iterations": max(iters),
            "max_qp_outer_iterations": max(outer),
        }
    return {
        **out,
        "max_tick_us": max(e["max_us"] for e in out.values()),
        "cpu_max_tick_us": max(e["cpu_max_us"] for e in out.values()),
        "contact_model": contact_model,
    }
