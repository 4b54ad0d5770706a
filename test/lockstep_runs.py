"""Lockstep runs of the three node processes over DDS, recorded tick by tick by the observer: the
same short scenario (lifting_feet's hold and hands-up phases, so references and settings travel
between the nodes), alone, beside CPU-hog processes (one per core) or under a flood of malformed
goals (1,000 messages/s, all rejected). test_integration_determinism and
test_reliability_lockstep_load compare such runs with one reference run (conftest.py
`lockstep_reference`), bit for bit."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time

import numpy as np

from hrp_qp_control.cli.launch import node_commands

from launch_fixtures import ALL_EXITED_CLEANLY, Bringup, Observed

SIM_TIME = 1.5  # s: hands_up starts at 1.0 s (+ 0.2 s reference lead)
PERIOD_NS = 5_000_000
RUN_TICKS = int(SIM_TIME * 1e9 / PERIOD_NS)
WINDOW = [k * PERIOD_NS for k in range(int(0.5e9 / PERIOD_NS), RUN_TICKS)]  # the ticks compared
FLOOD_RATE = 1000.0  # goals per wall second


def _bad_goal(k):
    """Malformed CoM goals in turn (rejected on arrival): NaN, inf, an unknown frame."""
    return ("map" if k % 3 == 2 else "world"), ([math.nan, 0.0, 0.0][k % 3], [0.0, math.inf, 0.0][k % 3], 0.8)


def lockstep_run(backend: str = "dds", load: str | None = None) -> tuple[Observed, int]:
    """One run to SIM_TIME with the nodes on `backend`, beside `load` (None, "cpu" or "flood"):
    what the observer recorded and how many malformed goals were sent."""
    commands = node_commands(scenario="lifting_feet", extra={"sim_bridge": ["-p", f"max_sim_time:={SIM_TIME}"]})
    # every tick of the run held in the observer's readers: this process, busy flooding or starved
    # by the hogs, may take them late, and a reader's history overwrites what it has not taken (the
    # flood's window once lacked 168 commands under a load of 9)
    b = Bringup(commands, commands_topic=True, stream_depth=2 * RUN_TICKS)
    # Under a flood, the DDS backend: the flood is sustained, not flow-controlled, and on rclpy (the
    # minimal Jazzy, a loaded machine) the task manager rejected 84,712 of 132,570 malformed goals
    # within 30 s of the run's end (docs/ros2.md, "Known limits").
    b.env["HRP_ROS_BACKEND"] = backend
    b.start()
    hogs, sent = [], 0
    try:
        if load == "cpu":
            hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(os.cpu_count() or 2)]
        if load == "flood":
            sent = _flood(b)
        try:
            b.wait_until(lambda: b.procs["sim_bridge"].poll() is not None, 240.0, "the simulator's end")
        except AssertionError:
            if b.procs["sim_bridge"].poll() != 0:
                raise
        if load == "flood":
            counted = lambda: int(b.last_status().get("rejections", 0)) >= sent
            assert b.ros.spin_until(b.node, counted, 120.0), (sent, b.last_status(), b.log_text(15))
            assert b.procs["task_manager"].poll() is None and b.procs["controller"].poll() is None
    finally:
        for h in hogs:
            h.kill()
            h.wait()
        codes = b.stop()
    assert codes == ALL_EXITED_CLEANLY, b.log_text()
    if load == "flood":
        status = b.last_status()
        assert sent > 500 and status["rejections"] == str(sent) and status["accepted_goals"] == "1", status
    summary = [l for l in b.log_lines("controller") if "stopped after" in l][-1]
    assert "late references 0" in summary and "fell False" in summary, summary
    return b.seen, sent


def _flood(b: Bringup) -> int:
    """Malformed goals at FLOOD_RATE until the simulator ends; how many were sent."""
    Point = b.ros.msgs.get("geometry_msgs/msg/PointStamped")
    pub = b.node.create_publisher(
        Point, "/task_manager/com_goal", b.ros.qos_of(b.ros.QosSpec(reliable=True, depth=1000))
    )
    b.wait_until(lambda: pub.get_subscription_count() >= 1, 90.0, "the task manager's goal subscription")
    t0, sent = time.monotonic(), 0
    while b.procs["sim_bridge"].poll() is None:
        due = int((time.monotonic() - t0) * FLOOD_RATE)
        while sent < due:
            frame, xyz = _bad_goal(sent)
            m = Point()
            m.header.frame_id = frame
            m.point.x, m.point.y, m.point.z = xyz
            pub.publish(m)
            sent += 1
        b.ros.spin_until(b.node, lambda: False, 0.001)
    return sent


def assert_identical(seen: Observed, ref: Observed, label: str) -> None:
    """Every tick of WINDOW recorded in both runs, with the same joint commands and base poses."""
    for run in (seen, ref):
        missing = [s for s in WINDOW if s not in run.commands or s not in run.odom]
        assert not missing, f"{label}: {len(missing)} ticks not recorded"
    for s in WINDOW:
        np.testing.assert_array_equal(seen.commands[s], ref.commands[s], err_msg=f"{label}: t = {s / 1e9} s")
        np.testing.assert_array_equal(seen.odom[s][0], ref.odom[s][0])
        np.testing.assert_array_equal(seen.odom[s][1], ref.odom[s][1])


def assert_a_reference_was_applied(seen: Observed) -> None:
    """The hands moved: the commands differ between the hold and the move."""
    assert not np.array_equal(seen.commands[WINDOW[0]], seen.commands[WINDOW[-1]])
