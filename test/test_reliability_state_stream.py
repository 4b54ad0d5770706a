"""Bad state and bad commands between real processes over DDS (lockstep): the simulator's state
reaches the controller through a relay in this process that spoils it in windows (non-finite,
wrong length, unknown joint, wrong odometry frame), and injects hostile /joint_commands beside the
controller's. The controller answers spoiled states with the safe command and ERROR diagnostics,
resumes with no torque jump; the simulator rejects the bad commands (counted, rate-limited log) and
runs on the controller's; the robot stays up and both processes stay alive."""

import math
import sys

import numpy as np
import pytest

from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.runtime.resources import config_path
from hrp_qp_control.ros import state_topics as st
from hrp_qp_control.ros.conversions import time_to_ns

from launch_fixtures import Bringup
from reliability_harness import start_process

pytestmark = pytest.mark.integration
MS = 1_000_000
WINDOWS = {  # sim-time window [start, end) in ms -> what is spoiled
    (500, 600): "nan velocity",
    (800, 900): "short position",
    (1100, 1200): "unknown joint",
    (1400, 1500): "odom frame",
}
BAD_COMMANDS = (1700, 1800)  # ms: hostile /joint_commands beside the controller's
END = 2.2  # s of sim time


def _commands():
    cfg = lambda f: str(config_path(f))
    py = sys.executable
    remap = ["-r", "/joint_states:=/sim/joint_states", "-r", "/floating_base/odom:=/sim/floating_base/odom"]
    return {
        "sim_bridge": [
            py,
            "-m",
            "sim_bridge.bridge_node",
            "--ros-args",
            "--params-file",
            cfg("sim_bridge.yaml"),
            "-p",
            "use_sim_time:=true",
            "-p",
            "wait_for_subscribers:=1",
            "-p",
            f"max_sim_time:={END}",
            *remap,
        ],
        "controller": [
            py,
            "-m",
            "hrp_qp_control.nodes.controller_node",
            "--ros-args",
            "--params-file",
            cfg("controller.yaml"),
            "-p",
            "use_sim_time:=true",
            "-p",
            "diagnostics_period:=0.02",
        ],
    }


def _window(stamp):
    ms = stamp // MS
    return next((what for (a, b), what in WINDOWS.items() if a <= ms < b), None)


class Relay:
    """/sim/* -> /joint_states, /floating_base/odom, spoiled inside the windows; bad commands."""

    def __init__(self, b, joint_names):
        ros, node = b.ros, b.node
        JointState, Odometry = ros.msgs.get("sensor_msgs/msg/JointState"), ros.msgs.get("nav_msgs/msg/Odometry")
        stream = ros.qos_of(st.STATE_STREAM_QOS)
        self.JointState, self.names = JointState, list(joint_names)
        self.pub_joints = node.create_publisher(JointState, st.JOINT_STATES, stream)
        self.pub_odom = node.create_publisher(Odometry, st.ODOM, stream)
        self.pub_cmd = node.create_publisher(JointState, st.JOINT_COMMANDS, ros.QOS_STATE)
        node.create_subscription(JointState, "/sim/joint_states", self.on_joints, stream)
        node.create_subscription(Odometry, "/sim/floating_base/odom", self.on_odom, stream)
        self.spoiled = 0
        self.bad_commands = 0

    def on_joints(self, m):
        stamp = time_to_ns(m.header.stamp)
        what = _window(stamp)
        if what == "nan velocity":
            m.velocity = [math.nan] + list(m.velocity)[1:]
        elif what == "short position":
            m.position = list(m.position)[:-1]
        elif what == "unknown joint":
            m.name = ["NOT_A_JOINT"] + list(m.name)[1:]
        self.spoiled += what not in (None, "odom frame")
        if BAD_COMMANDS[0] <= stamp // MS < BAD_COMMANDS[1]:
            self.bad_command(stamp)
        self.pub_joints.publish(m)

    def on_odom(self, m):
        if _window(time_to_ns(m.header.stamp)) == "odom frame":
            m.header.frame_id = "map"
            self.spoiled += 1
        self.pub_odom.publish(m)

    def bad_command(self, stamp):
        """Before the controller's answer: NaN, unknown name, wrong length, huge, in turn."""
        n = len(self.names)
        kind = self.bad_commands % 4
        names = list(self.names) if kind != 1 else ["NOT_A_JOINT"] + self.names[1:]
        effort = [[math.nan] * n, [0.0] * n, [0.0] * (n - 1), [1e9] * n][kind]
        cmd = self.JointState(name=names, effort=effort)
        cmd.header.stamp.sec, cmd.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        self.pub_cmd.publish(cmd)
        self.bad_commands += 1


