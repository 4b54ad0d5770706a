"""`hrpqp topic list/echo` against a publisher in another process, and the participant on the wire.

This file is also the publisher program: `python test_ros_topic_cli.py publisher`.
"""

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from hrp_qp_control.ros.launch_support import child_env, stop_process, wait_for

from helper_nodes import HRPQP, helper_process, serve

pytestmark = pytest.mark.integration

HERE = Path(__file__).resolve()
NAMES = ["waist_y", "knee_p", "ankle_r"]


def publisher(argv):
    from hrp_qp_control.ros.conversions import set_time_ns, to_sequence
    import numpy as np

    def build(ros, node):
        JointState = ros.msgs.get("sensor_msgs/msg/JointState")
        pub = node.create_publisher(JointState, "/joint_states", ros.QOS_STATE)
        count = [0]

        def tick():
            count[0] += 1
            msg = JointState(name=list(NAMES))
            set_time_ns(msg.header.stamp, 1_500_000_000 + count[0])
            msg.header.frame_id = "world"
            msg.position = to_sequence(np.array([0.5, -1.25, 2.0]))
            msg.effort = to_sequence(np.arange(3) * 10.0)
            pub.publish(msg)

        node.create_timer(0.02, tick)

    return serve(argv, "state_publisher", build)


@pytest.fixture(scope="module")
def env():
    return child_env(HRP_ROS_BACKEND="dds")


@pytest.fixture(scope="module")
def publisher_proc(env):
    with helper_process(HERE, "publisher", env) as proc:
        yield proc


def test_topic_list_shows_type(publisher_proc, env):
    def listed():
        out = subprocess.run(
            HRPQP + ["topic", "list", "-t", "--wait", "1.0"], env=env, capture_output=True, text=True, timeout=60
        )
        return "/joint_states [sensor_msgs/msg/JointState]" in out.stdout.splitlines()

    wait_for(listed, timeout=30, interval=0, what="/joint_states in `hrpqp topic list -t`")


def test_topic_echo_once_prints_yaml(publisher_proc, env):
    out = subprocess.run(
        HRPQP + ["topic", "echo", "/joint_states", "--once"], env=env, capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    doc, rest = out.stdout.split("---\n", 1)
    msg = yaml.safe_load(doc)
    assert list(msg) == ["header", "name", "position", "velocity", "effort"]
    assert msg["header"]["stamp"]["sec"] == 1 and msg["header"]["stamp"]["nanosec"] > 500_000_000
    assert msg["header"]["frame_id"] == "world"
    assert msg["name"] == NAMES
    assert msg["position"] == [0.5, -1.25, 2.0] and msg["velocity"] == [] and msg["effort"] == [0.0, 10.0, 20.0]
    assert rest == ""


def test_topic_echo_streams_until_sigint(publisher_proc, env):
    proc = subprocess.Popen(
        HRPQP + ["topic", "echo", "joint_states", "--type", "sensor_msgs/msg/JointState"],
        env=env,
        stdout=subprocess.PIPE,
        text=True,
    )
    separators = 0
    for line in proc.stdout:
        separators += line == "---\n"
        if separators == 3:
            break
    assert stop_process(proc, timeout=20) == 0
    assert separators == 3


def test_what_another_participant_sees_on_the_wire(publisher_proc, env):
    from hrp_qp_control.ros.middleware import dds_messages
    from hrp_qp_control.ros.middleware.graph_probe import discover

    def publisher_rows():
        rows = discover(1.0, env)
        writers = [r for r in rows if r.get("topic") == "rt/joint_states"]
        keys = {r["participant"] for r in writers}
        participants = [r for r in rows if r["kind"] == "participant" and r["key"] in keys]
        return (writers, participants) if writers and participants else None

    (writer,), (participant,) = wait_for(
        publisher_rows, timeout=30, interval=0, what="the publisher's participant and writer"
    )
    assert participant["user_data"] == "enclave=/;"
    assert writer["type"] == "sensor_msgs::msg::dds_::JointState_"
    assert writer["user_data"] == f"typehash={dds_messages.type_hash('sensor_msgs/msg/JointState')};"
    assert writer["xcdr1_only"] and writer["reliable"] and not writer["transient_local"]


if __name__ == "__main__":
    sys.exit({"publisher": publisher}[sys.argv[1]](sys.argv))
