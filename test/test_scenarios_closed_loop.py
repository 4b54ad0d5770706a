"""The paper's scenarios in the in-process closed loop (simulator + controller + task manager)."""

import json

import numpy as np
import pytest

from hrp_qp_control.cli import main as hrpqp
from hrp_qp_control.experiments.closed_loop import ClosedLoop
from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.controller.config import ControllerConfig
from hrp_qp_control.robot.model import build_controller_model
from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.experiments.scenario_runner import ScenarioHook
from sim_bridge.params import SimParams
from sim_bridge.simulator import Simulator


def closed_loop(mode):
    cfg = ControllerConfig.load("controller.yaml")
    cfg.integral.mode = mode
    desc = RobotDescription.load(cfg.robot)
    ctrl = WholeBodyController(desc, cfg, build_controller_model(desc, 0.10, 0))
    return ClosedLoop(Simulator(desc, SimParams(robot=cfg.robot)), ctrl)


@pytest.mark.slow
def test_lifting_feet_in_passivity_mode_lifts_the_left_foot_and_completes():
    loop = closed_loop("passivity")
    hook = ScenarioHook(loop, "lifting_feet")
    summary = hook.finish(loop.run(hook.duration, hook=hook))
    assert not summary["fell"]
    assert summary["completed"], summary["scenario_phase"]
    assert summary["rejections"] == 0
    lift = next(p for p in hook.run.scenario.phases if p.name == "lift_left")
    commanded = lift.targets[0].offset[2]
    assert summary["left_foot_rise_m"] == pytest.approx(commanded, abs=0.005)
    # while the left sole is off the ground, the right one carries the robot
    log = loop.log
    left_off = np.array(["left" not in c for c in hook._contacts[: log.n]])
    right = log.sole_names.index("right")
    assert left_off.sum() * 0.005 > 2.0
    assert np.all(log.wrench_measured[left_off, right, 2] > 0.0)
    assert np.mean(log.wrench_measured[left_off, right, 2]) > 0.9 * 9.81 * 100


def test_simulate_cli_runs_a_scenario_and_reports_it(tmp_path, capsys):
    out = tmp_path / "bowing.json"
    rc = hrpqp(["simulate", "bowing", "--gains", "b", "--duration", "0.3", "--no-progress", "--json", str(out)])
    assert rc == 1  # stopped before the phases ran to their end: not completed
    summary = json.loads(out.read_text())
    assert summary["scenario"] == "bowing" and summary["gain_set"] == "b"
    assert not summary["completed"] and summary["loop_completed"] and not summary["fell"]
    assert summary["phases"][0]["name"] == "half_sitting"
    assert "chest_pitch_final_error_deg" in summary and "chest_pitch_max_deg" in summary
    assert hrpqp(["simulate", "lifting_feet", "--gains", "a", "--no-progress"]) == 2
    assert "gain set 'a'" in capsys.readouterr().err
