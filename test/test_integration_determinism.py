"""Lockstep determinism through the nodes: two runs of the same bring-up (lifting_feet's first
phases: hold, then hands up, so gains and references travel over DDS) give bit-identical joint
commands and floating-base trajectories, tick by tick; on each backend (rclpy when it imports)."""

import importlib.util

import numpy as np
import pytest

from hrp_qp_control.cli.launch import node_commands

from launch_fixtures import Bringup

pytestmark = pytest.mark.integration
SIM_TIME = 2.0  # s: hands_up starts at 1.0 s (+ 0.2 s reference lead)
PERIOD_NS = 5_000_000


def _run(backend: str):
    commands = node_commands(scenario="lifting_feet", extra={"sim_bridge": ["-p", f"max_sim_time:={SIM_TIME}"]})
    b = Bringup(
        {name: ["env", f"HRP_ROS_BACKEND={backend}", *argv] for name, argv in commands.items()}, commands_topic=True
    ).start()
    codes = b.run_to_end("sim_bridge", 120.0)  # the simulator stops by itself at SIM_TIME (exit 0)
    assert codes == {"task_manager": 0, "controller": 0, "sim_bridge": 0}, b.log_text()
    summary = [l for l in b.log_lines("controller") if "stopped after" in l][-1]
    assert "late references 0" in summary, summary
    return b.seen


@pytest.mark.parametrize(
    "backend",
    [
        "dds",
        pytest.param(
            "rclpy",
            marks=pytest.mark.skipif(importlib.util.find_spec("rclpy") is None, reason="rclpy does not import"),
        ),
    ],
)
def test_two_lockstep_runs_are_identical(backend):
    first, second = _run(backend), _run(backend)
    window = [k * PERIOD_NS for k in range(int(0.5e9 / PERIOD_NS), int(SIM_TIME * 1e9 / PERIOD_NS))]
    for seen in (first, second):
        missing = [s for s in window if s not in seen.commands or s not in seen.odom]
        assert not missing, f"{len(missing)} ticks not recorded"
    for s in window:
        np.testing.assert_array_equal(first.commands[s], second.commands[s], err_msg=f"t = {s / 1e9} s")
        np.testing.assert_array_equal(first.odom[s][0], second.odom[s][0])
        np.testing.assert_array_equal(first.odom[s][1], second.odom[s][1])
    # the hands moved (a reference was applied): commands differ between the hold and the move
    assert not np.array_equal(first.commands[window[0]], first.commands[window[-1]])
