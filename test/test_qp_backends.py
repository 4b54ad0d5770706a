"""The QP backends behind `qp.solver` (controller/qp/solver.py, backends.py) and the reduced QP
(reduced.py): each finds the optimum of QPs built from their KKT conditions (a known solution and
multipliers), in the common multiplier convention; each reports an infeasible QP as not solved;
the reduced QP gives the full one's solution; the setting's errors are one line; the controller
runs with each backend."""

import sys

import numpy as np
import pytest

from hrp_qp_control.controller.qp.problem import QPProblem
from hrp_qp_control.controller.qp.solver import QPSettings, make_solver
from hrp_qp_control.experiments.bench.solvers import RESIDUAL_BAR, available, residuals
from hrp_qp_control.params.controller import SOLVERS
from hrp_qp_control.robot.description import ConfigError

INSTALLED, MISSING = available(SOLVERS)
VARIANTS = [(name, reduced) for name in INSTALLED for reduced in (False, True)]


def kkt_qp(seed: int, n: int = 12, n_eq: int = 3, n_in: int = 8) -> tuple[QPProblem, np.ndarray, tuple]:
    """A strictly convex QP whose optimum x* is chosen, with the multipliers that make it one:
    g = -(H x* + A^T y + C^T z + z_box), z and z_box nonzero only at bounds x* meets (sign: the
    solver module's convention)."""
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((n, n))
    H = M @ M.T + 0.1 * np.eye(n)
    A, C = rng.standard_normal((n_eq, n)), rng.standard_normal((n_in, n))
    x = rng.standard_normal(n)
    b, Cx = A @ x, C @ x
    l, u = Cx - rng.uniform(0.1, 1.0, n_in), Cx + rng.uniform(0.1, 1.0, n_in)
    z = np.zeros(n_in)
    l[0], z[0] = Cx[0], -rng.uniform(0.5, 2.0)  # row 0 at its lower bound
    u[1], z[1] = Cx[1], rng.uniform(0.5, 2.0)  # row 1 at its upper bound
    u[2] = np.inf  # a one-sided row
    lb, ub = x - rng.uniform(0.1, 1.0, n), x + rng.uniform(0.1, 1.0, n)
    z_box = np.zeros(n)
    ub[3], z_box[3] = x[3], rng.uniform(0.5, 2.0)  # variable 3 at its upper bound
    lb[4] = -np.inf
    y = rng.standard_normal(n_eq)
    g = -(H @ x + A.T @ y + C.T @ z + z_box)
    return QPProblem(H, g, A, b, C, l, u, lb, ub), x, (y, z, z_box)


@pytest.mark.parametrize("name,reduced", VARIANTS)
@pytest.mark.parametrize("seed", range(3))
def test_each_backend_finds_the_optimum_its_kkt_conditions_define(name, reduced, seed):
    p, x, (y, z, z_box) = kkt_qp(seed)
    s = make_solver(12, 8, QPSettings(solver=name, eliminate_equalities=reduced, max_iter=100, max_iter_in=100))
    assert s.solve(p), s.status
    np.testing.assert_allclose(s.x, x, atol=1e-4)
    np.testing.assert_allclose(s.y, y, atol=1e-3)
    np.testing.assert_allclose(s.z, z, atol=1e-3)
    np.testing.assert_allclose(s.z_box, z_box, atol=1e-3)
    primal, dual = residuals(p, s)
    assert primal < 1e-5 and dual < 1e-5
    assert s.solve_time_s > 0.0 and s.working_set()[0] == -1 and s.working_set()[1] == 1


@pytest.mark.parametrize("name,reduced", VARIANTS)
def test_each_backend_reports_an_infeasible_qp_and_solves_the_next_feasible_one(name, reduced):
    p, x, _ = kkt_qp(7)
    l, u = p.l.copy(), p.u.copy()
    l[5], u[5] = 2.0, 3.0  # row 5 within [2, 3] and, through row 6 = -row 5, within [-1, 1]: none can
    C = p.C.copy()
    C[6], l[6], u[6] = -C[5], -1.0, 1.0
    bad = p._replace(C=C, l=l, u=u)
    s = make_solver(12, 8, QPSettings(solver=name, eliminate_equalities=reduced))
    assert not s.solve(bad)
    assert s.status != "solved"
    if name != "proxsuite" and not name.startswith("proxsuite"):  # proxsuite may stop at its caps instead
        assert s.status == "primal_infeasible"
    assert s.solve(p), s.status
    np.testing.assert_allclose(s.x, x, atol=1e-4)


