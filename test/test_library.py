"""The open library: a task and a constraint of one's own (hrp_qp_control.Task, Constraint) against
the package's own; their checks; task types registered by name for the params file; the typed
exports (mypy sees the classes); the examples that teach them."""

import ast
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import hrp_qp_control as hqc

REPO = Path(__file__).resolve().parents[1]
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class UserPose(hqc.Task):
    """A pose task written from pinocchio alone, as a user would (not from the package's task
    code): rows [p; log(R_d R^T)] of (25)-(26) on the frame's LOCAL_WORLD_ALIGNED Jacobian."""

    dim = 6

    def __init__(self, name, *, frame, **settings):
        super().__init__(name, **settings)
        self.frame = frame

    def setup(self, dyn, robot):
        self.fid = dyn.model.getFrameId(robot.frames[self.frame])

    def current_value(self, dyn):
        oMf = dyn.data.oMf[self.fid]
        v = pin.getFrameVelocity(dyn.model, dyn.data, self.fid, LWA).vector
        return hqc.Sample(pos=oMf.translation.copy(), vel=v[:3], rot=oMf.rotation.copy(), omega=v[3:])

    def fill(self, dyn, t):
        s, r = self.sample(t), self.rows
        model, data = dyn.model, dyn.data
        oMf = data.oMf[self.fid]
        r.J[:] = pin.getFrameJacobian(model, data, self.fid, LWA)
        r.drift[:] = pin.getFrameClassicalAcceleration(model, data, self.fid, LWA).vector
        r.error[:] = np.concatenate([s.pos - oMf.translation, pin.log3(s.rot @ oMf.rotation.T)])
        r.rate_d[:] = np.concatenate([s.vel, s.omega])
        r.ff[:] = np.concatenate([s.acc, s.domega])


class Circle:
    """A 3 cm circle in the y-z plane at 2 s a turn, orientation held (a reference with feed-forward)."""

    def __init__(self, start):
        self.p0, self.rot, self.w = start.pos, start.rot, np.pi

    def sample(self, t):
        w, r = self.w, 0.03
        s, c = np.sin(w * t), np.cos(w * t)
        z = np.zeros(3)
        return hqc.Sample(
            pos=self.p0 + [0.0, r * s, r * (1 - c)],
            vel=np.array([0.0, r * w * c, r * w * s]),
            acc=np.array([0.0, -r * w * w * s, r * w * w * c]),
            rot=self.rot,
            omega=z,
            domega=z,
        )


def closed_loop(desc, config, seconds, mode="passivity", setup=None):
    config.integral.mode = mode
    ctrl = hqc.WholeBodyController(desc, config, hqc.build_controller_model(desc, mass_error=0.1))
    loop = hqc.ClosedLoop(hqc.Simulator(desc, hqc.load_sim_params()), ctrl)
    loop.start()
    if setup is not None:
        setup(ctrl)
    tau, alpha_r = [], []
    step = ctrl.step

    def stepped(state, t):
        cmd = step(state, t)
        tau.append(cmd.tau.copy())
        alpha_r.append(ctrl.integral.alpha_r.copy())
        return cmd

    ctrl.step = stepped
    summary = loop.run(seconds)
    assert not summary["fell"] and summary["qp_failures"] == 0
    return ctrl, np.array(tau), np.array(alpha_r)


