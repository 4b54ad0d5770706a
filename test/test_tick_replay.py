"""The tick's fast paths against the straightforward computation, on the benchmark's closed-loop
ticks (both contact models, the three integral modes).

Every tick: the task stack's rows (J, the objective b) from pinocchio's own frame Jacobians, drifts
and log3 on a Data of the test's, b = kp e + kv (rate_d - J alpha) + ff - drift per task; the task
errors' norms; L s = (C + K) s or lambda diag(M) s, with its anti-windup; the torque law (30) and
its clipping. And the bench's `OurPinocchioCalls` makes the pinocchio calls of the tick, in its
order."""

from collections import Counter

import numpy as np
import pinocchio as pin
import pytest

import hrp_qp_control.controller.constraints as constraints_module
import hrp_qp_control.robot.dynamics as dynamics_module
import hrp_qp_control.controller.qp.formulation as formulation_module
from hrp_qp_control.controller.qp import kernels
from hrp_qp_control.experiments.bench.floors import OurPinocchioCalls
from hrp_qp_control.experiments.bench.ours import Bench, BenchSetup
from hrp_qp_control.robot.state import RobotState
from hrp_qp_control.controller.tasks import ComTask, OrientationTask, PoseTask, PostureTask

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
TICKS = 12


def _close(actual, expected, what):
    scale = max(1.0, float(np.max(np.abs(expected)))) if np.size(expected) else 1.0
    np.testing.assert_allclose(actual, expected, rtol=1e-12, atol=1e-12 * scale, err_msg=what)


def _task_rows(task, model, data, q, v, t):
    """(J, b, tracked error) of an active task, from pinocchio directly (data: kinematics at (q, v)
    with zero acceleration, joint Jacobians, frame placements)."""
    s = task.reference.sample(t)
    if isinstance(task, PostureTask):
        J = np.zeros((task.dim, model.nv))
        J[np.arange(task.dim), task.v_idx] = 1.0
        e = s.pos - q[task.q_idx]
        rate_d, ff, drift = s.vel, s.acc, np.zeros(task.dim)
    elif isinstance(task, ComTask):
        pin.centerOfMass(model, data, q, v, np.zeros(model.nv))
        J = pin.jacobianCenterOfMass(model, data, q)
        e = s.pos - data.com[0]
        rate_d, ff, drift = s.vel, s.acc, data.acom[0].copy()
    else:
        fid = task.frame_id
        J6 = pin.getFrameJacobian(model, data, fid, LWA)
        drift6 = pin.getFrameClassicalAcceleration(model, data, fid, LWA).vector
        oMf = data.oMf[fid]
        e_p = s.pos - oMf.translation if s.pos is not None else None
        e_r = pin.log3(s.rot @ oMf.rotation.T) if s.rot is not None else None
        if isinstance(task, PoseTask):
            J, drift, e = J6, drift6, np.concatenate([e_p, e_r])
            rate_d, ff = np.concatenate([s.vel, s.omega]), np.concatenate([s.acc, s.domega])
        elif isinstance(task, OrientationTask):
            J, drift, e, rate_d, ff = J6[3:], drift6[3:], e_r, s.omega, s.domega
        else:
            J, drift, e, rate_d, ff = J6[:3], drift6[:3], e_p, s.vel, s.acc
    b = task.kp * e + task.kv * (rate_d - J @ v) + ff - drift
    return J, b, e[task.mask != 0]


def _integral_term(ctrl, alpha_r, dyn):
    """L s with its anti-windup, written out (s = alpha_r - alpha at the tick's start)."""
    integral, cfg = ctrl.integral, ctrl.integral.settings
    s = alpha_r - dyn.v
    if integral.mode == "none":
        return np.zeros(ctrl.nv)
    if integral.mode == "decoupled":
        Ls = np.zeros(ctrl.nv)
        Ls[ctrl.act_v] = cfg.lambda_decoupled * np.diag(dyn.M)[ctrl.act_v] * s[ctrl.act_v]
    else:
        data = dyn.model.createData()
        C = pin.computeCoriolisMatrix(dyn.model, data, dyn.q, dyn.v)
        K = cfg.lambda_passivity * (dyn.M if cfg.gain == "mass" else np.eye(ctrl.nv))
        Ls = (C + K) @ s
    ratio = np.max(np.abs(Ls[ctrl.act_v]) / integral.windup_limit)
    return Ls / ratio if ratio > 1.0 else Ls