@pytest.mark.parametrize("name", INSTALLED)
def test_the_reduced_qp_of_a_controller_tick_gives_the_full_ones_torques(name):
    """A standing tick of the controller (two soles: 18 equality rows) solved full and reduced by
    the same backend: both within the residual bar on the full QP, and the active-set backends'
    joint torques of (30) the exact optimum's (DAQP at 1e-9 on the full QP) within 1e-6 N m. (An
    inexact backend's torques may differ more: its dual tolerance allows the contact forces'
    internal part, whose only curvature is gamma, to move by up to eps_abs / gamma; measured up to
    0.24 N m at eps_abs 1e-6, docs/solvers.md.)"""
    from hrp_qp_control.controller.config import ControllerConfig
    from hrp_qp_control.controller.controller import WholeBodyController
    from hrp_qp_control.robot.description import RobotDescription
    from hrp_qp_control.robot.state import RobotState
    from hrp_qp_control.experiments.bench.qp_set import torques

    desc = RobotDescription.load()
    ctrl = WholeBodyController(desc, ControllerConfig.load())
    state = RobotState(t=0.0, q=ctrl.dyn.q.copy(), v=np.zeros(ctrl.nv))  # both soles anchored where they are
    ctrl.reset(state)
    cmd = ctrl.step(state, 0.0)
    assert cmd.ok
    p = QPProblem(*(np.array(a, copy=True) for a in ctrl.qp.problem))
    assert p.A.shape[0] == 18
    exact = make_solver(ctrl.nx, ctrl.qp.n_in, QPSettings(solver="daqp", eps_abs=1e-9))
    assert exact.solve(p)
    tau_exact = torques(p, exact.x, desc.nj)
    for reduced in (False, True):
        s = make_solver(ctrl.nx, ctrl.qp.n_in, QPSettings(solver=name, eliminate_equalities=reduced))
        assert s.solve(p), s.status
        primal, dual = residuals(p, s)
        assert primal <= RESIDUAL_BAR and dual <= RESIDUAL_BAR, (reduced, primal, dual)
        if name in ("daqp", "quadprog"):
            np.testing.assert_allclose(torques(p, s.x, desc.nj), tau_exact, atol=1e-6)
    # the torques from the QP alone (qp_set.torques) are the controller's own answer
    np.testing.assert_allclose(torques(p, ctrl.qp.x, desc.nj), cmd.tau_unclipped, atol=1e-9)


def test_an_unknown_solver_is_a_one_line_error():
    with pytest.raises(ConfigError, match=r"qp.solver: must be one of .*'proxsuite'") as e:
        make_solver(3, 1, QPSettings(solver="cplex"))
    assert "\n" not in str(e.value)
    from hrp_qp_control.controller.config import ControllerConfig

    with pytest.raises(ConfigError, match="qp.solver") as e:
        ControllerConfig.from_dict({"qp": {"solver": "cplex"}})
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("name,module", [("daqp", "daqp"), ("quadprog", "quadprog"), ("piqp", "piqp")])
@pytest.mark.parametrize("reduced", [False, True])
def test_a_missing_backend_package_is_a_one_line_error(monkeypatch, name, module, reduced):
    monkeypatch.setitem(sys.modules, module, None)  # its import then raises ImportError
    with pytest.raises(ConfigError, match=rf"qp.solver: '{name}' needs the Python package '{module}'") as e:
        make_solver(3, 1, QPSettings(solver=name, eliminate_equalities=reduced))
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("name", INSTALLED)
def test_the_controller_stands_with_each_backend(name):
    """Half a second of standing in the closed loop with each backend: every tick solved, the
    robot up."""
    from hrp_qp_control.controller.config import ControllerConfig
    from hrp_qp_control.controller.controller import WholeBodyController
    from hrp_qp_control.experiments.closed_loop import ClosedLoop
    from hrp_qp_control.robot.description import RobotDescription
    from sim_bridge.params import load_sim_params
    from sim_bridge.simulator import Simulator

    desc = RobotDescription.load()
    cfg = ControllerConfig.load()
    cfg.qp.solver = name
    ctrl = WholeBodyController(desc, cfg)
    loop = ClosedLoop(Simulator(desc, load_sim_params()), ctrl)
    summary = loop.run(0.5)
    assert not summary["fell"]
    assert bool(loop.log.ok.all()), name


