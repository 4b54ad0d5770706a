"""Whole-body QP torque control with integral gains (Cisneros et al., IROS 2018).

The controller as a library, without ROS (examples/ shows a whole loop):

    import hrp_qp_control as hqc

    robot = hqc.RobotDescription.load()             # the packaged robot, or your YAML
    config = hqc.ControllerConfig.load()            # the params file; or .defaults() + add_task/add_contact
    ctrl = hqc.WholeBodyController(robot, config)   # its own copy of the config
    ctrl.reset(state)                                # state: a RobotState from any source
    ctrl.set_reference("com", hqc.Constant(pos=...))
    cmd = ctrl.step(state, t)                        # cmd.tau: joint torques

The names below load on first use, so `import hrp_qp_control` stays light for the nodes and CLI.
"""

from __future__ import annotations

from importlib import import_module
from importlib.metadata import version as _version

__version__ = _version(__name__)  # package.xml's, through setup.py

# name -> module it is defined in
_EXPORTS = {
    "RobotDescription": "hrp_qp_control.robot.description",
    "ConfigError": "hrp_qp_control.robot.description",
    "ControllerConfig": "hrp_qp_control.controller.config",
    "TaskConfig": "hrp_qp_control.controller.config",
    "ContactConfig": "hrp_qp_control.controller.config",
    "WholeBodyController": "hrp_qp_control.controller.controller",
    "Command": "hrp_qp_control.controller.controller",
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


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'hrp_qp_control' has no attribute '{name}'")
    value = getattr(import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