@pytest.mark.parametrize("mode", ["passivity", "decoupled"])
def test_a_users_copy_of_a_builtin_task_gives_the_builtins_commands(desc, mode):
    """The packaged right-hand pose task replaced by UserPose (same place in the stack, same
    settings): over a closed loop with a moving reference, the same torques and the same integral
    state alpha_r (eq. 30's s = alpha_r - alpha) to solver tolerance: a user's task takes part in
    (32)-(34) exactly as the built-in one does. Passivity: L s inside the QP (aware); decoupled: not."""
    builtin = hqc.ControllerConfig.load()
    user = hqc.ControllerConfig.load()
    tc = user.tasks["right_hand"]
    user.tasks["right_hand"] = UserPose("right_hand", frame="right_hand", weight=tc.weight, kp=tc.kp, kv=tc.kv)
    move = lambda ctrl: ctrl.set_reference("right_hand", Circle(ctrl.current_value("right_hand")))
    a, tau_a, alpha_a = closed_loop(desc, builtin, 0.5, mode, move)
    b, tau_b, alpha_b = closed_loop(desc, user, 0.5, mode, move)
    assert type(b.tasks["right_hand"]) is UserPose and b.stack.frame_tasks is not None  # the others compiled
    assert len(tau_a) == len(tau_b) == 100
    scale = np.abs(tau_a).max()
    # measured: 1e-9 N m of 88 N m, alpha_r within 3e-12 (the rows agree to rounding, the solves follow)
    assert np.abs(tau_a - tau_b).max() < 1e-7 * scale, np.abs(tau_a - tau_b).max()
    assert np.abs(alpha_a - alpha_b).max() < 1e-9
    moved = np.abs(np.diff(alpha_a, axis=0)).max()
    assert moved > 1e-3  # the integral state did change over the run (the comparison tested something)


class HandAbove(hqc.Constraint):
    """One inequality row on the right hand's height acceleration: J_z alpha_dot >= bound."""

    n_in = 1

    def __init__(self, name, bound, through_integral=True):
        super().__init__(name)
        self.bound, self.through_integral = bound, through_integral

    def setup(self, dyn, robot):
        self.fid = dyn.frame_id(robot.frames["right_hand"])

    def fill(self, dyn, t):
        self.rows.A_in[0] = dyn.jacobian(self.fid)[2]
        self.rows.l_in[0] = self.bound
        return 0


def one_tick(desc, config):
    ctrl = hqc.WholeBodyController(desc, config)
    sim = hqc.Simulator(desc, hqc.load_sim_params())
    s = sim.state()
    state = hqc.RobotState(t=s.t, q=s.q, v=s.v + np.random.default_rng(1).normal(0.0, 0.05, len(s.v)))
    ctrl.reset(state)
    ctrl.integral.alpha_r += 0.005  # an integral term that is not zero (|L s| ~ 100 N m)
    assert ctrl.step(state, 0.0).ok
    return ctrl


@pytest.mark.parametrize("through_integral", [True, False])
def test_a_users_inequality_enters_the_qp_through_the_integral_term(desc, through_integral):
    """Its row after the soles' in C, its bound shifted by J_z M^-1 L s (eq. 31) when the QP is
    aware of L s and the row is on the robot's acceleration; unshifted otherwise."""
    config = hqc.ControllerConfig.load()
    config.add_constraint(HandAbove("above", -3.0, through_integral))
    ctrl = one_tick(desc, config)
    f, dyn = ctrl.formulation, ctrl.dyn
    p = f.problem()
    row = f.n_in - 1  # the last row: after the torque limits and the soles' rows
    J_z = dyn.jacobian(ctrl.constraints["above"].fid)[2]
    np.testing.assert_array_equal(p.C[row, : ctrl.nv], J_z)
    assert not p.C[row, ctrl.nv :].any() and p.u[row] == np.inf
    Ls = ctrl.integral.Ls
    assert np.abs(Ls).max() > 1.0
    shift = J_z @ dyn.solve_mass(Ls) if through_integral else 0.0
    assert p.l[row] == pytest.approx(-3.0 - shift, abs=1e-12)
    assert through_integral == (abs(shift) > 1e-3)


