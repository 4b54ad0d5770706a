"""`hrpqp topic echo --type` takes `pkg/msg/Type` and the short `pkg/Type`; an unknown type is one line.

This file is also the publisher program: `python test_cli_topic_type.py clock_publisher`.
"""

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from hrp_qp_control.ros.launch_support import child_env

from helper_nodes import HRPQP, helper_process, serve

pytestmark = pytest.mark.integration

HERE = Path(__file__).resolve()


def clock_publisher(argv):
    from hrp_qp_control.ros.conversions import set_time_ns

    def build(ros, node):
        Clock = ros.msgs.get("rosgraph_msgs/msg/Clock")
        pub = node.create_publisher(Clock, "/clock", ros.QOS_CLOCK)

        def tick():
            msg = Clock()
            set_time_ns(msg.clock, 7_000_000_005)
            pub.publish(msg)

        node.create_timer(0.02, tick)

    return serve(argv, "clock_publisher", build)


@pytest.fixture(scope="module")
def env():
    return child_env(HRP_ROS_BACKEND="dds")


@pytest.fixture(scope="module")
def publisher(env):
    with helper_process(HERE, "clock_publisher", env) as proc:
        yield proc


@pytest.mark.parametrize("spelling", ["rosgraph_msgs/Clock", "rosgraph_msgs/msg/Clock"])
def test_echo_takes_both_spellings(publisher, env, spelling):
    out = subprocess.run(
        HRPQP + ["topic", "echo", "/clock", "--once", "--type", spelling],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    assert yaml.safe_load(out.stdout.split("---\n")[0]) == {"clock": {"sec": 7, "nanosec": 5}}


@pytest.mark.parametrize("spelling", ["rosgraph_msgs/Clok", "nosuch_msgs/msg/Clock", "Clock", "a/b/c/d"])
def test_unknown_type_is_one_line_and_exit_2(env, spelling):
    out = subprocess.run(
        HRPQP + ["topic", "echo", "/clock", "--once", "--type", spelling],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert (out.returncode, out.stdout) == (2, "")
    assert out.stderr == (
        f"hrpqp topic echo: unknown message type {spelling!r} (pkg/msg/Type or pkg/Type, "
        "e.g. sensor_msgs/msg/JointState)\n"
    )


if __name__ == "__main__":
    sys.exit({"clock_publisher": clock_publisher}[sys.argv[1]](sys.argv))
