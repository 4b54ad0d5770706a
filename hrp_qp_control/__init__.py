"""Whole-body QP torque control with integral gains (Cisneros et al., IROS 2018).

The controller as a library, without ROS (examples/ shows whole loops; docs/library.md the
protocols):

    import hrp_qp_control as hqc

    robot = hqc.RobotDescription.load()             # the packaged robot, or your YAML
    config = hqc.ControllerConfig.load()            # the params file; or .defaults() + add_task/add_contact
    config.add_task(MyTask("gaze", ...))            # a Task of your own (hqc.Task: the protocol)
    config.add_constraint(MyLimit("hand_above"))    # a Constraint of your own (hqc.Constraint)
    ctrl = hqc.WholeBodyController(robot, config)   # its own copy of the config
    ctrl.reset(state)                                # state: a RobotState from any source
    ctrl.set_reference("com", hqc.Constant(pos=...))
    cmd = ctrl.step(state, t)                        # cmd.tau: joint torques

The names below load on first use, so `import hrp_qp_control` stays light for the nodes and CLI;
type checkers see them through the imports under TYPE_CHECKING.
"""

from __future__ import annotations

from importlib import import_module
from importlib.metadata import version as _version
from typing import TYPE_CHECKING, Any

__version__ = _version(__name__)  # package.xml's, through setup.py

# name -> module it is defined in
_EXPORTS = {
    "RobotDescription": "hrp_qp_control.robot.description",
    "ConfigError": "hrp_qp_control.robot.description",
    "ControllerConfig": "hrp_qp_control.controller.config",
    "TaskConfig": "hrp_qp_control.controller.config",
    "ContactConfig": "hrp_qp_control.controller.config",
    "LimitConfig": "hrp_qp_control.controller.config",
    "IntegralSettings": "hrp_qp_control.controller.integral",
    "QPSettings": "hrp_qp_control.controller.qp.solver",
    "Param": "hrp_qp_control.params.schema",
    "WholeBodyController": "hrp_qp_control.controller.controller",
    "Command": "hrp_qp_control.controller.controller",
    "Task": "hrp_qp_control.controller.tasks",
    "TaskRows": "hrp_qp_control.controller.tasks",
    "FrameTask": "hrp_qp_control.controller.tasks",
    "PostureTask": "hrp_qp_control.controller.tasks",
    "ComTask": "hrp_qp_control.controller.tasks",
    "PositionTask": "hrp_qp_control.controller.tasks",
    "OrientationTask": "hrp_qp_control.controller.tasks",
    "PoseTask": "hrp_qp_control.controller.tasks",
    "register_task_type": "hrp_qp_control.controller.tasks",
    "Constraint": "hrp_qp_control.controller.constraints",
    "ConstraintRows": "hrp_qp_control.controller.constraints",
    "ContactSurface": "hrp_qp_control.controller.constraints",
    "QPProblem": "hrp_qp_control.controller.qp.problem",
    "RobotDynamics": "hrp_qp_control.robot.dynamics",
    "build_controller_model": "hrp_qp_control.robot.model",
    "RobotState": "hrp_qp_control.robot.state",
    "mujoco_to_pinocchio": "hrp_qp_control.robot.state",
    "Reference": "hrp_qp_control.controller.reference",
    "Sample": "hrp_qp_control.controller.reference",
    "Constant": "hrp_qp_control.controller.reference",
    "LSPB": "hrp_qp_control.tasking.trajectory",
    "PoseLSPB": "hrp_qp_control.tasking.trajectory",
    "TaskManager": "hrp_qp_control.tasking.task_manager",
    "ComGoal": "hrp_qp_control.tasking.goals",
    "PoseGoal": "hrp_qp_control.tasking.goals",
    "PostureGoal": "hrp_qp_control.tasking.goals",
    "ClosedLoop": "hrp_qp_control.experiments.closed_loop",
    "Simulator": "sim_bridge.simulator",
    "load_sim_params": "sim_bridge.params",
}

__all__ = ["__version__", *_EXPORTS]

if TYPE_CHECKING:  # the same names, as the classes themselves (test_public_api keeps the two lists equal)
    from hrp_qp_control.controller.config import ContactConfig as ContactConfig
    from hrp_qp_control.controller.config import ControllerConfig as ControllerConfig
    from hrp_qp_control.controller.config import LimitConfig as LimitConfig
    from hrp_qp_control.controller.config import TaskConfig as TaskConfig
    from hrp_qp_control.controller.constraints import Constraint as Constraint
    from hrp_qp_control.controller.constraints import ConstraintRows as ConstraintRows
    from hrp_qp_control.controller.constraints import ContactSurface as ContactSurface
    from hrp_qp_control.controller.controller import Command as Command
    from hrp_qp_control.controller.controller import WholeBodyController as WholeBodyController
    from hrp_qp_control.controller.integral import IntegralSettings as IntegralSettings
    from hrp_qp_control.controller.qp.problem import QPProblem as QPProblem
    from hrp_qp_control.controller.qp.solver import QPSettings as QPSettings
    from hrp_qp_control.controller.reference import Constant as Constant
    from hrp_qp_control.controller.reference import Reference as Reference
    from hrp_qp_control.controller.reference import Sample as Sample
    from hrp_qp_control.controller.tasks import ComTask as ComTask
    from hrp_qp_control.controller.tasks import FrameTask as FrameTask
    from hrp_qp_control.controller.tasks import OrientationTask as OrientationTask
    from hrp_qp_control.controller.tasks import PoseTask as PoseTask
    from hrp_qp_control.controller.tasks import PositionTask as PositionTask
    from hrp_qp_control.controller.tasks import PostureTask as PostureTask
    from hrp_qp_control.controller.tasks import Task as Task
    from hrp_qp_control.controller.tasks import TaskRows as TaskRows
    from hrp_qp_control.controller.tasks import register_task_type as register_task_type
    from hrp_qp_control.experiments.closed_loop import ClosedLoop as ClosedLoop
    from hrp_qp_control.params.schema import Param as Param
    from hrp_qp_control.robot.description import ConfigError as ConfigError
    from hrp_qp_control.robot.description import RobotDescription as RobotDescription
    from hrp_qp_control.robot.dynamics import RobotDynamics as RobotDynamics
    from hrp_qp_control.robot.model import build_controller_model as build_controller_model
    from hrp_qp_control.robot.state import RobotState as RobotState
    from hrp_qp_control.robot.state import mujoco_to_pinocchio as mujoco_to_pinocchio
    from hrp_qp_control.tasking.goals import ComGoal as ComGoal
    from hrp_qp_control.tasking.goals import PoseGoal as PoseGoal
    from hrp_qp_control.tasking.goals import PostureGoal as PostureGoal
    from hrp_qp_control.tasking.task_manager import TaskManager as TaskManager
    from hrp_qp_control.tasking.trajectory import LSPB as LSPB
    from hrp_qp_control.tasking.trajectory import PoseLSPB as PoseLSPB
    from sim_bridge.params import load_sim_params as load_sim_params
    from sim_bridge.simulator import Simulator as Simulator


if not TYPE_CHECKING:  # hidden from checkers: a module __getattr__ would make every name valid to them

    def __getattr__(name: str) -> Any:
        module = _EXPORTS.get(name)
        if module is None:
            raise AttributeError(f"module 'hrp_qp_control' has no attribute '{name}'")
        value = getattr(import_module(module), name)
        globals()[name] = value
        return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
