"""A tick's QP work is bounded whatever the references or the QP's feasibility (checked by
iteration counts and calls, never by wall time): pathological or non-finite objectives are refused
before the cost and the constraints are assembled and before the solve, an infeasible QP stops at
the solver's caps, and both take the failure path (the previous solution held for
failure_hold_ticks, then the safe command). The bench's worst-tick episodes (bench/worst_tick.py)
are driven as the bench drives them."""

import numpy as np
import pytest

from hrp_qp_control.experiments.bench.ours import Bench, BenchSetup
from hrp_qp_control.experiments.closed_loop import ClosedLoop
from hrp_qp_control.experiments.bench.worst_tick import EPISODE_TICKS, EPISODES, Episode
from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.controller.config import ControllerConfig
from hrp_qp_control.robot.model import build_controller_model
from hrp_qp_control.controller.reference import Constant
from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.robot.state import RobotState
from sim_bridge.params import load_sim_params
from sim_bridge.simulator import Simulator

HOLD = 2


class Loop:
    def __init__(self, **qp):
        self.desc = RobotDescription.load()
        self.sim = Simulator(self.desc, load_sim_params("sim_bridge.yaml"))
        self.cfg = ControllerConfig.load()
        for k, v in qp.items():
            setattr(self.cfg.qp, k, v)
        self.ctrl = WholeBodyController(self.desc, self.cfg, build_controller_model(self.desc, 0.1, 0))
        self.ctrl.failure_hold_ticks = HOLD
        s = self.sim.state()
        self.ctrl.reset(RobotState(t=s.t, q=s.q, v=s.v))
        self.k = 0

    def tick(self):
        s = self.sim.state()
        cmd = self.ctrl.step(RobotState(t=s.t, q=s.q, v=s.v, stamp=self.k), self.k * self.cfg.period)
        self.sim.step(cmd.tau, 5)
        self.k += 1
        return cmd, self.ctrl.qp.outer_iterations


def pathological(ctrl, which):
    if which in ("com far", "both"):  # a CoM target 1000 km away
        ctrl.set_reference("com", Constant(pos=ctrl.current_value("com").pos + [1e6, 0.0, 0.0]))
    if which in ("gains", "both"):
        for name in ctrl.tasks:
            ctrl.set_task_gains(name, 1e12, 1e12)


def assert_failure_path(cmds, limits):
    assert all(not c.ok for c in cmds)
    assert [c.safe for c in cmds[:HOLD]] == [False] * HOLD  # the previous solution, held
    assert all(c.safe for c in cmds[HOLD:])  # then the safe command
    for c in cmds:
        assert np.all(np.isfinite(c.tau)) and np.all(np.abs(c.tau) <= limits)


@pytest.mark.parametrize("which", ["com far", "gains", "both"])
def test_pathological_references_are_refused_without_solving(which):
    loop = Loop()
    assert all(loop.tick()[0].ok for _ in range(10))
    pathological(loop.ctrl, which)
    cmds = [loop.tick() for _ in range(6)]
    for cmd, outer in cmds:
        assert cmd.qp_iterations == 0 and outer == 0
        assert "beyond qp.max_task_acceleration" in cmd.qp_status
    assert_failure_path([c for c, _ in cmds], loop.ctrl.torque_limits)


@pytest.mark.parametrize("case", ["gains unguarded", "infeasible"])
def test_a_failing_solve_stops_at_the_iteration_caps(case):
    loop = Loop(max_task_acceleration=np.inf) if case == "gains unguarded" else Loop()
    qp = loop.cfg.qp
    assert all(loop.tick()[0].ok for _ in range(10))
    if case == "infeasible":
        loop.ctrl.joint_limits.v_max = np.full(loop.desc.nj, 1e-9)  # no joint may move
    else:
        pathological(loop.ctrl, "gains")
    cmds = [loop.tick() for _ in range(8)]
    solver = loop.ctrl.qp
    for cmd, outer in cmds:
        assert 1 <= outer <= solver.outer_cap
        assert cmd.qp_iterations <= solver.iteration_cap
    failed = [c for c, _ in cmds if not c.ok]
    if case == "infeasible" or qp.solver == "proxsuite":  # proxsuite does not solve these to tolerance
        assert len(failed) >= 4  # within the caps (or infeasible)
    if case == "infeasible":
        assert_failure_path([c for c, _ in cmds], loop.ctrl.torque_limits)
        assert {c.qp_status for c, _ in cmds} <= {"primal_infeasible", "max_iter"}


