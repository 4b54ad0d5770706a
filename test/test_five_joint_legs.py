"""Humanoids whose legs have five joints: the soles' rows (34) are dependent in double support (one
combination of the two soles' motions out of the legs' reach) and the QP keeps an independent subset
(controller/qp/contact_rank.py). Unitree H1 (config/robots/h1.yaml, no ankle roll) stands from its
straight-legged start and from bent knees with no QP failure, in process and through the three
nodes; its CoM cannot leave the middle of its feet in double support (see test_h1_...), so the
lifting-feet scenario is completed by the small humanoid with its hip yaw welded (legs of hip roll,
hip pitch, knee, ankle pitch and roll), in process and through the nodes. And a run whose ticks
failed the QP beyond closed_loop.FAILED_TICK_SHARE is reported as failed, never completed."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from hrp_qp_control.controller.config import ControllerConfig
from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.controller.qp import kernels
from hrp_qp_control.experiments.closed_loop import FAILED_TICK_SHARE, ClosedLoop, failed_ticks_note
from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.robot.model import build_controller_model
from sim_bridge.params import SimParams
from sim_bridge.simulator import Simulator

from launch_fixtures import Bringup
from small_humanoid import write_small_humanoid
from test_integration_launch import HRPQP

MAIN = [sys.executable, "-c", "import sys; from hrp_qp_control.cli import main; sys.exit(main())"]


def _simulate(*args, cwd):
    p = subprocess.run(
        MAIN + ["simulate", *args, "--no-progress", "--json", "-"], capture_output=True, text=True, timeout=900, cwd=cwd
    )
    return p.returncode, yaml.safe_load(p.stdout), p.stderr.strip().splitlines()


H1_FILES = {"straight": "h1", "bent_knees": str(Path(__file__).parent / "robots" / "h1_bent_knees.yaml")}


@pytest.fixture
def five_joint_little(tmp_path):
    return write_small_humanoid(tmp_path, without=("hip_yaw",))


@pytest.mark.slow
@pytest.mark.parametrize("posture", ["straight", "bent_knees"])
def test_h1_stands_5_s_with_no_qp_failure(tmp_path, posture):
    """From the MJCF's straight legs, and from bent knees (test/robots/h1_bent_knees.yaml: hip pitch
    -0.4, knee 0.8, ankle -0.4 rad): no QP failure; the note names the dependent combination."""
    code, s, err = _simulate("stand", "--robot", H1_FILES[posture], "--duration", "5", cwd=tmp_path)
    assert code == 0 and s["completed"] and not s["fell"], err
    assert s["qp_failures"] == 0 and s["ticks"] == 1000 and s["torque_limit_violations"] == 0
    assert s["robot"]["joints"] == 19 and s["robot"]["mass_kg"] == pytest.approx(51.4, abs=0.1)
    notes = [line for line in err if line.startswith("hrpqp simulate: note: robot h1")]
    assert len(notes) == 1 and "left roll" in notes[0] and "right y" in notes[0], err


@pytest.mark.slow
def test_h1_lifts_no_foot_its_com_stays_between_its_feet_but_no_qp_fails(tmp_path):
    """H1's feet are flat and its legs have no ankle roll: in double support its pelvis cannot move
    sideways (each leg's pitch axes lie along its foot; both hips' lateral positions are held), so
    the CoM cannot come over a sole and the scenario's own rule (no release before the CoM is over
    the other sole) stops it. What is tested: the QP holds through it, the robot stands."""
    code, s, err = _simulate("lifting_feet", "--robot", "h1", cwd=tmp_path)
    assert code == 1 and not s["completed"] and not s["fell"], err
    assert s["qp_failures"] == 0 and s["ticks"] == 4800
    assert (
        s["scenario_phase"].startswith("aborted: lift_left")
        and "did not come over the right sole" in s["scenario_phase"]
    )
    assert abs(s["com_final"][1]) < 0.05  # the right sole's centre is 0.203 m to the side


@pytest.mark.slow
def test_five_joint_small_humanoid_stands_and_lifts_its_feet(five_joint_little, tmp_path):
    for scenario in ("stand", "lifting_feet"):
        code, s, err = _simulate(
            scenario,
            "--robot",
            str(five_joint_little),
            *(["--duration", "3"] if scenario == "stand" else []),
            cwd=tmp_path,
        )
        assert code == 0 and s["completed"] and not s["fell"], err
        assert s["robot"]["joints"] == 18 and s["torque_limit_violations"] == 0
        # a hard tick may exhaust the QP's iteration caps (a cold solve of the same QP succeeds): rare
        assert s["qp_failures"] <= s["ticks"] // 100 and s["qp_failed_share"] <= FAILED_TICK_SHARE
        notes = [line for line in err if "note: robot little" in line]
        assert len(notes) == 1 and "left yaw" in notes[0] and "right yaw" in notes[0], err
    assert s["scenario_phase"] == "completed" and s["left_foot_rise_m"] > 0.04


@pytest.mark.integration
@pytest.mark.parametrize("posture", ["straight", "bent_knees"])
def test_h1_stands_through_the_three_nodes(posture):
    b = Bringup({"launch": HRPQP + ["launch", "--robot", H1_FILES[posture], "--duration", "5"]}).start()
    codes = b.run_to_end("launch", 600.0)
    out = b.log_lines("launch")
    assert codes == {"launch": 0}, b.log_text()
    assert "[launch] exit codes: sim_bridge 0, controller 0, task_manager 0" in out
    stop = [line for line in out if line.startswith("[controller]") and "stopped after" in line]
    assert len(stop) == 1 and "stopped after 1000 steps" in stop[0] and "QP failures 0," in stop[0], out
    assert "fell False" in stop[0]
    assert any(line.startswith("[controller]") and "note: robot h1: 1 of the soles' 12" in line for line in out)


@pytest.mark.integration
def test_five_joint_small_humanoid_lifts_its_feet_through_the_three_nodes(five_joint_little):
    b = Bringup(
        {
            "launch": HRPQP
            + ["launch", "--robot", str(five_joint_little), "--scenario", "lifting_feet", "--duration", "25"]
        }
    ).start()
    codes = b.run_to_end("launch", 900.0)
    out = b.log_lines("launch")
    assert codes == {"launch": 0}, b.log_text()
    assert any("stopped: phase 'completed'" in line for line in out), b.log_text()
    stop = next(line for line in out if line.startswith("[controller]") and "stopped after" in line)
    steps = int(stop.split("stopped after ")[1].split()[0])
    failures = int(stop.split("QP failures ")[1].split(",")[0])
    assert failures <= steps // 100 and "fell False" in stop, stop


def _h1_loop(failure_hold_ticks: int = 0):
    desc = RobotDescription.load("h1")
    cfg = ControllerConfig.load()
    cfg.failure_hold_ticks = failure_hold_ticks
    ctrl = WholeBodyController(desc, cfg, build_controller_model(desc, 0.10, 0))
    return ClosedLoop(Simulator(desc, SimParams(robot="h1")), ctrl)


@pytest.mark.slow
@pytest.mark.parametrize("hold", [0, 1000], ids=["safe_command", "held_solution"])
def test_a_run_with_999_of_1000_failed_ticks_is_failed(monkeypatch, hold):
    """H1 standing with every sole row kept (the QP as it was before the cut: infeasible from the
    second tick): its failed ticks, answered by the safe command or by the held last solution, make
    a failed run that says so, even though the robot is still up."""
    if not kernels.COMPILED:
        pytest.skip("the QP before the cut is replayed through the compiled kernels' path")
    monkeypatch.setattr(kernels, "independent_rows", lambda A, b, r0, r1, nv, tol, removed: r1 - r0)
    loop = _h1_loop(hold)
    s = loop.run(5.0)
    assert s["ticks"] == 1000 and not s["fell"]
    assert s["qp_failures"] >= 990 and s["qp_failed_share"] == s["qp_failures"] / 1000
    assert not s["completed"] and not s["every_qp_failed"]  # one tick solved: not every one
    assert loop.ctrl.held_ticks == (s["qp_failures"] if hold else 0)
    note = failed_ticks_note(s)
    assert note == (
        f"FAILED: {s['qp_failures']} of 1000 ticks ({s['qp_failures'] / 10:.1f} %) failed the QP or held its last "
        "solution (more than 1 %)"
    )


def test_the_failed_tick_share_decides_completed(desc):
    """Up to FAILED_TICK_SHARE (1 %) of failed ticks a run completes; beyond, it does not."""
    ctrl = WholeBodyController(desc, ControllerConfig.load(), build_controller_model(desc))
    loop = ClosedLoop(Simulator(desc, SimParams()), ctrl)
    s = loop.run(1.0)
    assert s["ticks"] == 200 and s["completed"] and s["qp_failures"] == 0 and failed_ticks_note(s) is None
    for failed, completed in ((2, True), (3, False)):
        loop.log.ok[:] = True
        loop.log.ok[np.arange(failed) * 50] = False
        s = loop.summary(0, False, 200)
        assert s["completed"] is completed and s["qp_failed_share"] == failed / 200
        assert (failed_ticks_note(s) is None) is completed
