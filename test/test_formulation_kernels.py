"""The QP of replayed closed-loop ticks (controller/qp/formulation.py: its kernels in controller/qp/kernels.py, and
its numpy version, the one without numba) against the straightforward numpy expressions of (22)
and (32)-(34), in both contact models and the three integral modes, through a sole's release
(active, releasing, released); the kernels compiled and run as Python on the same inputs;
pinocchio's log3 against the kernels'; no compilation inside a tick; and the six-joint legs' QP the
same, bit for bit, with the dependent-row cut (kernels.independent_rows) as without it."""

import copy

import numpy as np
import pinocchio as pin
import pytest

from hrp_qp_control.experiments.closed_loop import ClosedLoop
from hrp_qp_control.controller.qp import formulation, kernels
from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.controller.config import ControllerConfig
from hrp_qp_control.robot.dynamics import LOCAL, LWA
from sim_bridge.params import SimParams
from sim_bridge.simulator import Simulator

KERNELS = ("fill_cost", "fill_constraints", "fill_force_regularisation", "fill_frame_tasks", "independent_rows")
RELEASED_SOLE = "left"


def controller(desc, model, mode, compiled=None):
    """The controller and its closed loop; compiled False: the formulation's numpy version."""
    cfg = ControllerConfig.load()
    cfg.contacts.model = model
    cfg.contacts.release_duration = 0.05
    cfg.integral.mode = mode
    if compiled is None or compiled == kernels.COMPILED:
        ctrl = WholeBodyController(desc, cfg)
    else:
        saved, kernels.COMPILED = kernels.COMPILED, compiled
        try:
            ctrl = WholeBodyController(desc, cfg)
        finally:
            kernels.COMPILED = saved
    assert ctrl.formulation.compiled == (kernels.COMPILED if compiled is None else compiled)
    loop = ClosedLoop(Simulator(desc, SimParams()), ctrl)
    loop.start()
    return ctrl, loop


def run_releasing(ctrl, loop, duration, on_tick):
    """The closed loop, the left sole released at 0.04 s; on_tick(ctrl, Ls, MinvLs, aware) after
    each step (the formulation's arrays and the dynamics still those of that tick)."""
    form = ctrl.formulation
    fill = form.constraints
    seen = {}

    def constraints(dyn, q, v, Ls, MinvLs, aware, t=0.0):
        seen["args"] = (Ls.copy(), MinvLs.copy(), aware)
        fill(dyn, q, v, Ls, MinvLs, aware, t)

    form.constraints = constraints
    sole = next(s for s in ctrl.soles if s.startswith(RELEASED_SOLE))

    def hook(t, state, c):
        if t >= 0.04 and c.contact_state(sole) == "active":
            c.set_contact(sole, False, t)

    step = ctrl.step

    def stepped(state, t):
        cmd = step(state, t)
        on_tick(ctrl, *seen["args"])
        return cmd

    ctrl.step = stepped
    loop.run(duration, hook=hook, stop_on_fall=False)
    return sole


def reference(ctrl, Ls, MinvLs, aware):
    """(22), (32)-(34), the bounds and the forces' regularisation, each written out in numpy."""
    f, dyn, st = ctrl.formulation, ctrl.dyn, ctrl.stack
    nv, nx, gamma = ctrl.nv, f.nx, ctrl.config.regularization
    act, unact = ctrl.act_v, ctrl.unact_v
    M, nle = dyn.M, dyn.nle
    if not aware:
        Ls = MinvLs = np.zeros(nv)
    W2 = np.diag(st.weight**2)
    Q = st.A.T @ W2 @ st.A
    s = max(1.0, Q.diagonal().max())
    H = np.zeros((nx, nx))
    H[:nv, :nv] = Q / s + gamma * np.eye(nv)
    g = np.zeros(nx)
    g[:nv] = -(st.A.T @ W2 @ st.b) / s
    D = np.hstack(
        [pin.getFrameJacobian(dyn.model, dyn.data, c.frame_id, LOCAL).T @ c.G_local for c in ctrl.soles.values()]
    )
    A_eq = [np.hstack([M[unact], -D[unact]])]
    b_eq = [-nle[unact] - Ls[unact]]
    l_box, u_box = np.full(nx, -np.inf), np.full(nx, np.inf)
    u_in = [ctrl.formulation.tau_qp - nle[act] - Ls[act]]
    for name, c in ctrl.soles.items():
        cols = f.rho_cols[name]
        if c.in_qp:
            J = pin.getFrameJacobian(dyn.model, dyn.data, c.frame_id, LWA)
            oMf = dyn.data.oMf[c.frame_id]
            e = np.concatenate([c.p_d - oMf.translation, pin.log3(c.R_d @ oMf.rotation.T)])
            drift = pin.getFrameClassicalAcceleration(dyn.model, dyn.data, c.frame_id, LWA).vector
            A_eq.append(np.hstack([J, np.zeros((6, nx - nv))]))
            b_eq.append(c.kp * e - c.kv * (J @ dyn.v) - drift - J @ MinvLs)
        if c.model == "pyramid":
            l_box[cols], u_box[cols] = 0.0, (np.inf if c.in_qp else 0.0)
            u_in.append([c.fz_max if c.in_qp else np.inf])
        else:
            if c.in_qp:
                l_box[cols.start + 2], u_box[cols.start + 2] = 0.0, c.fz_max
            else:
                l_box[cols], u_box[cols] = 0.0, 0.0
            u_in.append(np.zeros(c.inequalities.shape[0]))
    jl = ctrl.joint_limits
    qj, vj = ctrl._q[jl.q_idx], ctrl._v[jl.v_idx]
    pred = qj + vj * jl.hp
    k = 2.0 / jl.hp**2
    hi = np.minimum(k * (jl.q_max - pred), (jl.v_max - vj) / jl.hv)
    lo = np.minimum(np.maximum(k * (jl.q_min - pred), (-jl.v_max - vj) / jl.hv), hi)
    l_box[act], u_box[act] = lo, hi
    D_b = D[unact]
    H[nv:, nv:] = gamma * (np.eye(nx - nv) - D_b.T @ np.linalg.inv(D_b @ D_b.T) @ D_b)
    C_rows = [np.hstack([M[act], -D[act]])]
    for name, c in ctrl.soles.items():
        row = np.zeros((c.inequalities.shape[0], nx))
        row[:, f.rho_cols[name]] = c.inequalities
        C_rows.append(row)
    return {
        "H_tasks": H[:nv, :nv],
        "H_forces": H[nv:, nv:],
        "H_cross": H[:nv, nv:],
        "g": g,
        "D": D,
        "A_eq": np.vstack(A_eq),
        "b_eq": np.concatenate(b_eq),
        "C_in": np.vstack(C_rows),
        "l_in": np.concatenate(
            [-ctrl.formulation.tau_qp - nle[act] - Ls[act], np.full(len(f.u_in) - len(act), -np.inf)]
        ),
        "u_in": np.concatenate(u_in),
        "l_box": l_box,
        "u_box": u_box,
    }


