"""The controller as a library: the names `hrp_qp_control` exports, a configuration built in code
equal to the params file's, a controller built in code stepped against the simulator's state, and
examples/ run as a user runs them."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import hrp_qp_control as hqc

REPO = Path(__file__).resolve().parents[1]


def test_every_exported_name_resolves_and_the_import_stays_light():
    assert all(getattr(hqc, name) is not None for name in hqc.__all__)
    code = "import sys, hrp_qp_control; print(sorted({'pinocchio', 'mujoco', 'proxsuite'} & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stderr  # names load on first use
    with pytest.raises(AttributeError, match="no attribute 'Nope'"):
        _ = hqc.Nope


def test_a_config_built_in_code_equals_the_params_files():
    packaged = hqc.ControllerConfig.load()
    built = hqc.ControllerConfig.load()
    for name in list(built.tasks):
        t = built.remove_task(name)
        built.add_task(
            t.name, t.type, weight=t.weight, kp=t.kp, kv=t.kv, frame=t.frame, mask=t.mask, active=t.active, sole=t.sole
        )
    for sole in list(built.contacts.soles):
        built.remove_contact(sole)
        built.add_contact(sole)
    assert built == packaged and list(built.tasks) == list(packaged.tasks)
    empty = hqc.ControllerConfig.defaults()
    assert not empty.tasks and not empty.contacts.soles
    assert (empty.integral, empty.qp, empty.period) == (packaged.integral, packaged.qp, packaged.period)


@pytest.mark.parametrize(
    "kwargs,named",
    [
        (dict(type="pose", weight=1.0, kp=1.0, kv=1.0), "tasks.hand.frame: missing"),
        (dict(type="com", weight=1.0, kp=1.0, kv=1.0, mask=[1.0, 1.0]), "tasks.hand.mask"),
        (dict(type="com", weight=1.0, kp=1.0, kv=1.0, frame="chest"), "tasks.hand.frame: unknown key"),
        (dict(type="spline", weight=1.0, kp=1.0, kv=1.0), "tasks.hand.type"),
        (dict(type="com", weight=-1.0, kp=1.0, kv=1.0), "tasks.hand.weight"),
        (dict(type="position", weight=1.0, kp=1.0, kv=1.0, frame="chest", sole="left"), "tasks.hand.sole"),
    ],
)
def test_add_task_checks_as_the_params_file_does(kwargs, named):
    cfg = hqc.ControllerConfig.defaults()
    with pytest.raises(hqc.ConfigError, match=named.replace(".", r"\.")):
        cfg.add_task("hand", **kwargs)
    assert "hand" not in cfg.tasks


def test_names_that_exist_or_do_not():
    cfg = hqc.ControllerConfig.load()
    with pytest.raises(hqc.ConfigError, match=r"tasks\.com: exists"):
        cfg.add_task("com", "com", weight=1.0, kp=1.0, kv=1.0)
    with pytest.raises(KeyError, match="unknown task 'nope'"):
        cfg.remove_task("nope")
    with pytest.raises(KeyError, match="'middle' is not a contact"):
        cfg.remove_contact("middle")


def test_a_controller_built_in_code_steps_against_the_simulators_state(desc):
    cfg = hqc.ControllerConfig.defaults()
    for sole in desc.soles:
        cfg.add_contact(sole)
    cfg.add_task("posture", "posture", weight=10.0, kp=50.0, kv=15.0)
    cfg.add_task("com", "com", weight=1000.0, kp=50.0, kv=15.0, mask=[1.0, 1.0, 0.0])
    cfg.add_task("hand", "position", weight=100.0, kp=50.0, kv=15.0, frame="right_hand")
    ctrl = hqc.WholeBodyController(desc, cfg)
    sim = hqc.Simulator(desc, hqc.load_sim_params())
    s = sim.state()
    state = hqc.RobotState(t=s.t, q=s.q, v=s.v)

    def step(**settings):
        """One tick from the reset state (integral term and references fresh), after `settings`."""
        ctrl.reset(state)
        hand = ctrl.current_value("hand").pos
        if settings.get("move"):
            ctrl.set_reference("hand", hqc.Constant(pos=hand + [0.0, 0.0, 0.1]))
        ctrl.set_task_weight("hand", settings.get("weight", 100.0))  # setters persist: set each time
        ctrl.set_task_gains("hand", *settings.get("gains", (50.0, 15.0)))
        cmd = ctrl.step(state, 0.0)
        assert cmd.ok
        return cmd

    held = step()
    assert set(held.task_errors) == {"posture", "com", "hand"}
    moved = step(move=True)
    assert moved.task_errors["hand"] == pytest.approx(0.1, abs=1e-9)
    effect = np.abs(moved.tau - held.tau).max()
    assert effect > 10.0  # the hand's goal reached the torques
    # Without weight, or without gains, the goal does (almost) nothing: the torques differ by what
    # solves from different warm starts differ by on this flat-cost QP (about 1 Nm).
    assert np.abs(step(move=True, weight=0.0).tau - step(weight=0.0).tau).max() < 0.05 * effect
    assert np.abs(step(move=True, gains=(0.0, 0.0)).tau - held.tau).max() < 0.05 * effect


def test_the_closed_loop_keeps_references_set_between_start_and_run(desc):
    ctrl = hqc.WholeBodyController(desc, hqc.ControllerConfig.load())
    loop = hqc.ClosedLoop(hqc.Simulator(desc, hqc.load_sim_params()), ctrl)
    loop.start()
    ref = hqc.Constant(pos=ctrl.current_value("com").pos)
    ctrl.set_reference("com", ref)
    loop.run(0.01)
    assert ctrl.tasks["com"].reference is ref


@pytest.mark.slow
def test_the_example_runs_headless(tmp_path):
    env = {"PATH": os.environ.get("PATH", ""), "HOME": str(tmp_path)}  # no display, no ROS environment
    done = subprocess.run(
        [sys.executable, str(REPO / "examples" / "sway_and_circle.py"), "2.0"],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "fell: False, QP failures: 0" in done.stdout


def test_every_exported_name_and_its_public_methods_have_a_docstring():
    """The public API's reference (`make docs`) is its docstrings: none may be missing."""
    import inspect

    missing = []
    for name in hqc.__all__:
        obj = getattr(hqc, name)
        if not (inspect.isclass(obj) or inspect.isfunction(obj)):
            continue
        if not (obj.__doc__ or "").strip():
            missing.append(name)
        for attr, value in vars(obj).items() if inspect.isclass(obj) else ():
            f = value.fget if isinstance(value, property) else getattr(value, "__func__", value)
            if not attr.startswith("_") and inspect.isfunction(f) and not (f.__doc__ or "").strip():
                missing.append(f"{name}.{attr}")
    assert not missing, missing
