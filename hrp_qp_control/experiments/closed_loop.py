"""Simulator and controller in one process, in lockstep: read state, step the controller, hold
its torques for period / physics_dt physics steps, repeat. No middleware, deterministic.

`ClosedLoop.run(duration, hook)` calls `hook(t, state, controller)` before each controller step
(a task manager sets references and contacts there), records per-tick logs into preallocated
arrays and returns a summary dict.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.robot.state import RobotState
from hrp_qp_control.robot.velocity import velocity_source

from .estimated_state import TRUE_BASE, EstimatedState, check_state_source

# A run with more than this share of its ticks failed by the QP is not completed: it ran on the
# fallbacks (the held solution, the safe command), not on the controller. A held tick is a failed one.
FAILED_TICK_SHARE = 0.01


def failed_ticks_note(summary: dict) -> str | None:
    """One line saying that a run's failed ticks were beyond FAILED_TICK_SHARE, or None (also for a
    summary from before the share was recorded)."""
    if summary.get("qp_failed_share", 0.0) <= FAILED_TICK_SHARE:
        return None
    return (
        f"FAILED: {summary['qp_failures']} of {summary['ticks']} ticks ({100 * summary['qp_failed_share']:.1f} %) "
        f"failed the QP or held its last solution (more than {100 * FAILED_TICK_SHARE:g} %)"
    )


@dataclass
class TickLog:
    """Per-tick records, arrays of length `n` (ticks actually run)."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    tau_unclipped: np.ndarray
    integral_term: np.ndarray  # (n, nj) L s on the actuated rows, as applied (after any clamp)
    windup: np.ndarray  # (n,) the anti-windup clamped L s this tick
    wrench_expected: np.ndarray  # (n, n_soles, 6) QP's contact wrenches, sole frames
    wrench_measured: np.ndarray  # (n, n_soles, 6) simulator's, same convention
    task_errors: np.ndarray  # (n, n_tasks), NaN for inactive tasks
    com: np.ndarray
    cycle_s: np.ndarray  # controller step time
    ok: np.ndarray
    qp_iterations: np.ndarray  # the solve's inner (Newton) iterations, proxsuite's count; 0 when refused
    qp_outer_iterations: np.ndarray
    base_estimate: np.ndarray  # (n, 13) the estimated base's q[:7], v[:6]; (0, 13) on the ground truth
    sole_names: tuple
    task_names: tuple
    n: int = 0

    @classmethod
    def allocate(cls, ticks, nq, nv, nj, sole_names, task_names, estimated: bool = False):
        z = np.zeros
        return cls(
            t=z(ticks),
            q=z((ticks, nq)),
            v=z((ticks, nv)),
            tau=z((ticks, nj)),
            tau_unclipped=z((ticks, nj)),
            integral_term=z((ticks, nj)),
            windup=np.zeros(ticks, dtype=bool),
            wrench_expected=z((ticks, len(sole_names), 6)),
            wrench_measured=z((ticks, len(sole_names), 6)),
            task_errors=np.full((ticks, len(task_names)), np.nan),
            com=z((ticks, 3)),
            cycle_s=z(ticks),
            ok=np.zeros(ticks, dtype=bool),
            qp_iterations=np.zeros(ticks, dtype=int),
            qp_outer_iterations=np.zeros(ticks, dtype=int),
            base_estimate=z((ticks if estimated else 0, 13)),
            sole_names=tuple(sole_names),
            task_names=tuple(task_names),
        )

    def trimmed(self) -> "TickLog":
        n = self.n
        cut = {
            k: getattr(self, k)[:n]
            for k in (
                "t",
                "q",
                "v",
                "tau",
                "tau_unclipped",
                "integral_term",
                "windup",
                "wrench_expected",
                "wrench_measured",
                "task_errors",
                "com",
                "cycle_s",
                "ok",
                "qp_iterations",
                "qp_outer_iterations",
                "base_estimate",
            )
        }
        return TickLog(**cut, sole_names=self.sole_names, task_names=self.task_names, n=n)


