"""The frame tasks' rows (controller/task_stack.py FrameTasks, kernels.fill_frame_tasks) against
pinocchio's getFrameJacobian, getFrameClassicalAcceleration (LOCAL_WORLD_ALIGNED) and log3 at
random states and references: the kernel compiled, as Python (its py_func), and the numpy path
(each task's own pinocchio calls, the one without numba)."""

import numpy as np
import pinocchio as pin
import pytest

from hrp_qp_control.controller.qp import kernels
from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.controller.config import ControllerConfig
from hrp_qp_control.robot.dynamics import LWA
from hrp_qp_control.controller.reference import Constant
from hrp_qp_control.controller.tasks import OrientationTask, PoseTask, PositionTask

RTOL = 1e-12
NEAR_PI = 0.15  # log3 is ill-conditioned within this of pi: pinocchio's and the kernel's agree to 1e-9 there


def make_controller(desc, compiled: bool):
    cfg = ControllerConfig.load()
    saved, kernels.COMPILED = kernels.COMPILED, compiled
    try:
        ctrl = WholeBodyController(desc, cfg)
    finally:
        kernels.COMPILED = saved
    # a position and an orientation task beside the pose tasks: every kind of frame task
    fid = ctrl.tasks["right_hand"].frame_id
    extra = {
        "hand_position": PositionTask("hand_position", frame=fid, weight=1.0, kp=1.0, kv=1.0),
        "chest_orientation": OrientationTask(
            "chest_orientation", frame=ctrl.tasks["chest"].frame_id, weight=1.0, kp=1.0, kv=1.0
        ),
    }
    if extra.keys() & ctrl.tasks.keys():
        raise AssertionError("task names taken")
    tasks = {**ctrl.tasks, **extra}
    saved, kernels.COMPILED = kernels.COMPILED, compiled
    try:
        from hrp_qp_control.controller.task_stack import TaskStack

        stack = TaskStack(tasks, ctrl.nv, ctrl.dyn)
    finally:
        kernels.COMPILED = saved
    return ctrl, tasks, stack


def random_state(model, rng):
    q = pin.randomConfiguration(model, -1.6 * np.ones(model.nq), 1.6 * np.ones(model.nq))
    return q, rng.normal(size=model.nv) * 2.0


@pytest.mark.parametrize("path", ["compiled", "python", "numpy"])
def test_frame_task_rows_are_pinocchios(desc, path, monkeypatch):
    if path != "numpy" and not kernels.COMPILED:
        pytest.skip("kernels not compiled (numba missing or NUMBA_DISABLE_JIT)")
    if path == "python":
        monkeypatch.setattr(kernels, "fill_frame_tasks", kernels.fill_frame_tasks.py_func)
    ctrl, tasks, stack = make_controller(desc, path != "numpy")
    assert (stack.frame_tasks is not None) == (path != "numpy")
    dyn = ctrl.dyn
    model, data = dyn.model, dyn.data
    rng = np.random.default_rng(7)
    names = list(tasks)
    frame_tasks = [n for n, t in tasks.items() if isinstance(t, (PoseTask, OrientationTask, PositionTask))]
    frame_tasks = [n for n in frame_tasks if tasks[n].frame_id is not None]
    checked = near_pi = 0
    for trial in range(40):
        dyn.update(*random_state(model, rng))
        for t in tasks.values():  # references at another random state
            t.hold(dyn)
            t.active = True
        if trial % 5 == 4:  # one task off: its rows stay cleared
            tasks[frame_tasks[trial % len(frame_tasks)]].active = False
        refs = {n: tasks[n].reference.sample(0.0) for n in frame_tasks}
        dyn.update(*random_state(model, rng))
        stack.objective(dyn, 0.0)
        for n in frame_tasks:
            t = tasks[n]
            rows = slice(int(stack.starts[names.index(n)]), int(stack.starts[names.index(n)]) + t.dim)
            if not t.active:
                assert not stack.error[rows].any() and not stack.drift[rows].any()
                continue
            J = pin.getFrameJacobian(model, data, t.frame_id, LWA)
            drift = pin.getFrameClassicalAcceleration(model, data, t.frame_id, LWA).vector
            R, p = data.oMf[t.frame_id].rotation, data.oMf[t.frame_id].translation
            s = refs[n]
            e_pos = s.pos - p if s.pos is not None else None
            e_rot = pin.log3(s.rot @ R.T) if s.rot is not None else None
            if isinstance(t, PoseTask):
                half, ref_e = slice(0, 6), np.r_[e_pos, e_rot]
            elif isinstance(t, PositionTask):
                half, ref_e, e_rot = slice(0, 3), e_pos, None
            else:
                half, ref_e = slice(3, 6), e_rot
            for what, got, ref in (("J", stack.A[rows], J[half]), ("drift", stack.drift[rows], drift[half])):
                assert np.abs(got - ref).max() <= RTOL * np.abs(ref).max(), (n, what)
            got_e = stack.error[rows]
            if e_rot is not None and np.linalg.norm(e_rot) > np.pi - NEAR_PI:
                near_pi += 1
                assert np.abs(got_e - ref_e).max() <= 1e-9 * np.abs(ref_e).max(), (n, "error near pi")
            else:
                assert np.abs(got_e - ref_e).max() <= RTOL * np.abs(ref_e).max(), (n, "error")
            checked += 1
    assert checked >= 200


def test_a_non_finite_reference_stays_non_finite(desc):
    """A NaN in a desired rotation gives a NaN error (the tick's refusal sees it)."""
    ctrl, tasks, stack = make_controller(desc, kernels.COMPILED)
    dyn = ctrl.dyn
    dyn.update(pin.neutral(dyn.model), np.zeros(dyn.nv))
    for t in tasks.values():
        t.hold(dyn)
    R = np.eye(3)
    R[0, 1] = np.nan
    tasks["chest"].reference = Constant(pos=np.zeros(3), rot=R)
    stack.objective(dyn, 0.0)
    start = int(stack.starts[list(tasks).index("chest")])
    assert np.isnan(stack.error[start + 3 : start + 6]).all()
    assert np.isnan(stack.b[start + 3 : start + 6]).all()