def test_the_objective_guard_is_far_from_a_legitimate_tick():
    """The guard's bound is two orders above what the bowing step asks (60 deg at kp 100)."""
    loop = Loop()
    assert all(loop.tick()[0].ok for _ in range(5))
    loop.ctrl.set_task_gains("chest", 100.0, 20.0)
    now = loop.ctrl.current_value("chest")
    c, s = np.cos(np.radians(60)), np.sin(np.radians(60))
    loop.ctrl.set_reference("chest", Constant(pos=now.pos, rot=np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]) @ now.rot))
    cmd, _ = loop.tick()
    assert cmd.ok
    worst = np.abs(loop.ctrl.stack.b[loop.ctrl.stack.weight != 0]).max()
    assert 50 < worst < loop.cfg.qp.max_task_acceleration / 50


def test_a_non_finite_objective_is_refused_without_solving():
    loop = Loop()
    assert all(loop.tick()[0].ok for _ in range(10))
    loop.ctrl.set_reference("com", Constant(pos=np.array([np.nan, 0.0, 0.9])))
    cmds = [loop.tick() for _ in range(6)]
    for cmd, outer in cmds:
        assert cmd.qp_iterations == 0 and outer == 0
        assert cmd.qp_status == "task 'com' objective not finite"
    assert_failure_path([c for c, _ in cmds], loop.ctrl.torque_limits)


def test_a_task_switched_off_after_a_non_finite_reference_leaves_nothing_behind():
    """Its rows are no longer filled: what its last fill left (a NaN) must not keep every later tick
    refused (nor reach the cost as W b, 0 * NaN being NaN)."""
    loop = Loop()
    assert all(loop.tick()[0].ok for _ in range(10))
    rot = loop.ctrl.current_value("left_hand").rot
    loop.ctrl.set_reference("left_hand", Constant(pos=np.array([np.nan, 0.0, 0.9]), rot=rot))
    cmd, _ = loop.tick()
    assert cmd.qp_status == "task 'left_hand' objective not finite"
    loop.ctrl.set_task_active("left_hand", False)
    cmds = [loop.tick()[0] for _ in range(5)]
    assert all(c.ok for c in cmds), [c.qp_status for c in cmds]
    assert np.isfinite(loop.ctrl.stack.b).all()


def test_a_non_finite_gain_or_weight_is_rejected_and_the_task_keeps_its_own():
    loop = Loop()
    task = loop.ctrl.tasks["left_hand"]
    before = (task.kp, task.kv, task.weight)
    with pytest.raises(ValueError, match="task 'left_hand': kv must be finite"):
        loop.ctrl.set_task_gains("left_hand", 10.0, np.nan)
    with pytest.raises(ValueError, match="task 'left_hand': weight must be finite"):
        loop.ctrl.set_task_weight("left_hand", np.inf)
    assert (task.kp, task.kv, task.weight) == before
    assert loop.tick()[0].ok


class Calls:
    def __init__(self, obj, name):
        self.n, self.f = 0, getattr(obj, name)
        setattr(obj, name, self)

    def __call__(self, *a, **k):
        self.n += 1
        return self.f(*a, **k)