def assert_close(name, x, ref, rtol=1e-12):
    assert x.shape == ref.shape, name
    finite = np.isfinite(ref)
    np.testing.assert_array_equal(x[~finite], ref[~finite], err_msg=name)
    scale = np.abs(ref[finite]).max(initial=0.0)
    err = np.abs(x[finite] - ref[finite]).max(initial=0.0)
    assert err <= rtol * scale, f"{name}: {err:.3g} against {scale:.3g}"


def formulation_arrays(ctrl):
    f, nv = ctrl.formulation, ctrl.nv
    H, g, A, b, C, l, u, lb, ub = f.problem()
    return {
        "H_tasks": H[:nv, :nv],
        "H_forces": H[nv:, nv:],
        "H_cross": H[:nv, nv:],
        "g": g,
        "D": f.D,
        "A_eq": A,
        "b_eq": b,
        "C_in": C,
        "l_in": l,
        "u_in": u,
        "l_box": lb,
        "u_box": ub,
    }


@pytest.mark.parametrize("compiled", [True, False], ids=["kernels", "numpy"])
@pytest.mark.parametrize("mode", ["none", "decoupled", "passivity"])
@pytest.mark.parametrize("model", ["pyramid", "wrench"])
def test_replayed_ticks_match_the_equations(desc, model, mode, compiled):
    if compiled and not kernels.COMPILED:
        pytest.skip("kernels not compiled (numba missing or NUMBA_DISABLE_JIT)")
    ctrl, loop = controller(desc, model, mode, compiled)
    states = []

    def check(c, Ls, MinvLs, aware):
        ref = reference(c, Ls, MinvLs, aware)
        for name, x in formulation_arrays(c).items():
            assert_close(name, x, ref[name])
        states.append(next(s.state for n, s in c.soles.items() if n.startswith(RELEASED_SOLE)))

    run_releasing(ctrl, loop, 0.15, check)
    assert {"active", "releasing", "released"} <= set(states)  # every sole state was replayed
    assert len(states) == ctrl.ticks


@pytest.mark.parametrize("compiled", [True, False], ids=["kernels", "numpy"])
def test_a_soles_anchor_and_gains_set_at_run_time_reach_the_qp(desc, compiled):
    """Assigned (p_d, R_d, kv) or written in place (kp[:]): the next tick's rows (34) use them."""
    if compiled and not kernels.COMPILED:
        pytest.skip("kernels not compiled (numba missing or NUMBA_DISABLE_JIT)")
    ctrl, loop = controller(desc, "wrench", "passivity", compiled)
    sole = next(s for n, s in ctrl.soles.items() if not n.startswith(RELEASED_SOLE))
    checked = []

    def check(c, Ls, MinvLs, aware):
        ref = reference(c, Ls, MinvLs, aware)
        for name, x in formulation_arrays(c).items():
            assert_close(name, x, ref[name])
        checked.append(c.ticks)
        if c.ticks == 3:
            sole.R_d = pin.utils.rotate("x", 0.02) @ sole.R_d
            sole.p_d = sole.p_d + [0.0, 0.0, 0.001]
            sole.kv = 1.5 * sole.kv
            sole.kp[:] = 1.2 * sole.kp

    run_releasing(ctrl, loop, 0.05, check)
    assert len(checked) > 5


