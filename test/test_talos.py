"""PAL TALOS (the second packaged robot): it stands in the three integral modes and completes the
paper's bowing and lifting feet in passivity mode, in process and through the three nodes; nodes
on different robots stop with one line."""

import signal
import subprocess
import sys

import pytest
import yaml

from hrp_qp_control.ros.launch_support import child_env

from launch_fixtures import Bringup
from test_integration_launch import HRPQP

MAIN = [sys.executable, "-c", "import sys; from hrp_qp_control.cli import main; sys.exit(main())"]


def _simulate(*args):
    p = subprocess.run(
        MAIN + ["simulate", *args, "--robot", "talos", "--no-progress", "--json", "-"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    return p.returncode, yaml.safe_load(p.stdout), p.stderr


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["none", "decoupled", "passivity"])
def test_talos_stands_in_every_mode(mode):
    code, s, err = _simulate("stand", "--mode", mode, "--duration", "3")
    assert code == 0 and s["completed"] and not s["fell"], err
    assert s["torque_limit_violations"] == 0 and s["qp_failures"] <= s["ticks"] // 100  # rare held ticks at most
    assert (
        s["robot"]["name"] == "talos"
        and s["robot"]["joints"] == 30
        and s["robot"]["mass_kg"] == pytest.approx(94.0, abs=0.1)
    )


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["bowing", "lifting_feet"])
def test_talos_completes_the_paper_scenarios_in_passivity_mode(scenario):
    code, s, err = _simulate(scenario, "--mode", "passivity")
    assert code == 0 and s["completed"] and s["scenario_phase"] == "completed", err
    assert not s["fell"] and s["torque_limit_violations"] == 0 and s["qp_failures"] <= s["ticks"] // 100
    if scenario == "bowing":
        assert s["chest_pitch_max_deg"] > 30
    else:
        assert s["left_foot_rise_m"] > 0.04 and s["left_foot_lifted_s"] > 3


@pytest.mark.integration
@pytest.mark.parametrize("scenario,duration", [("bowing", "11.5"), ("lifting_feet", "25")])
def test_talos_completes_the_scenarios_through_the_three_nodes(scenario, duration):
    b = Bringup(
        {"launch": HRPQP + ["launch", "--robot", "talos", "--scenario", scenario, "--duration", duration]}
    ).start()
    codes = b.run_to_end("launch", 600.0)
    out = b.log_lines("launch")
    assert codes == {"launch": 0}, b.log_text()
    assert "[launch] exit codes: sim_bridge 0, controller 0, task_manager 0" in out
    for node in ("sim_bridge", "controller", "task_manager"):  # every ready line names the robot
        assert any(l.startswith(f"[{node}]") and "robot talos (30 joints, 94.0 kg" in l for l in out), node
    assert any("stopped: phase 'completed'" in l for l in out) and any("fell False" in l for l in out)


@pytest.mark.integration
def test_simulator_and_controller_on_different_robots_stop_with_one_line():
    env = child_env()
    common = ["--ros-args", "-p", "use_sim_time:=true", "-p", "mode:=lockstep"]
    sim = subprocess.Popen(
        [sys.executable, "-m", "sim_bridge.bridge_node", *common, "-p", "wait_for_subscribers:=1"],
        env=env,
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    try:
        ctrl = subprocess.run(
            [sys.executable, "-m", "hrp_qp_control.nodes.controller_node", *common, "-p", "robot:=talos"],
            env=env,
            text=True,
            capture_output=True,
            timeout=120,
        )
    finally:
        sim.send_signal(signal.SIGINT)
        sim.communicate(timeout=60)
    fatal = [l for l in (ctrl.stdout + ctrl.stderr).splitlines() if "[FATAL]" in l]
    assert ctrl.returncode == 2, ctrl.stdout + ctrl.stderr
    assert len(fatal) == 1 and "the simulator's joints are not those of robot talos" in fatal[0], fatal
    assert "unknown joint(s) 'RCY'" in fatal[0]


@pytest.mark.slow
def test_reproduce_on_talos_names_talos_in_every_output(tmp_path):
    p = subprocess.run(
        MAIN + ["reproduce", "--quick", "--duration", "0.5", "--robot", "talos", "--jobs", "1", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr
    summary = yaml.safe_load((tmp_path / "summary.json").read_text())
    assert summary["settings"]["robot"]["name"] == "talos"
    assert {r["robot"]["name"] for r in summary["runs"]} == {"talos"}
    report = (tmp_path / "report.md").read_text()
    assert "Robot: talos (" in report and "30 joints, 94.003 kg" in report
    assert "104.835" not in report and "HRP-5P-like MJCF" not in report
