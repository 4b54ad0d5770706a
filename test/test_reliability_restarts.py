"""Node restarts in realtime mode, real processes over DDS, one bring-up in sequence: the controller
is killed (SIGKILL) mid-run -> the simulator's safe hold keeps the robot standing -> a new controller
takes over; then the simulator is killed -> the controller reports the lost stream and stays up ->
a new simulator starts -> the controller controls it."""

import re
import signal
import sys

import pytest

from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.runtime.resources import config_path

from launch_fixtures import Bringup
from reliability_harness import start_process

pytestmark = pytest.mark.integration
START = 90.0  # wall s for a process to start and reach its first tick
WAIT = 120.0  # wall s for what takes a few on a quiet machine (only a failure waits it out)


def _argv(module, params_file, *params):
    argv = [
        sys.executable,
        "-m",
        module,
        "--ros-args",
        "--params-file",
        str(config_path(params_file)),
        "-p",
        "use_sim_time:=true",
        "-p",
        "mode:=realtime",
    ]
    for p in params:
        argv += ["-p", p]
    return argv


SIM = _argv("sim_bridge.bridge_node", "sim_bridge.yaml", "wait_for_subscribers:=1")
CONTROLLER = _argv("hrp_qp_control.nodes.controller_node", "controller.yaml", "diagnostics_period:=0.05")


def _count(b, name, text):
    return sum(text in line for line in b.log_lines(name))


def _episode_lines(b):
    return [l for l in b.log_lines("sim_bridge") if "command stale" in l or "fresh command again" in l]


def _line_time(line: str) -> float:
    return float(re.search(r" at t = ([\d.]+) s", line).group(1))


def _standing(b, robot, z0):
    z = b.base_heights()
    return z.size > 0 and z.min() > robot.min_base_height and z.min() > z0 - 0.05


def test_controller_and_simulator_restarts():
    robot = RobotDescription.load()
    b = Bringup({"controller": CONTROLLER, "sim_bridge": SIM}, commands_topic=True)
    # The restart logic is the same on both backends; the test needs a controller that answers within
    # the simulator's stale threshold (4 periods, 20 ms) so that each outage is a new stale episode.
    # On rclpy, with the 2 cores shared, its ticks took longer (executor and publish in Python), the
    # first episode (before the controller starts) never ended and no new "command stale" came.
    b.env["HRP_ROS_BACKEND"] = "dds"
    b.start()
    try:
        b.wait_sim_time(1.0, START)
        z0 = b.seen.odom[min(b.seen.odom)][0][2]
        stale_before = _count(b, "sim_bridge", "command stale")
        episodes_before = len(_episode_lines(b))

        # 1. controller killed: the simulator's safe hold
        b.procs["controller"].send_signal(signal.SIGKILL)
        b.procs["controller"].wait(timeout=10)
        b.procs.pop("controller")
        b.wait_until(lambda: _count(b, "sim_bridge", "command stale") > stale_before, WAIT, "the stale command")
        # the kill's sim time: the stamp of the killed controller's last command, taken by the
        # observer while the simulator runs on (the observer's own lag, on a loaded machine, is not it)
        b.wait_sim_time(max(b.seen.commands) * 1e-9 + 1.5, WAIT)
        killed_at = max(b.seen.commands) * 1e-9
        b.wait_sim_time(killed_at + 1.5, WAIT)
        assert _standing(b, robot, z0), b.base_heights().min()
        assert (
            "safe hold of this posture on the last command"
            in [l for l in b.log_lines("sim_bridge") if "command stale" in l][-1]
        )

        # 2. a new controller takes over (the simulator runs on under its safe hold meanwhile)
        fresh_before = _count(b, "sim_bridge", "fresh command again")
        b.logs["controller"] = []
        start_process(b, "controller", CONTROLLER)
        b.wait_until(lambda: _count(b, "sim_bridge", "fresh command again") > fresh_before, START, "the new controller")
        resumed_at = b.seen.latest_time()
        assert resumed_at > killed_at + 1.5
        b.wait_sim_time(resumed_at + 1.0, WAIT)
        assert _standing(b, robot, z0)
        # the outage (over 1.5 s, hundreds of stale physics steps) is one episode, said once: its stale
        # line at the kill, its fresh line at the takeover, none between (a loaded machine may add short
        # episodes of its own around the takeover, which are not this one's)
        log = _episode_lines(b)
        outage = log[episodes_before:]
        assert len(outage) >= 2 and "command stale" in outage[0] and "fresh command again" in outage[1], "\n".join(log)
        went_stale, fresh_again = (_line_time(l) for l in outage[:2])
        assert killed_at - 0.1 < went_stale < killed_at + 0.5 and fresh_again > killed_at + 1.5, "\n".join(log)

        # 3. simulator killed: the controller reports the lost stream and stays alive
        b.procs["sim_bridge"].send_signal(signal.SIGKILL)
        b.procs["sim_bridge"].wait(timeout=10)
        b.procs.pop("sim_bridge")
        b.wait_until(
            lambda: _count(b, "controller", "state stream lost: no valid state") == 1, WAIT, "the lost stream report"
        )
        b.wait_until(
            lambda: any(d.get("safety") == "state stream lost" for d in b.seen.diagnostics),
            WAIT,
            "an ERROR diagnostic for the lost stream",
        )
        assert b.procs["controller"].poll() is None

        # 4. a new simulator: the controller follows it from its first state
        b.seen.new_timeline()  # the old one's odometry still in the observer's reader is dropped
        start_process(b, "sim_bridge", SIM)
        b.wait_sim_time(1.0, START)
        log = b.log_lines("controller")
        assert any("state stamp went back" in l for l in log) and any("state stream back" in l for l in log)
        assert _count(b, "controller", "state stream lost: no valid state") == 1
        assert _standing(b, robot, b.seen.odom[min(b.seen.odom)][0][2])
        assert b.alive()
        b.wait_until(lambda: b.seen.diagnostics[-1].get("safety") == "ok", WAIT, "diagnostics ok again")
    finally:
        codes = b.stop()
    assert codes == {"sim_bridge": 0, "controller": 0}, b.log_text()
