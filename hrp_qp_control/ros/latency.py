"""Latency of the ROS layer between two processes on loopback (a benchmark, not a test).

`python -m hrp_qp_control.ros.latency [--samples N]` starts an echo process (a stand-in
controller that answers each state with a 35-joint command) and acts as the simulator: publishes
a 35-joint JointState and an Odometry, waits for the command stamped with that state, repeats.
Prints one-way state latency (publish -> callback in the other process, both clocks are the
same host clock) and the state -> command round trip, median and p99, in microseconds.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from typing import Any

import numpy as np

N_JOINTS = 35
DISCOVERY_TIMEOUT_S = 30.0


def _types():
    from hrp_qp_control import ros

    return ros, ros.msgs.get("sensor_msgs/msg/JointState"), ros.msgs.get("nav_msgs/msg/Odometry")


def echo(argv) -> int:
    ros, JointState, Odometry = _types()
    from .conversions import time_to_ns

    ros.init(argv)
    node = ros.Node("latency_echo")
    names = [f"joint_{i}" for i in range(N_JOINTS)]
    command = node.create_publisher(JointState, "/bench/command", ros.QOS_STATE)
    one_way: list[int] = []  # ns, sim -> here
    states: dict[int, Any] = {}  # stamp -> JointState waiting for its odometry
    odom_stamps: set[int] = set()

    # Replies once both halves of a stamp are in, whichever came first, as the controller pairs
    # them: a callback never waits for the other half.
    def reply_if_paired(stamp):
        if stamp in odom_stamps and stamp in states:
            odom_stamps.discard(stamp)
            msg = states.pop(stamp)
            reply = JointState(name=names, effort=[0.5 * p for p in msg.position])
            reply.header.stamp = msg.header.stamp
            command.publish(reply)

    def on_odom(msg):
        stamp = time_to_ns(msg.header.stamp)
        odom_stamps.add(stamp)
        reply_if_paired(stamp)

    def on_state(msg):
        stamp = time_to_ns(msg.header.stamp)
        one_way.append(time.time_ns() - stamp)
        states[stamp] = msg
        reply_if_paired(stamp)

    node.create_subscription(Odometry, "/bench/odom", on_odom, ros.QOS_STATE)
    node.create_subscription(JointState, "/bench/state", on_state, ros.QOS_STATE)
    print("ready", flush=True)
    ros.spin(node)
    print(json.dumps(one_way), flush=True)
    ros.shutdown()
    return 0


def _stats(values_ns) -> dict:
    us = np.asarray(values_ns, dtype=float) / 1e3
    return {
        "median_us": round(float(np.median(us)), 1),
        "p99_us": round(float(np.percentile(us, 99)), 1),
        "n": int(us.size),
    }


def measure(samples: int) -> dict:
    ros, JointState, Odometry = _types()
    from .conversions import set_time_ns, time_to_ns
    from .launch_support import child_env

    env = child_env()
    child = subprocess.Popen(
        [sys.executable, "-m", "hrp_qp_control.ros.latency", "--echo"], env=env, stdout=subprocess.PIPE, text=True
    )
    try:
        assert child.stdout is not None  # stdout=PIPE
        assert child.stdout.readline().strip() == "ready"
        os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")})
        ros.init([])
        node = ros.Node("latency_sim")
        state = node.create_publisher(JointState, "/bench/state", ros.QOS_STATE)
        odom = node.create_publisher(Odometry, "/bench/odom", ros.QOS_STATE)
        answered = []
        command = node.create_subscription(
            JointState, "/bench/command", lambda m: answered.append(time_to_ns(m.header.stamp)), ros.QOS_STATE
        )
        if not ros.spin_until(
            node,
            lambda: state.get_subscription_count() and odom.get_subscription_count() and command.get_publisher_count(),
            DISCOVERY_TIMEOUT_S,
        ):
            raise RuntimeError(f"the echo process was not discovered within {DISCOVERY_TIMEOUT_S:.0f} s")
        names = [f"joint_{i}" for i in range(N_JOINTS)]
        rng = np.random.default_rng(0)
        round_trip = []
        for _ in range(samples):
            js = JointState(
                name=names,
                position=rng.standard_normal(N_JOINTS).tolist(),
                velocity=rng.standard_normal(N_JOINTS).tolist(),
                effort=[0.0] * N_JOINTS,
            )
            od = Odometry()
            od.header.frame_id, od.child_frame_id = "world", "base_link"
            t0 = time.time_ns()
            set_time_ns(js.header.stamp, t0)
            od.header.stamp = js.header.stamp
            odom.publish(od)
            state.publish(js)
            if ros.spin_until(node, lambda t0=t0: answered and answered[-1] == t0, 1.0):
                round_trip.append(time.time_ns() - t0)
        ros.shutdown()
    finally:
        child.send_signal(signal.SIGINT)
        out, _ = child.communicate(timeout=20)
    one_way = json.loads(out.strip().splitlines()[-1])
    if not round_trip:
        raise RuntimeError(f"no command came back for any of {samples} states (the echo received {len(one_way)})")
    return {
        "backend": ros.BACKEND,
        "state_one_way": _stats(one_way),
        "round_trip": _stats(round_trip),
        "lost": samples - len(round_trip),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=2000)
    parser.add_argument("--echo", action="store_true", help=argparse.SUPPRESS)
    args, _ = parser.parse_known_args(argv)
    if args.echo:
        return echo(sys.argv)
    print(json.dumps(measure(args.samples), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