@pytest.mark.parametrize("compiled", [True, False], ids=["kernels", "numpy"])
@pytest.mark.parametrize("model", ["pyramid", "wrench"])
def test_six_joint_legs_qp_is_unchanged_by_the_dependent_row_cut(desc, model, compiled, monkeypatch):
    """The HRP-5P-like robot's QP, every tick through a sole's release: the arrays it was solved with
    (the cut in) bit for bit those filled again at the same state with the cut replaced by keeping
    every row (the QP before the cut). On the same state: two closed loops in one process differ
    by proxsuite's rounding (runtime/determinism.py), not by the QP."""
    if compiled and not kernels.COMPILED:
        pytest.skip("kernels not compiled (numba missing or NUMBA_DISABLE_JIT)")
    ctrl, loop = controller(desc, model, "passivity", compiled)
    gamma, checked = ctrl.config.regularization, []

    def keep_all(A, b, r0, r1, nv, tol, removed):
        return r1 - r0

    def check(c, Ls, MinvLs, aware):
        form = c.formulation
        solved = [x.tobytes() for x in form.problem()]
        assert not form.released_rows
        with monkeypatch.context() as m:
            m.setattr(kernels, "independent_rows", keep_all)
            m.setattr(formulation, "independent_rows_numpy", keep_all)
            form.constraints(c.dyn, c._q, c._v, Ls, MinvLs, aware, c._t)
            form.regularise_forces(gamma)
        assert [x.tobytes() for x in form.problem()] == solved
        checked.append(form.n_eq)

    run_releasing(ctrl, loop, 0.15, check)
    assert len(checked) == 30 and {18, 12} <= set(checked) and loop.log.ok.all()


def test_compiled_and_plain_kernels_agree(desc, monkeypatch):
    """Each kernel's inputs on replayed ticks, run compiled and as Python (its py_func)."""
    if not kernels.COMPILED:
        pytest.skip("kernels not compiled (numba missing or NUMBA_DISABLE_JIT)")
    calls = []
    for name in KERNELS:
        compiled = getattr(kernels, name)

        def recorded(*args, _f=compiled, _name=name):
            before = copy.deepcopy(args)
            out = _f(*args)
            calls.append((_name, _f, before, copy.deepcopy(args), out))
            return out

        monkeypatch.setattr(kernels, name, recorded)
    for model in ("pyramid", "wrench"):
        ctrl, loop = controller(desc, model, "passivity")
        run_releasing(ctrl, loop, 0.1, lambda *a: None)
    assert {c[0] for c in calls} == set(KERNELS)
    for name, compiled, before, after, out in calls:
        args = copy.deepcopy(before)
        assert compiled.py_func(*args) == out, name
        for i, (x, y) in enumerate(zip(args, after)):
            if isinstance(x, np.ndarray) and x.dtype == float:
                assert_close(f"{name} argument {i}", x, y)


def test_no_compilation_inside_a_tick(desc):
    """The controller's construction compiled (or loaded) every kernel its ticks call."""
    if not kernels.COMPILED:
        pytest.skip("kernels not compiled (numba missing or NUMBA_DISABLE_JIT)")
    ctrl, loop = controller(desc, "wrench", "passivity")
    counts = {name: len(getattr(kernels, name).signatures) for name in KERNELS}
    assert min(counts.values()) >= 1
    run_releasing(ctrl, loop, 0.1, lambda *a: None)
    assert {name: len(getattr(kernels, name).signatures) for name in KERNELS} == counts


def rotations():
    """Rotations about random axes at angles from 0 to pi, the two ends and their neighbourhoods
    (Taylor expansion at 0, the axis from the symmetric part near pi) included."""
    rng = np.random.default_rng(3)
    angles = [0.0, 1e-9, 1e-5, 1e-4 * (1 - 1e-9), 1e-4 * (1 + 1e-9), 0.3, 1.0, 2.5, np.pi - 1e-2, np.pi - 1e-3]
    angles += [np.pi - 1e-6, np.pi - 1e-9, *rng.uniform(0, np.pi, 40)]
    for theta in angles:
        for axis in (*np.eye(3), *rng.normal(size=(3, 3))):
            yield theta, axis / np.linalg.norm(axis)


@pytest.mark.parametrize("plain", [False, True])
def test_log3_is_pinocchios(plain):
    log3 = kernels.log3.py_func if plain else kernels.log3
    out = np.zeros(3)
    for theta, axis in rotations():
        R = pin.exp3(theta * axis)
        log3(R, out)
        ref = pin.log3(R)
        # near pi both answers are logs of R: pinocchio and the kernel may pick opposite signs at pi
        assert np.abs(out - ref).max() <= 1e-10 * max(theta, 1e-300) or np.abs(out + ref).max() <= 1e-6, (
            theta,
            out,
            ref,
        )
        np.testing.assert_allclose(pin.exp3(out), R, atol=1e-12)
