"""Each task alone drives its error to zero on a fixed-base arm (exact model, ideal actuators);
masks remove exactly the masked dofs."""

import numpy as np
import pinocchio as pin
import pytest

from fixed_base_robot import FixedBaseRobot, arm_config
from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.controller.config import TaskConfig
from hrp_qp_control.controller.reference import Constant


@pytest.fixture(scope="module")
def arm(tmp_path_factory):
    return FixedBaseRobot(tmp_path_factory.mktemp("arm"))


def controller_with(arm, task: TaskConfig, mode="passivity"):
    cfg = arm_config(tasks=(), mode=mode)
    cfg.tasks = {task.name: task}
    return WholeBodyController(arm.desc, cfg)


def target_from_other_configuration(arm, ctrl, task_name, dq):
    """A reachable target: the task's value at another arm configuration."""
    q0 = arm.state().q
    arm.set_state(q0 + dq, np.zeros(arm.desc.nj))
    ctrl.reset(arm.state())
    target = ctrl.current_value(task_name)
    arm.set_state(q0, np.zeros(arm.desc.nj))
    ctrl.reset(arm.state())
    return Constant(pos=target.pos, rot=target.rot)


def run(arm, ctrl, seconds):
    for _ in range(int(seconds / ctrl.period)):
        state = arm.state()
        cmd = ctrl.step(state, state.t)
        assert cmd.ok and cmd.clipped == 0
        arm.apply(cmd.tau)
    return cmd


TASKS = [
    TaskConfig("posture", "posture", weight=10.0, kp=50.0, kv=15.0),
    TaskConfig("hand_position", "position", weight=100.0, kp=50.0, kv=15.0, frame="right_hand"),
    TaskConfig("hand_orientation", "orientation", weight=100.0, kp=50.0, kv=15.0, frame="right_hand"),
    TaskConfig("hand_pose", "pose", weight=100.0, kp=50.0, kv=15.0, frame="R_hand"),
    TaskConfig("com", "com", weight=1000.0, kp=50.0, kv=15.0),
]


@pytest.mark.parametrize("task", TASKS, ids=lambda t: t.name)
@pytest.mark.parametrize("mode", ["none", "passivity"])
def test_task_alone_converges(arm, task, mode):
    arm.set_state(arm.halfsit, np.zeros(arm.desc.nj))
    ctrl = controller_with(arm, task, mode)
    dq = np.linspace(0.25, -0.25, arm.desc.nj)
    ctrl.set_reference(task.name, target_from_other_configuration(arm, ctrl, task.name, dq))
    first = ctrl.step(arm.state(), 0.0).task_errors[task.name]
    assert first > (0.005 if task.type == "com" else 0.05)
    cmd = run(arm, ctrl, 2.0)
    assert cmd.task_errors[task.name] < 1e-3 * first


def test_pose_mask_on_orientation_equals_position_task(arm):
    """Zero mask entries remove exactly those rows: pose with mask [1 1 1 0 0 0] is a position task."""
    arm.random_state(np.random.default_rng(3))
    goal = Constant(pos=np.array([0.3, -0.4, 1.0]), rot=pin.utils.rotate("x", 0.5))
    pose = controller_with(
        arm, TaskConfig("t", "pose", 100.0, 50.0, 15.0, frame="right_hand", mask=[1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    )
    position = controller_with(arm, TaskConfig("t", "position", 100.0, 50.0, 15.0, frame="right_hand"))
    commands = []
    for ctrl in (pose, position):
        ctrl.reset(arm.state())
        ctrl.set_reference("t", goal)
        commands.append(ctrl.step(arm.state(), 0.0))
    np.testing.assert_allclose(commands[0].alpha_dot_r, commands[1].alpha_dot_r, atol=1e-6)
    assert np.abs(commands[0].alpha_dot_r).max() > 1.0


def test_masked_dof_is_left_alone_in_closed_loop(arm):
    arm.set_state(arm.halfsit, np.zeros(arm.desc.nj))
    task = TaskConfig("hand", "position", 100.0, 50.0, 15.0, frame="right_hand", mask=[1.0, 0.0, 1.0])
    ctrl = controller_with(arm, task)
    ctrl.reset(arm.state())
    p0 = ctrl.current_value("hand").pos
    goal = p0 + np.array([0.05, 0.08, -0.05])
    ctrl.set_reference("hand", Constant(pos=goal))
    run(arm, ctrl, 2.0)
    e = goal - ctrl.current_value("hand").pos
    assert abs(e[0]) < 1e-4 and abs(e[2]) < 1e-4  # tracked
    assert abs(e[1]) > 0.04  # masked: the 8 cm y error is not driven away
    assert ctrl.tasks["hand"].error_norm == pytest.approx(np.hypot(e[0], e[2]), abs=1e-4)
