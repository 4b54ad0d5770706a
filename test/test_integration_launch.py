"""`hrpqp launch` (no scenario) over DDS: the three nodes hold half-sitting with the goal topics
live, goals sent by `hrpqp goal` from other processes are obeyed (CoM) or accepted (pose) or
rejected (unknown scenario), and SIGINT to the launcher stops everything with exit code 0."""

import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from launch_fixtures import Bringup

pytestmark = pytest.mark.integration
# the installed console script, as a user runs it
HRPQP = [
    str(Path(sys.executable).with_name("hrpqp"))
    if Path(sys.executable).with_name("hrpqp").exists()
    else shutil.which("hrpqp")
]


def test_hrpqp_launch_obeys_hrpqp_goal_and_exits_0_on_sigint():
    b = Bringup({"launch": HRPQP + ["launch"]}).start()
    try:
        b.wait_sim_time(1.0, 90.0)
        assert b.wait_status(lambda s: s.get("phase") == "idle", 120.0, "task manager idle")
        com0 = b.com_at_latest()
        goal = com0 + np.array([0.03, -0.03, 0.0])
        t_sent = b.seen.latest_time()
        sent = subprocess.run(
            HRPQP + ["goal", "com", *map(str, goal), "--duration", "1.5"],
            env=b.env,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert sent.returncode == 0, sent.stderr
        assert "/task_manager/com/trajectory" in sent.stdout
        b.wait_status(lambda s: s.get("accepted_goals") == "1", 120.0, "the goal accepted")

        def reached():
            late = [s for s in b.seen.com if s * 1e-9 >= t_sent + 1.7]
            return late and np.linalg.norm(b.seen.com[max(late)][:2] - goal[:2]) < 0.01

        b.wait_until(reached, 60.0, "the CoM at the goal")
        # a pose goal keeping the hand's current orientation (read from the state), a bad scenario name
        for argv, code, status in (
            (["pose", "left_hand", "0.35", "0.35", "1.0"], 0, lambda s: s.get("accepted_goals") == "2"),
            (["scenario", "no_such_scenario"], 1, lambda s: s.get("rejections") == "1"),
        ):
            sent = subprocess.run(HRPQP + ["goal", *argv], env=b.env, capture_output=True, text=True, timeout=60)
            assert sent.returncode == code, sent.stderr
            b.wait_status(status, 120.0, f"hrpqp goal {' '.join(argv)} handled")
        assert "no_such_scenario" in b.last_status()["last_rejection"]
        launcher = b.procs["launch"]
        launcher.send_signal(signal.SIGINT)
        assert launcher.wait(timeout=60) == 0, b.log_text()
    finally:
        codes = b.stop()
    assert codes == {"launch": 0}
    out = b.log_lines("launch")
    assert "[launch] exit codes: sim_bridge 0, controller 0, task_manager 0" in out
    assert not any("leaked" in line for line in out)  # nanobind's report of objects never finalised at exit
    # the launcher streams each node's log with its name as prefix
    assert any(line.startswith("[controller] ") for line in out) and any(
        line.startswith("[sim_bridge] ") for line in out
    )


def test_hrpqp_launch_exits_nonzero_and_stops_all_when_a_node_fails(tmp_path):
    from hrp_qp_control.runtime.resources import share_dir
    from hrp_qp_control.ros.launch_support import child_env

    share = tmp_path / "share"
    shutil.copytree(share_dir() / "config", share / "config")
    shutil.copytree(share_dir() / "models", share / "models")
    cfg = share / "config" / "controller.yaml"
    cfg.write_text(cfg.read_text().replace("regularization: 1.0e-6", "regularization: -1.0", 1))
    # run elsewhere than the checkout: relative config paths resolve against the working directory first
    out = subprocess.run(
        HRPQP + ["launch"],
        env=child_env(HRP_QP_SHARE=str(share)),
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 1
    assert (
        "qp.regularization" in out.stdout
        and "[launch] exit codes: sim_bridge 0, controller 2, task_manager 0" in out.stdout
    )
