"""sim_bridge alone over DDS, driven by a stand-in controller in this process: the documented
lockstep timeout behaviour (logged, counted, the tick held and its state sent again, sim time never
advancing without the command) and the realtime start on the first command and the stale-command watchdog (logged once per stale
episode; without any command, held)."""

import sys

import pytest

from hrp_qp_control.runtime.resources import config_path
from hrp_qp_control.ros import state_topics as st
from hrp_qp_control.ros.conversions import time_to_ns

from launch_fixtures import Bringup

pytestmark = pytest.mark.integration
SKIPPED_TICK = 5


def _sim(*params):
    argv = [
        sys.executable,
        "-m",
        "sim_bridge.bridge_node",
        "--ros-args",
        "--params-file",
        str(config_path("sim_bridge.yaml")),
        "-p",
        "use_sim_time:=true",
    ]
    for p in params:
        argv += ["-p", p]
    return Bringup({"sim_bridge": argv}).start()


def test_lockstep_timeout_holds_the_tick_and_sends_the_state_again():
    b = _sim("command_timeout:=0.3", "max_sim_time:=0.05")
    JointState = b.ros.msgs.get("sensor_msgs/msg/JointState")
    commands = b.node.create_publisher(JointState, st.JOINT_COMMANDS, b.ros.QOS_STATE)
    received = []

    def answer(msg):
        stamp = time_to_ns(msg.header.stamp)
        received.append(stamp)
        if stamp == SKIPPED_TICK * 5_000_000 and received.count(stamp) == 1:
            return  # the stand-in controller misses this state once
        reply = JointState(name=list(msg.name), effort=[0.0] * len(msg.name))
        reply.header.stamp = msg.header.stamp
        commands.publish(reply)

    b.node.create_subscription(JointState, st.JOINT_STATES, answer, b.ros.qos_of(st.STATE_STREAM_QOS))
    codes = b.run_to_end("sim_bridge", 120.0)
    assert codes == {"sim_bridge": 0}, b.log_text()
    ticks = [s // 5_000_000 for s in received]
    # every tick once, in order, except the missed one, published again after the timeout
    assert ticks == list(range(SKIPPED_TICK + 1)) + list(range(SKIPPED_TICK, 10)), ticks
    log = "\n".join(b.log_lines("sim_bridge"))
    assert "no command for the state at t = 0.025 s" in log and "timeout 1)" in log
    assert "command timeouts 1," in log and "after 10 ticks" in log


def test_realtime_starts_on_the_first_command_and_counts_a_stale_episode_once_commands_stop():
    # a stand-in controller answering the first states it receives, then silent: the clock starts
    # once the first state is answered (nothing held before), then a stream that goes stale (an episode)
    answered = []
    b = _sim("mode:=realtime", "max_sim_time:=1.0", "stale_periods:=20")  # 100 ms: latency under load is not stale
    JointState = b.ros.msgs.get("sensor_msgs/msg/JointState")
    commands = b.node.create_publisher(JointState, st.JOINT_COMMANDS, b.ros.QOS_STATE)

    def answer(msg):
        if len(answered) < 30:
            answered.append(time_to_ns(msg.header.stamp))
            reply = JointState(name=list(msg.name), effort=[0.0] * len(msg.name))
            reply.header.stamp = msg.header.stamp
            commands.publish(reply)

    b.node.create_subscription(JointState, st.JOINT_STATES, answer, b.ros.QOS_STATE)
    codes = b.run_to_end("sim_bridge", 120.0)
    assert codes == {"sim_bridge": 0}, b.log_text()
    log = b.log_lines("sim_bridge")
    assert len(answered) == 30 and answered[0] == 0, (answered, log)
    first = [l for l in log if "first command at t = 0.000 s" in l and "realtime:" in l]
    stale = [l for l in log if "command stale" in l]
    assert not [l for l in log if "no command yet" in l], log
    assert len(first) == 1 and stale and log.index(first[0]) < log.index(stale[0]), log
    summary = next(l for l in log if "real-time factor" in l)
    episodes = int(summary.split("stale episodes ")[1].split()[0])
    assert episodes >= 1 and "(first command at t = 0.000 s, 0 steps held before it)" in summary, summary
    assert b.base_heights().size > 0


def test_realtime_without_any_command_starts_held_and_counts_no_stale_episode():
    b = _sim("mode:=realtime", "max_sim_time:=0.3", "stale_periods:=4", "command_timeout:=0.2")
    JointState = b.ros.msgs.get("sensor_msgs/msg/JointState")
    b.node.create_publisher(JointState, st.JOINT_COMMANDS, b.ros.QOS_STATE)  # matched, never publishes
    b.node.create_subscription(JointState, st.JOINT_STATES, lambda m: None, b.ros.QOS_STATE)
    codes = b.run_to_end("sim_bridge", 120.0)
    assert codes == {"sim_bridge": 0}, b.log_text()
    log = b.log_lines("sim_bridge")
    assert any("no command answered the first state within 0.2 s; starting held" in l for l in log), log
    assert len([l for l in log if "no command yet" in l]) == 1, log
    assert not [l for l in log if "command stale" in l], log
    assert any("stale episodes 0 (no command arrived)," in l for l in log), log
    assert b.base_heights().size > 0