def _check_tick(ctrl, cmd, alpha_r, t):
    """The tick's arrays and command against the straightforward computation."""
    dyn, st = ctrl.dyn, ctrl.stack
    model, data = dyn.model, dyn.model.createData()
    q, v = dyn.q, dyn.v
    pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    norms = {}
    for task, start in zip(ctrl.tasks.values(), st.starts):
        if not task.active:
            continue
        J, b, tracked = _task_rows(task, model, data, q, v, t)
        rows = slice(start, start + task.dim)
        _close(st.A[rows], J, f"J of {task.name}")
        _close(st.b[rows], b, f"b of {task.name}")
        norms[task.name] = float(np.linalg.norm(tracked))
    assert set(cmd.task_errors) == set(norms)
    for name, value in norms.items():
        assert cmd.task_errors[name] == pytest.approx(value, rel=1e-12, abs=1e-15)
    Ls = _integral_term(ctrl, alpha_r, dyn)
    _close(cmd.integral_term, Ls, "L s")
    u = dyn.M @ cmd.alpha_dot_r + dyn.nle - ctrl.formulation.D @ cmd.rho + cmd.integral_term
    _close(cmd.tau_unclipped, u[ctrl.act_v], "tau unclipped")
    _close(cmd.u_unactuated, u[ctrl.unact_v], "u unactuated")
    lim = ctrl.torque_limits
    np.testing.assert_array_equal(cmd.tau, np.clip(cmd.tau_unclipped, -lim, lim))
    assert cmd.clipped == np.count_nonzero(np.abs(cmd.tau_unclipped) > lim)


@pytest.mark.parametrize("contact_model", ["wrench", "pyramid"])
@pytest.mark.parametrize("mode", ["passivity", "decoupled", "none"])
def test_tick_matches_the_straightforward_computation(mode, contact_model):
    bench = Bench(mode, BenchSetup(contact_model=contact_model))
    ctrl, sim, loop = bench.ctrl, bench.sim, bench.loop
    refs = bench.start()
    t0 = sim.state().t
    for _ in range(TICKS):
        state = loop.robot_state()
        t = state.t - t0
        refs.prepare(t)
        alpha_r = ctrl.integral.alpha_r.copy()
        cmd = ctrl.step(state, t)
        assert cmd.ok
        _check_tick(ctrl, cmd, alpha_r, t)
        sim.step(cmd.tau, loop.steps_per_tick)
        loop.tick += 1


def _arm_with_every_task_type(directory, mode):
    """A fixed-base arm and a controller with a task of each type (posture, CoM, position,
    orientation, pose), references away from the current values, at rest."""
    from fixed_base_robot import FixedBaseRobot, arm_config

    from hrp_qp_control.controller.controller import WholeBodyController
    from hrp_qp_control.controller.config import TaskConfig
    from hrp_qp_control.controller.reference import Constant

    arm = FixedBaseRobot(directory)
    cfg = arm_config(tasks=(), mode=mode)
    cfg.tasks = {
        t.name: t
        for t in (
            TaskConfig("posture", "posture", weight=10.0, kp=50.0, kv=15.0),
            TaskConfig("com", "com", weight=10.0, kp=50.0, kv=15.0, mask=(1.0, 0.0, 1.0)),
            TaskConfig("position", "position", weight=100.0, kp=50.0, kv=15.0, frame="right_hand"),
            TaskConfig("orientation", "orientation", weight=100.0, kp=50.0, kv=15.0, frame="right_hand"),
            TaskConfig("pose", "pose", weight=100.0, kp=50.0, kv=15.0, frame="R_hand"),
        )
    }
    ctrl = WholeBodyController(arm.desc, cfg)
    ctrl.reset(arm.state())
    hand = ctrl.current_value("pose")
    ctrl.set_reference("position", Constant(pos=hand.pos + [0.02, 0.0, -0.03]))
    ctrl.set_reference("orientation", Constant(rot=hand.rot @ pin.utils.rotate("x", 0.2)))
    return arm, ctrl


@pytest.mark.parametrize("mode", ["passivity", "decoupled", "none"])
def test_every_task_type_matches_the_straightforward_computation(tmp_path, mode):
    arm, ctrl = _arm_with_every_task_type(tmp_path, mode)
    for _ in range(TICKS):
        state = arm.state()
        alpha_r = ctrl.integral.alpha_r.copy()
        cmd = ctrl.step(state, state.t)
        assert cmd.ok
        _check_tick(ctrl, cmd, alpha_r, state.t)
        arm.apply(cmd.tau)