class HandContact(hqc.Constraint):
    """A point contact of one's own at the right hand: 3 force variables f (world axes) acting
    through J_p^T f, 3 equality rows holding the hand still (J_p alpha_dot = -drift) while `on`
    (none when off: a count decided at run time), the force boxed to [lo, hi]."""

    n_eq, n_vars = 3, 3

    def __init__(self, name, lo, hi):
        super().__init__(name)
        self.lo, self.hi, self.on = np.asarray(lo, float), np.asarray(hi, float), True

    def setup(self, dyn, robot):
        self.fid = dyn.frame_id(robot.frames["right_hand"])

    def force_map(self, dyn):
        return dyn.jacobian(self.fid)[:3].T

    def bounds(self, lo, hi):
        lo[:], hi[:] = self.lo, self.hi

    def fill(self, dyn, t):
        if not self.on:
            return 0
        self.rows.A_eq[:] = dyn.jacobian(self.fid)[:3]
        self.rows.b_eq[:] = -dyn.drift(self.fid)[:3]
        return 3


def test_a_users_contact_adds_forces_to_the_dynamics_and_rows_decided_at_run_time(desc):
    """Its variables' columns of D are J_p^T (and enter (32), (33)), the torque law applies them
    (the unactuated rows of u stay ~0), its equality rows follow the soles' with the (31) shift,
    and their count follows `fill` tick by tick."""
    config = hqc.ControllerConfig.load()
    config.add_constraint(HandContact("hand", lo=[0.0, 0.0, -30.0], hi=[0.0, 0.0, -30.0]))  # pressed on from above
    ctrl = one_tick(desc, config)
    f, dyn, nv = ctrl.formulation, ctrl.dyn, ctrl.nv
    contact = ctrl.constraints["hand"]
    cols = f.var_cols["hand"]
    assert cols.stop == f.nx  # after the soles' rho
    J_p = dyn.jacobian(contact.fid)[:3]
    np.testing.assert_allclose(f.D[:, cols.start - nv :], J_p.T, atol=1e-12)
    p = f.problem()
    np.testing.assert_allclose(p.A[: ctrl.formulation.n_b, cols], -J_p.T[ctrl.unact_v], atol=1e-12)  # (32)
    np.testing.assert_allclose(p.C[: ctrl.nj, cols], -J_p.T[ctrl.act_v], atol=1e-12)  # (33)
    rows = p.A[-3:]
    np.testing.assert_allclose(rows[:, :nv], J_p, atol=1e-12)
    MinvLs = dyn.solve_mass(ctrl.integral.Ls)
    np.testing.assert_allclose(p.b[-3:], -dyn.drift(contact.fid)[:3] - J_p @ MinvLs, atol=1e-9)
    cmd = ctrl.step(hqc.RobotState(t=0.0, q=dyn.q.copy(), v=dyn.v.copy()), 0.005)
    assert cmd.ok
    np.testing.assert_allclose(cmd.rho[cols.start - nv :], [0.0, 0.0, -30.0], atol=1e-6)
    assert np.abs(cmd.u_unactuated).max() < 1e-3  # (32) held with the hand's force in D
    n_with = f.n_eq
    contact.on = False
    assert ctrl.step(hqc.RobotState(t=0.0, q=dyn.q.copy(), v=dyn.v.copy()), 0.01).ok
    assert f.n_eq == n_with - 3