class ClosedLoop:
    """`velocity`: the controller's alpha, the simulator's `measured` one or `finite_difference`
    of the measured configuration (robot/velocity.py). `state_source` (default: the controller
    config's): the floating base the controller reads, the simulator's `ground_truth` or
    `estimated` from its IMU and the legs (experiments/estimated_state.py); the log's q and v keep
    the true base either way. The joints are the simulator's encoders' reading."""

    def __init__(
        self, sim, controller: WholeBodyController, velocity: str = "measured", state_source: str | None = None
    ):
        self.sim, self.ctrl = sim, controller
        self.state_source = check_state_source(state_source or controller.config.state_source)
        self.estimated = EstimatedState(sim, controller) if self.state_source == "estimated" else None
        self.velocity_name = velocity
        self.velocity = velocity_source(velocity, controller.dyn.model)
        ratio = controller.period / sim.physics_dt
        self.steps_per_tick = int(round(ratio))
        if self.steps_per_tick < 1 or abs(ratio - self.steps_per_tick) > 1e-9:
            raise ValueError(
                f"controller period {controller.period} is not a multiple of the physics dt {sim.physics_dt}"
            )
        self.log: TickLog | None = None
        self.tick = 0
        self._t0 = 0.0
        self._started = False

    def robot_state(self) -> RobotState:
        """The simulator's state as the controller reads it (stamp: its sim time in nanoseconds)."""
        s = self.sim.state()
        q = s.q if self.sim.encoders.exact else np.concatenate([s.q[:7], self.sim.measured_joint_positions(s.q[7:])])
        st = RobotState(t=s.t, q=q, v=s.v, tau_measured=s.tau_applied, stamp=round(s.t * 1e9))
        st.extras["sole_wrenches"] = s.sole_wrenches
        st.extras[TRUE_BASE] = (s.q[:7], s.v[:6])
        st = self.velocity(st)
        return st if self.estimated is None else self.estimated(st)

    def start(self) -> None:
        """Controller holds the simulator's current state (call after any simulator reset). `run`
        calls it if nothing did: references set between `start` and `run` are kept."""
        self._started = True
        self.tick = 0
        self.velocity = velocity_source(self.velocity_name, self.ctrl.dyn.model)
        if self.estimated is not None:
            self.estimated.reset()
        state = self.robot_state()
        self._t0 = state.t  # controller time counts from here, across successive runs
        self.ctrl.reset(state)

    def run(self, duration: float, hook=None, progress=None, stop_on_fall: bool = True) -> dict:
        """Simulate `duration` seconds in lockstep: each tick hook(t, state, controller), the
        controller's step, the torques held for period / physics_dt physics steps.

        Args:
            duration: simulated seconds.
            hook: called before each step (set references, contacts).
            progress: called with (ticks done, ticks) after each tick.
            stop_on_fall: stop when the simulator says the robot fell.

        Returns:
            the summary (`summary`); the per-tick records are in `log`.
        """
        ctrl, sim = self.ctrl, self.sim
        if not self._started:
            self.start()
        ticks = int(round(duration / ctrl.period))
        soles, tasks = tuple(ctrl.soles), tuple(ctrl.tasks)
        log = TickLog.allocate(ticks, len(sim.state().q), ctrl.nv, ctrl.nj, soles, tasks, self.estimated is not None)
        task_col = {name: i for i, name in enumerate(tasks)}
        fell = False
        limits = ctrl.torque_limits
        violations = 0
        over_bound0 = ctrl.integral.over_bound_ticks
        for k in range(ticks):
            state = self.robot_state()
            t = state.t - self._t0
            if hook is not None:
                hook(t, state, ctrl)
            c0 = time.perf_counter()
            cmd = ctrl.step(state, t)
            cycle = time.perf_counter() - c0
            sim.step(cmd.tau, self.steps_per_tick)
            self.tick += 1
            violations += bool(np.any(np.abs(cmd.tau_unclipped) > limits))
            log.t[k] = t
            log.q[k], log.v[k] = state.q, state.v
            if self.estimated is not None:
                self.estimated.record(k, log.q[k], log.v[k], log.base_estimate[k], state)
            log.tau[k], log.tau_unclipped[k] = cmd.tau, cmd.tau_unclipped
            log.integral_term[k] = cmd.integral_term[ctrl.act_v]
            log.windup[k] = ctrl.integral.saturated
            measured = state.extras["sole_wrenches"]
            for i, name in enumerate(soles):
                log.wrench_expected[k, i] = cmd.expected_wrenches[name]
                log.wrench_measured[k, i] = measured[name]
            for name, err in cmd.task_errors.items():
                log.task_errors[k, task_col[name]] = err
            log.com[k] = cmd.com
            log.cycle_s[k] = cycle
            log.ok[k] = cmd.ok
            log.qp_iterations[k], log.qp_outer_iterations[k] = cmd.qp_iterations, ctrl.qp.outer_iterations
            log.n = k + 1
            if progress is not None:
                progress(k + 1, ticks)
            if stop_on_fall and sim.fallen():
                fell = True
                break
        self.log = log.trimmed()
        return self.summary(violations, fell, ticks, ctrl.integral.over_bound_ticks - over_bound0)

    def summary(self, violations: int, fell: bool, ticks: int, over_bound: int = 0) -> dict:
        """The run's outcome: fell, completed (every tick run, no fall, at most FAILED_TICK_SHARE of the
        ticks failed), QP failures and their share, cycle times, final task errors, contact force
        gaps, the anti-windup's share of ticks and the integral torque, QP iteration statistics
        (`over_bound`: the run's ticks with some |(L s)_j| beyond the anti-windup's bound); the state
        source and, estimated, the estimation errors against the truth with the sensor models they
        ran with."""
        log, ctrl = self.log, self.ctrl
        if log is None:
            raise RuntimeError("no run to summarise")
        cyc = log.cycle_s * 1e3
        err = log.task_errors
        final_err = {
            name: float(err[-1, i]) for i, name in enumerate(log.task_names) if log.n and np.isfinite(err[-1, i])
        }
        normal_gap = np.abs(log.wrench_expected[:, :, 2] - log.wrench_measured[:, :, 2])
        failures = int(np.count_nonzero(~log.ok))
        share = failures / log.n if log.n else 0.0
        estimated = self.estimated is not None and log.n
        estimation = self.estimated.summary(log.q, log.v, log.base_estimate) if estimated else {}  # type: ignore[union-attr]
        return {
            "fell": bool(fell),
            "completed": bool(log.n == ticks and not fell and share <= FAILED_TICK_SHARE),
            "every_qp_failed": bool(log.n and not log.ok.any()),
            "duration_s": float(log.n * ctrl.period),
            "ticks": int(log.n),
            "mode": ctrl.mode,
            "torque_limit_violations": int(violations),
            "qp_failures": failures,
            "qp_failed_share": share,
            "cycle_ms_median": float(np.median(cyc)) if log.n else float("nan"),
            "cycle_ms_p99": float(np.percentile(cyc, 99)) if log.n else float("nan"),
            "cycle_ms_max": float(cyc.max()) if log.n else float("nan"),
            "final_task_errors": final_err,
            "normal_force_gap_mean_N": {
                s: float(normal_gap[:, i].mean()) if log.n else float("nan") for i, s in enumerate(log.sole_names)
            },
            "com_final": log.com[-1].tolist() if log.n else None,
            "base_height_final": float(log.q[-1, 2]) if log.n else None,
            "windup_ticks": int(np.count_nonzero(log.windup)),
            # ticks with the anti-windup active / ticks: above SATURATED_FRACTION the integral
            # action is the clamp's, not the gain's
            "windup_fraction": float(np.count_nonzero(log.windup) / log.n) if log.n else float("nan"),
            "over_bound_ticks": int(over_bound),  # some |(L s)_j| beyond the bound, clamped or not
            **integral_torque_stats(log.integral_term, ctrl.period),
            "qp_status_last": ctrl.qp.status,
            "qp_iterations": qp_iteration_stats(log, ctrl.qp),
            "state_source": self.state_source,
            **estimation,
        }


