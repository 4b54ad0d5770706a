"""What a user gets wrong before anything runs is one line on stderr and exit code 2, never a traceback:
a ROS backend that cannot load (every node, the hrpqp commands that use ROS), a Dask scheduler that does
not answer, a gain set for a scenario that has none."""

import os
import socket
import subprocess
import sys

import pytest

from hrp_qp_control.cli import main as hrpqp
from hrp_qp_control.cli.sweep import CONNECT_TIMEOUT
from hrp_qp_control.ros.launch_support import MODULES, child_env

from helper_nodes import HRPQP

pytestmark = pytest.mark.integration

NO_RCLPY = "HRP_ROS_BACKEND=rclpy but rclpy cannot be imported (hidden by the test)"


@pytest.fixture
def without_rclpy(tmp_path):
    """The environment of a machine without rclpy, whether or not this one has it, forcing the rclpy backend."""
    (tmp_path / "rclpy.py").write_text("raise ImportError('hidden by the test')\n")
    path = os.pathsep.join(p for p in (str(tmp_path), os.environ.get("PYTHONPATH")) if p)
    return child_env(PYTHONPATH=path, HRP_ROS_BACKEND="rclpy")


def run_all(commands: dict, env) -> dict:
    """name -> (exit code, stdout, stderr) of the commands, run at the same time."""
    procs = {
        name: subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for name, argv in commands.items()
    }
    outputs = {name: p.communicate(timeout=60) for name, p in procs.items()}
    return {name: (procs[name].returncode, *outputs[name]) for name in procs}


def test_every_node_without_its_backend(without_rclpy):
    done = run_all({name: [sys.executable, "-m", module] for name, module in MODULES.items()}, without_rclpy)
    for name, (code, out, err) in done.items():
        assert (code, out) == (2, ""), (name, err)
        assert err.startswith(f"[FATAL] [{name}]: configuration: {NO_RCLPY}: ") and err.count("\n") == 1, err


def test_a_backend_name_that_does_not_exist(without_rclpy):
    done = run_all(
        {"controller": [sys.executable, "-m", MODULES["controller"]]}, dict(without_rclpy, HRP_ROS_BACKEND="zenoh")
    )
    assert done["controller"] == (
        2,
        "",
        "[FATAL] [controller]: configuration: HRP_ROS_BACKEND must be 'rclpy' or 'dds', not 'zenoh'\n",
    )


def test_hrpqp_commands_without_their_backend(without_rclpy):
    done = run_all(
        {
            "goal": HRPQP + ["goal", "com", "0", "0", "0.8"],
            "topic": HRPQP + ["topic", "echo", "/clock", "--type", "rosgraph_msgs/Clock"],
        },
        without_rclpy,
    )
    for command, (code, out, err) in done.items():
        assert (code, out) == (2, ""), (command, err)
        assert err.startswith(f"hrpqp {command}: {NO_RCLPY}: ") and err.count("\n") == 1, err


def test_sweep_on_a_scheduler_that_does_not_answer():
    pytest.importorskip("dask.distributed")
    with socket.socket() as bound:  # bound, never listening: every connection is refused
        bound.bind(("127.0.0.1", 0))
        address = f"tcp://127.0.0.1:{bound.getsockname()[1]}"
        out = subprocess.run(
            HRPQP + ["sweep", "--scheduler", address, "--seeds", "1"], capture_output=True, text=True, timeout=60
        )
    assert (out.returncode, out.stdout) == (2, "")
    assert out.stderr == (
        f"hrpqp sweep: cannot connect to the Dask scheduler {address}: Timed out trying to "
        f"connect to {address} after {CONNECT_TIMEOUT} s\n"
    )


def test_a_gain_set_for_a_scenario_without_gain_sets(capsys):
    assert hrpqp(["simulate", "lifting_feet", "--gains", "b", "--no-progress"]) == 2
    assert capsys.readouterr().err == (
        "hrpqp simulate: scenario lifting_feet has no gain sets: run it without one (gain set 'b' asked for)\n"
    )