@pytest.fixture(scope="module")
def run():
    robot = RobotDescription.load()
    commands = _commands()
    sim = commands.pop("sim_bridge")
    b = Bringup(commands, commands_topic=True)
    b.start()
    relay = Relay(b, robot.joint_names)
    try:
        # the simulator starts once the relay reaches the controller: no state lost on the way
        b.wait_until(
            lambda: relay.pub_joints.get_subscription_count() and relay.pub_odom.get_subscription_count(),
            60.0,
            "the controller's state subscriptions",
        )
        start_process(b, "sim_bridge", sim)
        try:
            b.wait_until(lambda: b.procs["sim_bridge"].poll() is not None, 240.0, "the simulator's end")
        except AssertionError:
            if b.procs["sim_bridge"].poll() != 0:
                raise
        controller_alive = b.procs["controller"].poll() is None
    finally:
        codes = b.stop()
    return b, relay, robot, codes, controller_alive


def test_robot_up_and_processes_alive(run):
    b, relay, robot, codes, controller_alive = run
    assert controller_alive and codes == {"controller": 0, "sim_bridge": 0}, b.log_text()
    z = b.base_heights()
    assert z.size > 400 and z.min() > robot.min_base_height and z.min() > z[0] - 0.03, z.min()
    assert "fell False" in "\n".join(b.log_lines("sim_bridge"))


def test_spoiled_states_get_the_safe_command_and_error_diagnostics(run):
    b, relay, robot, _, _ = run
    log = b.log_lines("controller")
    untrusted = [l for l in log if "state stream untrusted" in l]
    assert len(untrusted) == len(WINDOWS), "\n".join(untrusted)  # once per episode, not 200 times a second
    for text in (
        "non-finite value at index 0",
        "position: 34 values for 35 joints",
        "unknown joint(s) 'NOT_A_JOINT'",
        "frames 'map' -> 'base_link'",
    ):
        assert any(text in l for l in untrusted), text
    assert sum("trusted again" in l for l in log) == len(WINDOWS)
    rejected_lines = [l for l in log if "state rejected" in l]
    assert len(rejected_lines) < relay.spoiled / 4  # rate-limited
    summary = [l for l in log if "stopped after" in l][-1]
    # (the stream may be reported lost after the simulator's end: in lockstep that is no untrusted episode)
    assert f"state rejects {relay.spoiled}," in summary and f"untrusted episodes {len(WINDOWS)}," in summary
    # diagnostics: ERROR naming the rejection inside each window, ok again after
    diags = b.seen.diagnostics
    assert any(d["safety"].startswith("state untrusted: rejected state: /joint_states") for d in diags)
    assert any(d["safety"].startswith("state untrusted: rejected state: /floating_base/odom") for d in diags)
    last = [d for d in diags if d["safety"] != "state stream lost"][-1]  # (lost: after the simulator's end)
    assert last["safety"] == "ok" and int(last["state_rejects"]) == relay.spoiled


def test_every_spoiled_tick_was_answered_and_resume_has_no_torque_jump(run):
    b, relay, robot, _, _ = run
    cmds = b.seen.commands
    stamps = sorted(cmds)
    period = 5 * MS
    assert stamps[-1] >= (END - 0.01) * 1e9 and all(b - a == period for a, b in zip(stamps, stamps[1:]))
    limits = np.asarray(robot.torque_limits)
    step = lambda s: np.max(np.abs(cmds[s + period] - cmds[s]) / limits)
    # the largest tick-to-tick torque change while standing undisturbed (0.2 s .. 0.5 s)
    quiet = max(step(s) for s in stamps if 200 * MS <= s < 495 * MS)
    for (start, end), what in WINDOWS.items():
        # into the safe command (the last good torque, held), inside it, and back to the QP
        around = [s for s in stamps if (start - 10) * MS <= s < (end + 30) * MS]
        jump = max(step(s) for s in around)
        # bound: the safe command starts at the last good torque; at the hand-back the QP answers a
        # posture that drifted for 100 ms with its integral term just reset (its first torque differs
        # by 1-1.5 % of the limits), a difference faded over resume_blend_ticks = 10: 0.3 % per tick
        assert jump < 0.003, (what, jump, quiet)


def test_bad_commands_rejected_counted_and_logged_with_a_rate_limit(run):
    b, relay, robot, _, _ = run
    log = b.log_lines("sim_bridge")
    rejected = [l for l in log if "/joint_commands rejected" in l]
    assert relay.bad_commands == (BAD_COMMANDS[1] - BAD_COMMANDS[0]) // 5
    assert 1 <= len(rejected) <= 3, rejected
    assert "(1 so far): effort: non-finite value at index 0; the previous command stays" in rejected[0]
    summary = [l for l in log if "stopped at" in l][-1]
    assert f"bad commands {relay.bad_commands}," in summary and "command timeouts 0," in summary, b.log_text(400)