def test_a_refused_tick_assembles_no_cost_and_holds_at_this_ticks_contact_map():
    loop = Loop()
    ctrl, form = loop.ctrl, loop.ctrl.formulation
    assert all(loop.tick()[0].ok for _ in range(10))
    cost, constraints, solve = Calls(form, "cost"), Calls(form, "constraints"), Calls(ctrl.qp, "solve")
    pathological(ctrl, "com far")
    held = [loop.tick()[0] for _ in range(HOLD)]
    assert [c.safe for c in held] == [False] * HOLD
    assert cost.n == 0 and solve.n == 0 and constraints.n == HOLD  # D of this tick for the held solution
    for name, c in ctrl.soles.items():
        cols = form.rho_cols[name]
        # the kernel forms J^T G from pinocchio's joint Jacobians: the same map to rounding
        expected = c.force_map(ctrl.dyn)
        np.testing.assert_allclose(
            form.D[:, cols.start - ctrl.nv : cols.stop - ctrl.nv], expected, rtol=0, atol=1e-12 * np.abs(expected).max()
        )
    safe = [loop.tick()[0] for _ in range(3)]
    assert all(c.safe for c in safe)
    assert cost.n == 0 and solve.n == 0 and constraints.n == HOLD  # the safe command needs neither


@pytest.mark.parametrize("model", ["pyramid", "wrench"])
def test_the_bench_worst_tick_episodes_stop_at_the_caps(model):
    """The episodes of `hrpqp bench`'s worst tick, as it drives them: the CoM target 1000 km away and
    the gains of 1e12 are refused unsolved, the infeasible QP stops within the caps, every tick
    (the episode's and the recovery after it) within the solver's caps (proxsuite: max_iter outer
    and max_iter * (max_iter_in + 1) counted inner iterations; DAQP: qp.active_set_max_iter)."""
    bench = Bench("passivity", BenchSetup(contact_model=model))
    solver = bench.ctrl.qp
    start, steps = 20, 20 + EPISODE_TICKS + 20
    for name in EPISODES:
        episode, ticks = Episode(bench, name, start), []

        def on_tick(k, state, episode=episode, ticks=ticks):
            ticks.append((bench.ctrl.qp.iterations, bench.ctrl.qp.outer_iterations, bench.ctrl.qp.status))
            episode(k, state)

        run = bench.run(steps, on_tick=on_tick)
        assert run["steps"] == steps and not run["fell"]
        for inner, outer, _ in ticks:
            assert outer <= solver.outer_cap and inner <= solver.iteration_cap
        during = ticks[start : start + EPISODE_TICKS]
        if name == "infeasible":
            assert all(status != "solved" and outer >= 1 for _, outer, status in during)
        else:
            assert all(
                inner == outer == 0 and "beyond qp.max_task_acceleration" in status for inner, outer, status in during
            )
        assert ticks[-1][2] == "solved"  # the scenario again after the episode


def test_the_closed_loop_summary_reports_the_solved_ticks_iterations():
    """What the caps must leave room for, per run: `hrpqp simulate --json`'s qp_iterations."""
    desc = RobotDescription.load()
    cfg = ControllerConfig.load()
    ctrl = WholeBodyController(desc, cfg, build_controller_model(desc, 0.1, 0))
    loop = ClosedLoop(Simulator(desc, load_sim_params("sim_bridge.yaml")), ctrl)
    summary = loop.run(0.2)
    stats, log = summary["qp_iterations"], loop.log
    assert log.ok.all() and log.n == 40
    assert stats["outer_max"] == log.qp_outer_iterations.max() <= ctrl.qp.outer_cap
    assert stats["inner_max"] == log.qp_iterations.max() <= ctrl.qp.iteration_cap
    assert 0 < stats["outer_p99_9"] <= stats["outer_max"] and stats["solved_at_outer_cap"] == 0
    assert stats["solved_at_iteration_cap"] == 0
    assert log.qp_outer_iterations[-1] == ctrl.qp.outer_iterations and log.qp_iterations[-1] == ctrl.qp.iterations
