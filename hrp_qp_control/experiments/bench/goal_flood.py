"""Goal flood throughput: the three nodes in realtime mode over DDS, CoM goals sent as fast as the
task manager counts them, while the 200 Hz loop runs.

The goals go in bursts of half the task manager's goal queue, each burst once the task manager's
status has counted the one before (nothing is lost whatever the machine's speed; the same flow
control as test_reliability_flood.py, which asserts what the flood must not break). Reported:
goals counted per wall second, and the controller's deadline misses (skipped ticks) and worst
cycle time over the flood and over BASELINE_S before it.
"""

from __future__ import annotations

import math
import subprocess
import time

from hrp_qp_control.ros.launch_support import child_env, node_commands, stop_process

RAMP = 0.005  # m: the goals' y offsets from the first CoM, in sending order (a 5 mm drift)
BASELINE_S = 3.0  # wall s of the loop without the flood, for comparison
START_TIMEOUT_S = 90.0
BURST_TIMEOUT_S = 120.0  # a burst not counted within this: the run is reported as failed


def _through_first_after(diags: list[tuple[float, dict]], t0: float, t1: float) -> list[dict]:
    """The messages received from t0 on, up to and with the first one received at or after t1."""
    out = []
    for t, d in diags:
        if t >= t0:
            out.append(d)
            if t >= t1:
                break
    return out


def _loop_numbers(diags: list[dict]) -> dict:
    skipped = [int(d["skipped_ticks"]) for d in diags if "skipped_ticks" in d]
    cycles = [float(d["cycle_time_ms_max"]) for d in diags if "cycle_time_ms_max" in d]
    return {
        "skipped_ticks": skipped[-1] - skipped[0] if skipped else 0,
        "max_cycle_ms": max(cycles, default=math.nan),
        "diagnostics": len(diags),
    }


def goal_flood(goals: int) -> dict:
    """{"goals_per_s", "counted_s", "before", "during", ...}, or {"goals_per_s": None, "reason"}."""
    import os

    from hrp_qp_control import ros
    from hrp_qp_control.ros.goal_input import GOAL_DEPTH
    from hrp_qp_control.ros import state_topics as st

    env = child_env()
    procs = {
        name: subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for name, argv in node_commands(realtime=True).items()
    }
    saved = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}
    os.environ.update({k: env[k] for k in saved})
    ros.init(["goal_flood_bench"])
    try:
        node = ros.Node("goal_flood_bench")
        status, diags, com = [], [], []
        msg = ros.msgs.get
        node.create_subscription(
            msg("diagnostic_msgs/msg/DiagnosticStatus"),
            "/task_manager/status",
            lambda m: status.append({v.key: v.value for v in m.values}),
            ros.qos_of(ros.QosSpec(reliable=True, depth=1, transient_local=True)),
        )
        node.create_subscription(
            msg("diagnostic_msgs/msg/DiagnosticArray"),
            "/diagnostics",
            lambda m: diags.append((time.monotonic(), {v.key: v.value for s in m.status for v in s.values})),
            ros.QOS_STATE,
        )
        node.create_subscription(
            msg("geometry_msgs/msg/PointStamped"),
            st.COM,
            lambda m: com.append((m.point.x, m.point.y, m.point.z)),
            ros.qos_of(st.STATE_STREAM_QOS),
        )
        Point = msg("geometry_msgs/msg/PointStamped")
        pub = node.create_publisher(
            Point, "/task_manager/com_goal", ros.qos_of(ros.QosSpec(reliable=True, depth=GOAL_DEPTH))
        )
        if not ros.spin_until(node, lambda: com and status and pub.get_subscription_count(), START_TIMEOUT_S):
            return {"goals_per_s": None, "reason": f"the nodes did not start within {START_TIMEOUT_S:g} s"}
        t_base = time.monotonic()
        ros.spin_until(node, lambda: False, BASELINE_S)
        com0 = com[-1]
        burst = GOAL_DEPTH // 2
        t_flood = time.monotonic()
        for start in range(0, goals, burst):
            n = min(goals, start + burst)
            for k in range(start, n):
                m = Point()
                m.header.frame_id = "world"
                m.point.x, m.point.y, m.point.z = com0[0], com0[1] + RAMP * k / max(1, goals - 1), com0[2]
                pub.publish(m)
            if not ros.spin_until(
                node, lambda n=n: status and status[-1].get("accepted_goals") == str(n), BURST_TIMEOUT_S
            ):
                last = status[-1] if status else {}
                return {
                    "goals_per_s": None,
                    "reason": f"goal {n} not counted within {BURST_TIMEOUT_S:g} s (the task manager's status: "
                    f"{last.get('accepted_goals')} accepted, {last.get('rejections')} rejected)",
                }
        t_end = time.monotonic()
        # a /diagnostics message reports the period before it: the first one after the flood covers
        # its end, however short the flood was on this machine
        ros.spin_until(node, lambda: any(t >= t_end for t, _ in diags), START_TIMEOUT_S)
        alive = all(p.poll() is None for p in procs.values())
    finally:
        ros.shutdown()
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value
        codes = {name: stop_process(p) for name, p in reversed(list(procs.items()))}
    return {
        "source": f"the three nodes on {ros.BACKEND}, realtime; goals in bursts of half the goal queue, each once counted",
        "goals": goals,
        "counted_s": t_end - t_flood,
        "goals_per_s": goals / (t_end - t_flood),
        "before": _loop_numbers([d for t, d in diags if t_base <= t < t_flood]),
        "during": _loop_numbers(_through_first_after(diags, t_flood, t_end)),
        "alive": alive,
        "exit_codes": codes,
    }