@pytest.mark.parametrize("name", [n for n in INSTALLED if n in ("daqp", "quadprog")])
def test_the_reduced_qp_follows_the_contact_set_at_the_same_row_count(name):
    """Single support on the right sole, then on the left (12 equality rows each, other columns):
    one reduced solver, each QP's torques the exact optimum's (recorded lifting_feet QPs)."""
    from hrp_qp_control.experiments.bench.qp_set import load, torques

    _, qps = load()
    single = [q for q in qps if q.feasible and q.problem.A.shape[0] == 12 and q.problem.H.shape[0] == 53]
    pattern = {(q.problem.A[6:] != 0).any(axis=0).tobytes() for q in single}  # the sole's rows (34)
    assert len(pattern) == 2  # the two single supports
    first = (single[0].problem.A[6:] != 0).any(axis=0).tobytes()
    other = next(q for q in single if (q.problem.A[6:] != 0).any(axis=0).tobytes() != first)
    s = make_solver(53, single[0].problem.C.shape[0], QPSettings(solver=name, eliminate_equalities=True))
    for q in (single[0], other, single[0]):
        assert s.solve(q.problem), s.status
        np.testing.assert_allclose(
            torques(q.problem, s.x, q.n_torque_rows), torques(q.problem, q.x_ref, q.n_torque_rows), atol=1e-6
        )
    # a kept basis that no longer fits the rows (here: singular, the last columns, on which the
    # sole's rows (34) are zero): a new basis chosen and the QP solved again
    from hrp_qp_control.controller.qp.reduced import _Shape

    from hrp_qp_control.controller.qp.reduced import pattern

    key = (12, pattern(other.problem.A))
    n = other.problem.H.shape[0]
    stale = s._shapes[key] = _Shape(other.problem, np.arange(n - 12, n), np.arange(n - 12), s._shapes[key].solver)
    assert s.solve(other.problem), s.status
    assert s._shapes[key] is not stale
    np.testing.assert_allclose(torques(other.problem, s.x, 35), torques(other.problem, other.x_ref, 35), atol=1e-6)


@pytest.mark.parametrize("name,reduced", [(n, r) for n, r in VARIANTS if n in ("daqp", "quadprog", "proxsuite")])
def test_a_backend_returns_to_a_contact_set_it_left(name, reduced):
    """lifting_feet's QPs in the order a controller meets them, double support, single support,
    double support again (recorded, pyramid model): every one solved, the active-set backends'
    torques the exact optimum's."""
    from hrp_qp_control.experiments.bench.qp_set import load, torques

    _, qps = load()
    run = [q for q in qps if q.segment.startswith("lifting_feet/pyramid/switch") and q.feasible]
    n_eq = [q.problem.A.shape[0] for q in run]
    assert 18 in n_eq and 12 in n_eq and n_eq.index(12) < len(n_eq) - 1 - n_eq[::-1].index(18)  # 18 after 12
    p0 = run[0].problem
    s = make_solver(p0.H.shape[0], p0.C.shape[0], QPSettings(solver=name, eliminate_equalities=reduced))
    for q in run:
        assert s.solve(q.problem), (q.segment, q.tick, s.status)
        if name != "proxsuite":
            tau, ref = torques(q.problem, s.x, q.n_torque_rows), torques(q.problem, q.x_ref, q.n_torque_rows)
            np.testing.assert_allclose(tau, ref, atol=1e-6)


@pytest.mark.slow
def test_lifting_feet_under_table2_solves_every_tick_with_the_default_backend():
    """The whole lifting_feet scenario (passivity, Table II contact, 24 s): no QP failure. With
    DAQP warm-started at a touch-down from the double-support working set it had left seconds
    before, two ticks returned NaN (ticks 2200 and 3901)."""
    from dataclasses import replace

    from hrp_qp_control.controller.config import ControllerConfig
    from hrp_qp_control.controller.controller import WholeBodyController
    from hrp_qp_control.experiments.closed_loop import ClosedLoop
    from hrp_qp_control.experiments.scenario_runner import ScenarioHook
    from hrp_qp_control.experiments.setups import SETUPS
    from hrp_qp_control.robot.description import RobotDescription
    from hrp_qp_control.robot.model import build_controller_model
    from sim_bridge.params import load_sim_params
    from sim_bridge.simulator import Simulator

    cfg = ControllerConfig.load()
    assert cfg.qp.solver == "daqp" and not cfg.qp.eliminate_equalities
    desc = RobotDescription.load(cfg.robot)
    ctrl = WholeBodyController(desc, cfg, build_controller_model(desc, 0.10, 0))
    setup = SETUPS["table2"]
    loop = ClosedLoop(
        Simulator(desc, setup.sim_params(replace(load_sim_params(), robot=cfg.robot))), ctrl, setup.velocity
    )
    hook = ScenarioHook(loop, "lifting_feet")
    summary = hook.finish(loop.run(hook.duration, hook=hook))
    assert summary["completed"] and not summary["fell"]
    assert summary["qp_failures"] == 0