def test_a_users_objects_get_the_params_files_checks():
    cfg = hqc.ControllerConfig.defaults()
    bad = [
        (UserPose("hand", frame="right_hand", weight=-1.0, kp=1.0, kv=1.0), r"tasks\.hand\.weight: must be >= 0"),
        (UserPose("hand", frame="right_hand", weight=1.0, kp=float("nan"), kv=1.0), r"tasks\.hand\.kp: must be finite"),
        (UserPose("hand", frame="right_hand", weight=1.0, kp=1.0, kv=1.0, mask=[1.0] * 5), r"tasks\.hand\.mask"),
    ]
    for task, message in bad:
        with pytest.raises(hqc.ConfigError, match=message):
            cfg.add_task(task)
        assert "hand" not in cfg.tasks
    cfg.add_task(UserPose("hand", frame="right_hand", weight=1.0, kp=1.0, kv=1.0))
    with pytest.raises(hqc.ConfigError, match=r"tasks\.hand: exists"):
        cfg.add_task(UserPose("hand", frame="right_hand", weight=1.0, kp=1.0, kv=1.0))
    with pytest.raises(hqc.ConfigError, match="is not a Constraint"):
        cfg.add_constraint(object())
    with pytest.raises(hqc.ConfigError, match=r"extra_constraints\.h\.n_in: must be an integer >= 0"):
        c = HandAbove("h", 0.0)
        c.n_in = -1
        cfg.add_constraint(c)
    cfg.add_constraint(HandAbove("h", 0.0))
    with pytest.raises(hqc.ConfigError, match=r"extra_constraints\.h: exists"):
        cfg.add_constraint(HandAbove("h", 0.0))
    assert cfg.remove_constraint("h").name == "h" and not cfg.extra_constraints


def test_a_users_frame_is_checked_against_the_robot_when_the_controller_is_built(desc):
    cfg = hqc.ControllerConfig.load()
    cfg.add_task(hqc.PositionTask("nose", frame="nose", weight=1.0, kp=1.0, kv=1.0))
    with pytest.raises(hqc.ConfigError, match=r"tasks\.nose\.frame: 'nose' is neither"):
        hqc.WholeBodyController(desc, cfg)


class Height(hqc.FrameTask):
    """A frame's height alone (one row), a task type of one's own registered for the params file,
    with an option of its own (`offset`, added to the reference's height)."""

    dim = 1
    options = (hqc.Param("offset", 0.0, "added to the reference's height", "m"),)

    def __init__(self, name, *, frame, offset=0.0, **settings):
        super().__init__(name, frame=frame, **settings)
        self.offset = offset

    def current_value(self, dyn):
        p = dyn.pose(self.frame_id)[1]
        return hqc.Sample(pos=p.copy(), vel=np.zeros(3), acc=np.zeros(3))

    def fill(self, dyn, t):
        s, r = self.sample(t), self.rows
        J = dyn.jacobian(self.frame_id)
        r.J[:] = J[2]
        r.drift[:] = dyn.drift(self.frame_id)[2]
        r.error[:] = s.pos[2] + self.offset - dyn.pose(self.frame_id)[1][2]
        r.rate_d[:] = s.vel[2]
        r.ff[:] = s.acc[2]


def test_a_registered_task_type_is_read_from_the_params_file(desc):
    hqc.register_task_type("height", Height)
    with pytest.raises(ValueError, match="taken"):
        hqc.register_task_type("pose", Height)
    entry = {"type": "height", "frame": "right_hand", "weight": 5.0, "kp": 10.0, "kv": 4.0, "offset": 0.02}
    cfg = hqc.ControllerConfig.from_dict({"tasks": {"lift": entry}})
    assert cfg.tasks["lift"].options == {"offset": 0.02}
    for key, value, message in [
        ("offset", "up", r"tasks\.lift\.offset: must be a number"),
        ("size", 1.0, r"tasks\.lift\.size: unknown key"),
        ("mask", [1.0, 1.0], r"tasks\.lift\.mask: needs a list of 1 numbers"),
        ("type", "heigth", r"tasks\.lift\.type: must be one of \[.*'height'\]"),
    ]:
        with pytest.raises(hqc.ConfigError, match=message):
            hqc.ControllerConfig.from_dict({"tasks": {"lift": {**entry, key: value}}})
    for sole in desc.soles:
        cfg.add_contact(sole)
    ctrl = hqc.WholeBodyController(desc, cfg)
    task = ctrl.tasks["lift"]
    assert type(task) is Height and task.offset == 0.02 and task.weight == 5.0
    sim = hqc.Simulator(desc, hqc.load_sim_params())
    s = sim.state()
    state = hqc.RobotState(t=s.t, q=s.q, v=s.v)
    ctrl.reset(state)
    assert ctrl.step(state, 0.0).task_errors["lift"] == pytest.approx(0.02, abs=1e-12)


