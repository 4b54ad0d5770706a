"""`hrpqp goal` reports the task manager's verdict: against a task_manager process, against one whose
status never counts the goal, and with no task manager at all.

This file is also the program of the second: `python test_cli_goal.py uncounting_task_manager`.
"""

import subprocess
import sys
from pathlib import Path

import pytest

from hrp_qp_control.cli.launch import node_commands
from hrp_qp_control.ros.launch_support import child_env

from helper_nodes import HRPQP, helper_process, serve
from launch_fixtures import Bringup

pytestmark = pytest.mark.integration
HERE = Path(__file__).resolve()


def hrpqp(args, env):
    return subprocess.run(HRPQP + args, env=env, capture_output=True, text=True, timeout=60)


def uncounting_task_manager(argv):
    """A latched status and a CoM goal subscriber; each goal changes the status's phase, never its counts."""

    def build(ros, node):
        Status = ros.msgs.get("diagnostic_msgs/msg/DiagnosticStatus")
        KeyValue = ros.msgs.get("diagnostic_msgs/msg/KeyValue")
        pub = node.create_publisher(
            Status, "/task_manager/status", ros.qos_of(ros.QosSpec(reliable=True, depth=1, transient_local=True))
        )

        def status(phase):
            values = {"phase": phase, "rejections": "0", "last_rejection": "", "accepted_goals": "0"}
            pub.publish(
                Status(name="task_manager", message=phase, values=[KeyValue(key=k, value=v) for k, v in values.items()])
            )

        def goal(_):
            status("moving")
            print("goal", flush=True)

        status("idle")
        node.create_subscription(
            ros.msgs.get("geometry_msgs/msg/PointStamped"),
            "/task_manager/com_goal",
            goal,
            ros.qos_of(ros.QosSpec(reliable=True, depth=10)),
        )

    return serve(argv, "task_manager", build)


@pytest.fixture(scope="module")
def task_manager():
    """A task_manager process as `hrpqp launch` starts it (no simulator: it takes goals, never updates)."""
    bringup = Bringup({"task_manager": node_commands()["task_manager"]}).start()
    try:
        bringup.wait_status(lambda s: True, timeout=30, what="the task manager's first status")
        yield bringup
    finally:
        codes = bringup.stop()
    assert codes == {"task_manager": 0}, bringup.log_text()


def test_accepted_goal_with_timeout_after_the_goal(task_manager):
    out = hrpqp(["goal", "com", "0", "-0.05", "0.85", "--timeout", "5"], task_manager.env)
    assert (out.returncode, out.stdout, out.stderr) == (0, "/task_manager/com_goal: accepted\n", "")


def test_accepted_scenario(task_manager):
    out = hrpqp(["goal", "--timeout", "5", "scenario", "bowing", "--gains", "b"], task_manager.env)
    assert (out.returncode, out.stdout, out.stderr) == (0, "/task_manager/scenario: accepted\n", "")


@pytest.mark.parametrize(
    "args, reason",
    [
        (["posture", "NOPE=0.3"], "/task_manager/posture_goal: rejected: posture goal: unknown joint(s) ['NOPE']"),
        (["scenario", "nosuch"], "/task_manager/scenario: rejected: scenario 'nosuch': scenario file not found"),
        (
            ["scenario", "lifting_feet", "--gains", "b"],
            "/task_manager/scenario: rejected: scenario 'lifting_feet:b': scenario lifting_feet has no gain sets",
        ),
    ],
    ids=["unknown joint", "unknown scenario", "gain set of a scenario without"],
)
def test_rejected_goal_prints_the_reason_and_exits_1(task_manager, args, reason):
    out = hrpqp(["goal", *args, "--timeout", "5"], task_manager.env)
    assert out.returncode == 1, out.stderr
    assert out.stdout.startswith(reason) and out.stdout.count("\n") == 1 and out.stderr == ""


def test_a_status_that_does_not_count_the_goal_is_no_answer():
    env = child_env(HRP_ROS_BACKEND="dds")
    with helper_process(HERE, "uncounting_task_manager", env) as fake:
        out = hrpqp(["goal", "com", "0", "0", "0.8", "--timeout", "2"], env)
        assert fake.stdout.readline() == "goal\n"  # the status did change, by its phase
    assert out.returncode == 1 and out.stdout == ""
    assert out.stderr == (
        "hrpqp goal: published on /task_manager/com_goal, but no /task_manager/status counted it "
        "(accepted or rejected) within 2 s\n"
    )


def test_no_task_manager():
    out = hrpqp(["goal", "scenario", "bowing", "--timeout", "1"], child_env(HRP_ROS_BACKEND="dds"))
    assert out.returncode == 1 and out.stdout == ""
    assert out.stderr == "hrpqp goal: no /task_manager/status within 1 s: is the task manager running?\n"


if __name__ == "__main__":
    sys.exit({"uncounting_task_manager": uncounting_task_manager}[sys.argv[1]](sys.argv))