SLOW_WINDOW_S = 0.1  # the slow integral torque: L s averaged over this long


def integral_torque_stats(Ls: np.ndarray, period: float) -> dict:
    """RMS over ticks and actuated joints of L s as applied, and of its moving average over
    SLOW_WINDOW_S: the integral action that moves the robot. A term that flips sign every tick
    (a dither at the loop's Nyquist rate) has a large first and a small second."""
    if not len(Ls):
        return {"integral_torque_rms_Nm": float("nan"), "integral_torque_slow_rms_Nm": float("nan")}
    w = max(1, int(round(SLOW_WINDOW_S / period)))
    c = np.cumsum(np.vstack([np.zeros((1, Ls.shape[1])), Ls]), axis=0)
    slow = (c[w:] - c[:-w]) / w if len(Ls) >= w else Ls.mean(axis=0, keepdims=True)
    return {
        "integral_torque_rms_Nm": float(np.sqrt(np.mean(Ls * Ls))),
        "integral_torque_slow_rms_Nm": float(np.sqrt(np.mean(slow * slow))),
    }


def qp_iteration_stats(log: TickLog, solver) -> dict:
    """The solved ticks' QP iterations (what the solver's caps must leave room for: `iteration_cap`,
    `outer_cap` of controller/qp/solver.py): inner (the backend's count: proxsuite's Newton steps,
    DAQP's working-set changes) and outer (proxsuite's; 1 for the others), max and 99.9th
    percentile, the solved ticks that needed every outer iteration (proxsuite) and those that
    reached the iteration cap."""
    inner, outer = log.qp_iterations[log.ok], log.qp_outer_iterations[log.ok]
    if not inner.size:
        return {
            "inner_max": 0,
            "inner_p99_9": 0.0,
            "outer_max": 0,
            "outer_p99_9": 0.0,
            "solved_at_outer_cap": 0,
            "solved_at_iteration_cap": 0,
        }
    cap = solver.iteration_cap
    return {
        "inner_max": int(inner.max()),
        "inner_p99_9": float(np.percentile(inner, 99.9)),
        "outer_max": int(outer.max()),
        "outer_p99_9": float(np.percentile(outer, 99.9)),
        "solved_at_outer_cap": int(np.count_nonzero(outer >= solver.outer_cap)) if solver.outer_cap > 1 else 0,
        "solved_at_iteration_cap": int(np.count_nonzero(inner >= cap)) if cap is not None else 0,
    }