def test_typed_exports_are_the_lazy_ones():
    """Every lazily loaded name has its TYPE_CHECKING import from the same module, and no other."""
    tree = ast.parse((REPO / "hrp_qp_control" / "__init__.py").read_text())
    block = next(n for n in tree.body if isinstance(n, ast.If) and getattr(n.test, "id", "") == "TYPE_CHECKING")
    typed = {a.asname: node.module for node in block.body for a in node.names if a.name == a.asname}
    assert typed == dict(hqc._EXPORTS)


@pytest.mark.slow
def test_mypy_sees_the_exported_classes(tmp_path):
    user = tmp_path / "user.py"
    user.write_text(
        "import hrp_qp_control as hqc\n"
        "reveal_type(hqc.WholeBodyController)\n"
        "reveal_type(hqc.Task.fill)\n"
        "hqc.WholeBodyControler\n"
    )
    out = subprocess.run(  # the package from the checkout (test_colcon_build: from an install, by py.typed)
        [sys.executable, "-m", "mypy", "--no-incremental", "--follow-imports=silent", str(user)],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=tmp_path,
        env=dict(os.environ, MYPYPATH=str(REPO)),
    )
    text = out.stdout
    assert 'Revealed type is "def (desc: hrp_qp_control.robot.description.RobotDescription' in text, text
    assert "hrp_qp_control.robot.dynamics.RobotDynamics, t: float)" in text, text
    assert 'Module has no attribute "WholeBodyControler"' in text, text
    assert 'Revealed type is "Any"' not in text


def _example(name, seconds, tmp_path):
    env = {"PATH": os.environ.get("PATH", ""), "HOME": str(tmp_path)}  # no display, no ROS environment
    done = subprocess.run(
        [sys.executable, str(REPO / "examples" / name), str(seconds)],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout.splitlines()


def _number(line, before, after):
    return float(line.split(before)[1].split(after)[0])


@pytest.mark.slow
def test_the_custom_task_example_shows_its_task_acting(tmp_path):
    on, off = _example("custom_task.py", 3.0, tmp_path)
    assert on.startswith("look-at task on : fell: False, QP failures: 0") and "task off: fell: False" in off
    rms_on, rms_off = (_number(line, "rms ", " deg") for line in (on, off))
    assert rms_on < 0.3 * rms_off  # with the task the head follows the target


@pytest.mark.slow
def test_the_custom_constraint_example_shows_its_constraint_acting(tmp_path):
    on, off = _example("custom_constraint.py", 3.0, tmp_path)
    assert "constraint on : fell: False, QP failures: 0" in on and "constraint off: fell: False" in off
    low_on, low_off = (_number(line, "lowest hand height: ", " cm") for line in (on, off))
    assert low_off < -8.0  # without it the hand goes well below the plane (-5 cm)
    assert -6.5 < low_on < -4.5  # with it the hand stays at the plane, within 1.5 cm


def test_every_public_class_and_method_has_a_docstring():
    """Every exported name, and every public method and property its classes define."""
    import inspect

    missing = []
    for name in hqc.__all__:
        if name == "__version__":
            continue
        obj = getattr(hqc, name)
        if not inspect.getdoc(obj):
            missing.append(name)
        if not inspect.isclass(obj):
            continue
        for attr, member in vars(obj).items():
            if attr.startswith("_") or not (
                inspect.isfunction(member) or isinstance(member, (property, classmethod, staticmethod))
            ):
                continue
            fn = member.fget if isinstance(member, property) else getattr(member, "__func__", member)
            if not (fn.__doc__ or "").strip():
                missing.append(f"{name}.{attr}")
    assert not missing, missing
