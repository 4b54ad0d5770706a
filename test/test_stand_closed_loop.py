"""Closed loop under the paper's full disturbance model (simulated torque scale 0.9 and Table I
friction, controller model with +-10% link masses): the robot stands 10 s in every mode, within
the torque limits, and the integral term removes the steady-state error inverse dynamics leaves."""

import pytest

from hrp_qp_control.experiments.closed_loop import ClosedLoop
from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.controller.config import ControllerConfig
from hrp_qp_control.robot.model import build_controller_model
from hrp_qp_control.robot.description import RobotDescription
from sim_bridge.params import SimParams
from sim_bridge.simulator import Simulator

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def runs():
    desc = RobotDescription.load()
    params = SimParams()
    assert params.actuator.enable_torque_scale and params.actuator.torque_scale == pytest.approx(0.9)
    assert params.actuator.friction.breakaway_torque == pytest.approx(0.05)
    out = {}
    for mode in ("none", "decoupled", "passivity"):
        cfg = ControllerConfig.load()
        cfg.integral.mode = mode
        ctrl = WholeBodyController(desc, cfg, build_controller_model(desc, mass_error=0.10, seed=0))
        loop = ClosedLoop(Simulator(desc, params), ctrl)
        summary = loop.run(10.0)
        out[mode] = (summary, loop.log)
    return out


@pytest.mark.parametrize("mode", ["none", "decoupled", "passivity"])
def test_stands_ten_seconds_within_torque_limits(runs, mode):
    summary, log = runs[mode]
    assert summary["completed"] and not summary["fell"]
    assert summary["duration_s"] == pytest.approx(10.0)
    assert summary["torque_limit_violations"] == 0
    assert summary["qp_failures"] == 0
    assert abs(log.q[-1, 2] - log.q[0, 2]) < 0.01  # base height held
    assert abs(log.com[-1, :2] - log.com[0, :2]).max() < 0.005


def test_integral_term_removes_the_steady_state_error(runs):
    none = runs["none"][0]["final_task_errors"]
    passivity = runs["passivity"][0]["final_task_errors"]
    for task in ("posture", "com", "chest"):
        assert passivity[task] < 0.2 * none[task]