def _recording(monkeypatch, log):
    """Every pinocchio call of the tick's modules appended to `log` by name."""
    for module, names in (
        (
            pin,
            [
                "forwardKinematics",
                "crba",
                "nonLinearEffects",
                "centerOfMass",
                "jacobianCenterOfMass",
                "updateFramePlacements",
                "computeCoriolisMatrix",
                "computeGeneralizedGravity",
                "getFrameJacobian",
                "getFrameClassicalAcceleration",
                "log3",
            ],
        ),
        (pin.cholesky, ["decompose", "solve"]),
    ):
        for name in names:
            fn = getattr(module, name)
            monkeypatch.setattr(module, name, lambda *a, _fn=fn, _name=name, **k: log.append(_name) or _fn(*a, **k))
    # the modules' own bindings of the same functions
    for module in (dynamics_module, constraints_module, formulation_module):
        for alias in ("_frame_jacobian", "_frame_classical_acceleration", "_log3"):
            if hasattr(module, alias):
                fn = getattr(module, alias)
                name = fn.__name__
                monkeypatch.setattr(
                    module, alias, lambda *a, _fn=fn, _name=name, **k: log.append(_name) or _fn(*a, **k)
                )


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
@pytest.mark.parametrize("contact_model", ["wrench", "pyramid"])
@pytest.mark.parametrize("mode", ["passivity", "decoupled", "none"])
def test_our_pinocchio_calls_are_the_ticks(monkeypatch, mode, contact_model, compiled):
    """Either formulation (the compiled one reads the soles' Jacobians in place)."""
    if compiled and not kernels.COMPILED:
        pytest.skip("the formulation is not compiled (numba missing, or NUMBA_DISABLE_JIT)")
    bench = Bench(mode, BenchSetup(contact_model=contact_model))
    ctrl, loop = bench.ctrl, bench.loop
    ctrl.formulation.compiled = compiled
    if not compiled:  # the frame tasks' rows by their own pinocchio calls too
        ctrl.stack.frame_tasks = None
    refs = bench.start()
    ctrl.set_task_active("right_hand", False)  # an inactive frame task makes no call
    calls = OurPinocchioCalls(ctrl)
    state = loop.robot_state()
    refs.prepare(0.0)
    tick: list[str] = []
    probe: list[str] = []
    _recording(monkeypatch, tick)
    assert ctrl.step(state, 0.0).ok
    monkeypatch.undo()
    _recording(monkeypatch, probe)
    calls(ctrl.dyn.q, ctrl.dyn.v)
    monkeypatch.undo()
    # compiled: no log3 and no drift call (the soles' and the frame tasks' in the kernels, from the
    # joint Jacobians); else a drift per sole in contact at least
    drifts = Counter(tick)["getFrameClassicalAcceleration"]
    assert ("log3" in tick) != compiled and (drifts == 0 if compiled else drifts >= len(ctrl.soles))
    assert probe == tick


@pytest.mark.parametrize("mode", ["passivity", "none"])
def test_our_pinocchio_calls_are_the_ticks_for_every_task_type(tmp_path, monkeypatch, mode):
    arm, ctrl = _arm_with_every_task_type(tmp_path, mode)
    calls = OurPinocchioCalls(ctrl)
    tick: list[str] = []
    probe: list[str] = []
    _recording(monkeypatch, tick)
    assert ctrl.step(arm.state(), 0.0).ok
    monkeypatch.undo()
    _recording(monkeypatch, probe)
    calls(ctrl.dyn.q, ctrl.dyn.v)
    monkeypatch.undo()
    frames_compiled = ctrl.stack.frame_tasks is not None  # then no call of the frame tasks' own
    assert Counter(tick)["log3"] == (0 if frames_compiled else 2)
    assert Counter(tick)["getFrameJacobian"] == (0 if frames_compiled else 3)
    assert probe == tick


@pytest.mark.parametrize("gain", ["mass", "identity"])
def test_integral_kernel_equals_the_numpy_term(monkeypatch, gain):
    """core/tick_kernels.passivity_gain (compiled, and as Python) against IntegralTerm's numpy
    path: L s and the anti-windup, saturated or not, a NaN propagated."""
    from hrp_qp_control.controller import tick_kernels
    from hrp_qp_control.controller.integral import IntegralSettings, IntegralTerm

    rng = np.random.default_rng(7)
    nv, act = 12, np.arange(6, 12)

    class Dyn:
        pass

    for scale in (1e-3, 1e3, np.nan):
        dyn = Dyn()
        X = rng.normal(size=(nv, nv))
        dyn.M, dyn.C = X @ X.T + nv * np.eye(nv), np.asfortranarray(rng.normal(size=(nv, nv)))
        dyn.v = rng.normal(size=nv)
        results = []
        for compiled in (True, False):
            monkeypatch.setattr(tick_kernels, "COMPILED", compiled and kernels.COMPILED)
            term = IntegralTerm(nv, act, np.full(6, 50.0), 0.005, IntegralSettings(mode="passivity", gain=gain))
            # the same alpha_r for both paths: drawn for the first, reused for the second
            term.alpha_r[:] = dyn.v + scale * rng.normal(size=nv) if compiled else results[0][2]
            alpha_r = term.alpha_r.copy()
            Ls = term.compute(dyn).copy()
            results.append((Ls, term.alpha_r.copy(), alpha_r, term.saturated))
        (Ls_k, ar_k, _, sat_k), (Ls_n, ar_n, _, sat_n) = results
        assert sat_k == sat_n == (scale == 1e3)
        finite = Ls_n[np.isfinite(Ls_n)]
        np.testing.assert_allclose(Ls_k, Ls_n, rtol=1e-12, atol=1e-12 * max([1.0, *np.abs(finite)]))
        np.testing.assert_allclose(ar_k, ar_n, rtol=1e-12, atol=1e-12)
        s = results[0][2] - dyn.v
        args = (dyn.C, dyn.M, results[0][2], dyn.v, 0.5, gain == "mass", np.ones(nv), np.zeros(nv), np.zeros(nv))
        assert np.isnan(tick_kernels.passivity_gain.py_func(*args)) == np.isnan(scale)
        if not np.isnan(scale):
            out = np.zeros(nv)
            tick_kernels.passivity_gain.py_func(*args[:7], np.zeros(nv), out)
            K = 0.5 * (dyn.M if gain == "mass" else np.eye(nv))
            np.testing.assert_allclose(out, (dyn.C + K) @ s, rtol=1e-12, atol=1e-12)


def test_torque_kernels_equal_the_numpy_law(monkeypatch):
    """core/tick_kernels.torque_law and clip (compiled, and as Python) against TorqueLaw's numpy
    path: u = M a + nle - D rho + L s, the clip and its count, a NaN kept."""
    from hrp_qp_control.controller import tick_kernels
    from hrp_qp_control.controller.torque import TorqueLaw

    rng = np.random.default_rng(11)
    nv, nrho, act, unact = 12, 8, slice(6, 12), slice(0, 6)

    class Dyn:
        pass

    dyn = Dyn()
    dyn.M, dyn.nle = rng.normal(size=(nv, nv)), rng.normal(size=nv)
    D, a, rho, Ls = rng.normal(size=(nv, nrho)), rng.normal(size=nv), rng.normal(size=nrho), rng.normal(size=nv)
    lim = np.full(6, 1.0)
    outs = []
    for compiled in (True, False):
        monkeypatch.setattr(tick_kernels, "COMPILED", compiled and kernels.COMPILED)
        law = TorqueLaw(nv, act, unact, lim)
        tau_u, u_un = law(dyn, D, a, rho, Ls)
        x = np.array([0.5, -3.0, 2.0, np.nan, -0.25, 1.0])
        outs.append((tau_u, u_un, *law.clip(tau_u), *law.clip(x)))
    (t1, u1, c1, n1, x1, m1), (t2, u2, c2, n2, x2, m2) = outs
    u = dyn.M @ a + dyn.nle - D @ rho + Ls
    for t, un in ((t1, u1), (t2, u2)):
        np.testing.assert_allclose(t, u[act], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(un, u[unact], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(c1, c2, rtol=1e-12, atol=1e-12)
    assert n1 == n2 == np.count_nonzero(np.abs(t2) > lim)
    np.testing.assert_array_equal(x1, x2)
    np.testing.assert_array_equal(x1, [0.5, -1.0, 1.0, np.nan, -0.25, 1.0])
    assert m1 == m2 == 2
    out = np.zeros(6)
    assert tick_kernels.clip.py_func(np.array([2.0, -2.0, 0.0, np.nan, 0.5, -1.5]), lim, out) == 3
    np.testing.assert_array_equal(out, [1.0, -1.0, 0.0, np.nan, 0.5, -1.0])


@pytest.mark.skipif(not kernels.COMPILED, reason="the kernels are not compiled (numba missing, or NUMBA_DISABLE_JIT)")
@pytest.mark.parametrize("mode", ["passivity", "none"])
def test_no_tick_kernel_compiles_inside_a_tick(mode):
    """The integral term's and the torque law's kernels are compiled (or loaded) at construction."""
    from hrp_qp_control.controller import tick_kernels

    names = ("passivity_gain", "torque_law", "clip")
    bench = Bench(mode, BenchSetup(contact_model="wrench"))
    counts = {name: len(getattr(tick_kernels, name).signatures) for name in names}
    assert all(counts.values())
    bench.run(10)
    state = bench.loop.robot_state()
    bad = RobotState(t=state.t, q=np.full_like(state.q, np.nan), v=state.v)
    assert not bench.ctrl.step(bad, 1.0).ok  # refused: the safe command, clipped
    assert {name: len(getattr(tick_kernels, name).signatures) for name in names} == counts
