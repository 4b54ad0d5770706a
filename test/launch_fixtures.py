"""launch_testing-style fixtures: the node processes on their own ROS domain, and an observer node.

`Bringup` starts the processes of `hrpqp launch` (or any command) with a reserved ROS_DOMAIN_ID
and the loopback-only Cyclone config, collects their output, and puts an observer node (this
process, same domain) on the state and status topics. Tests wait on conditions over what the
observer received (`wait_until`), publish goals like `ros2 topic pub`, and `stop()` SIGINTs every
process and returns the exit codes. Failures show the processes' logs.
"""

from __future__ import annotations

import os
import sys
import subprocess
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from hrp_qp_control.cli.launch import stop_with_parent
from hrp_qp_control.ros.launch_support import child_env, stop_process, unique_domain_id


@dataclass
class Observed:
    """What the observer node recorded, keyed by stamp (ns) where the message has one."""

    odom: dict = field(default_factory=dict)  # stamp -> (base position (3,), quaternion xyzw (4,))
    com: dict = field(default_factory=dict)  # stamp -> (3,)
    commands: dict = field(default_factory=dict)  # stamp -> efforts (nj,)
    wrenches: dict = field(default_factory=dict)  # sole -> {stamp -> (6,)}
    joints: dict = field(default_factory=dict)  # stamp -> (names, positions)
    status: list = field(default_factory=list)  # task manager status dicts, in arrival order
    diagnostics: list = field(default_factory=list)  # controller diagnostics dicts

    # stream -> the last stamp (ns) recorded from a simulator that is gone (new_timeline)
    horizon: dict = field(default_factory=dict)

    def latest_time(self) -> float:
        return max(self.odom, default=-1) * 1e-9

    def new_timeline(self) -> None:
        """A simulator is gone and a new one starts at t = 0: forget the old timeline's odometry and
        CoM. What the readers still hold of it (stamped after the last one taken: DDS delivers each
        writer's samples in order) is dropped on arrival, however late this process takes it; valid
        while the new run stays short of the old one."""
        for name in ("odom", "com"):
            stream = getattr(self, name)
            self.horizon[name] = max(stream, default=-1)
            stream.clear()

    def put(self, name: str, stamp: int, value) -> None:
        if name not in self.horizon or stamp <= self.horizon[name]:
            getattr(self, name)[stamp] = value

    def last_status(self) -> dict:
        return self.status[-1] if self.status else {}


class Bringup:
    def __init__(
        self,
        commands: dict[str, list[str]],
        joints: bool = False,
        commands_topic: bool = False,
        stream_depth: int | None = None,
    ):
        """`commands`: process name -> argv. `joints`: also record /joint_states (a third state
        subscriber: give the sim wait_for_subscribers:=3 if the run must not start without it).
        `stream_depth`: the observer's history on the state streams (default the nodes' own, 1 s):
        a run's tick count, for a test that needs every tick while this process may be starved."""
        self.commands = commands
        self.record_joints = joints
        self.record_commands = commands_topic
        self.stream_depth = stream_depth
        self.domain = unique_domain_id()
        self.env = child_env(self.domain)
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, list[str]] = {}
        self._pumps: list[threading.Thread] = []
        self.seen = Observed()
        self.ros = None
        self.node = None
        self._saved_env = {}
        self._publishers: dict = {}  # (type, topic) -> (message class, publisher), kept by publish()

    # -- start/stop -------------------------------------------------------------------------------
    def start(self) -> "Bringup":
        self._start_observer()
        for name, argv in self.commands.items():
            proc = subprocess.Popen(
                argv,
                env=self.env,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
                preexec_fn=stop_with_parent,
            )  # no orphans if the test run is killed
            self.procs[name] = proc
            self.logs[name] = []
            t = threading.Thread(target=self._pump, args=(proc, self.logs[name]), daemon=True)
            t.start()
            self._pumps.append(t)
        return self

    @staticmethod
    def _pump(proc, sink):
        for line in proc.stdout:
            sink.append(line.rstrip("\n"))

    def stop(self) -> dict[str, int]:
        """SIGINT every process (last started first), wait; name -> exit code. Idempotent."""
        codes = {name: stop_process(p, timeout=20.0) for name, p in reversed(list(self.procs.items()))}
        for t in self._pumps:
            t.join(timeout=5.0)
        self._stop_observer()
        return codes

    def run_to_end(self, name: str, timeout: float) -> dict[str, int]:
        """Wait for process `name` to exit by itself (a simulator at max_sim_time), then stop the
        others; name -> exit code."""
        try:
            self.wait_until(lambda: self.procs[name].poll() is not None, timeout, f"the end of {name}")
        except AssertionError:
            if self.procs[name].poll() != 0:
                raise
        finally:
            codes = self.stop()
        return codes

    def log_text(self, tail: int = 40) -> str:
        return "\n".join(f"[{n}] {line}" for n, lines in self.logs.items() for line in lines[-tail:])

    def log_lines(self, name: str) -> list[str]:
        return list(self.logs.get(name, []))

    def alive(self) -> bool:
        return all(p.poll() is None for p in self.procs.values())

    # -- observer -----------------------------------------------------------------------------------
    def _start_observer(self):
        from hrp_qp_control import ros
        from hrp_qp_control.ros import state_topics as st
        from hrp_qp_control.ros.conversions import as_array, quat_xyzw, time_to_ns, xyz

        for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
            self._saved_env[key] = os.environ.get(key)
            os.environ[key] = self.env[key]
        ros.init(["test_observer"])
        self.ros = ros
        node = self.node = ros.Node("test_observer")
        seen, msg = self.seen, ros.msgs.get
        spec = st.STATE_STREAM_QOS
        if self.stream_depth is not None:
            spec = ros.QosSpec(reliable=True, depth=self.stream_depth)
        stream = ros.qos_of(spec)
        stamp = lambda m: time_to_ns(m.header.stamp)
        node.create_subscription(
            msg("nav_msgs/msg/Odometry"),
            st.ODOM,
            lambda m: seen.put("odom", stamp(m), (xyz(m.pose.pose.position), quat_xyzw(m.pose.pose.orientation))),
            stream,
        )
        node.create_subscription(
            msg("geometry_msgs/msg/PointStamped"),
            st.COM,
            lambda m: seen.put("com", stamp(m), xyz(m.point)),
            stream,
        )
        for sole in ("left", "right"):
            seen.wrenches[sole] = {}
            node.create_subscription(
                msg("geometry_msgs/msg/WrenchStamped"),
                st.foot_wrench_topic(sole),
                lambda m, s=sole: seen.wrenches[s].__setitem__(stamp(m), st.wrench_of(m)),
                stream,
            )
        if self.record_commands:
            node.create_subscription(
                msg("sensor_msgs/msg/JointState"),
                st.JOINT_COMMANDS,
                lambda m: seen.commands.__setitem__(stamp(m), as_array(m.effort)),
                stream,
            )
        if self.record_joints:
            node.create_subscription(
                msg("sensor_msgs/msg/JointState"),
                st.JOINT_STATES,
                lambda m: seen.joints.__setitem__(stamp(m), (tuple(m.name), as_array(m.position))),
                stream,
            )
        status_qos = ros.qos_of(ros.QosSpec(reliable=True, depth=1, transient_local=True))
        node.create_subscription(
            msg("diagnostic_msgs/msg/DiagnosticStatus"),
            "/task_manager/status",
            lambda m: seen.status.append({v.key: v.value for v in m.values}),
            status_qos,
        )
        node.create_subscription(
            msg("diagnostic_msgs/msg/DiagnosticArray"),
            "/diagnostics",
            lambda m: seen.diagnostics.append({v.key: v.value for s in m.status for v in s.values}),
            ros.QOS_STATE,
        )

    def _stop_observer(self):
        self._publishers.clear()
        if self.ros is not None:
            self.ros.shutdown()
            self.ros = None
        for key, value in self._saved_env.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value

    def wait_until(self, condition, timeout: float, what: str):
        """Spin the observer until `condition()` is truthy; AssertionError with the logs otherwise
        (also as soon as a process has exited)."""
        deadline = time.monotonic() + timeout
        while True:
            value = condition()
            if value:
                return value
            dead = {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}
            if dead or time.monotonic() > deadline:
                why = f"exited {dead}" if dead else f"timed out after {timeout:g} s"
                raise AssertionError(f"waiting for {what}: {why}\n{self.log_text()}")
            self.ros.spin_until(self.node, condition, min(0.5, max(0.0, deadline - time.monotonic())))

    def wait_sim_time(self, t: float, timeout: float):
        return self.wait_until(lambda: self.seen.latest_time() >= t - 1e-9, timeout, f"sim time {t:g} s")

    def publish(self, ros_type: str, topic: str, fill, timeout: float = 60.0):
        """Publish one message (built by `fill(msg)`) as `ros2 topic pub --once -w 1` does: wait for
        a subscriber, publish, wait for its acknowledgement. The topic's publisher is kept, matched,
        so that a later message goes out at once rather than after a discovery of its own."""
        from hrp_qp_control.ros.middleware.oneshot import wait_acked

        if (ros_type, topic) not in self._publishers:
            cls = self.ros.msgs.get(ros_type)
            qos = self.ros.qos_of(self.ros.QosSpec(reliable=True, depth=10))
            self._publishers[ros_type, topic] = (cls, self.node.create_publisher(cls, topic, qos))
        cls, pub = self._publishers[ros_type, topic]
        self.wait_until(lambda: pub.get_subscription_count() >= 1, timeout, f"a subscriber on {topic}")
        msg = cls()
        fill(msg)
        pub.publish(msg)
        assert wait_acked(pub, timeout), f"the message on {topic} was not acknowledged within {timeout:g} s"

    def last_status(self) -> dict:
        return self.seen.last_status()

    def wait_status(self, predicate, timeout: float, what: str) -> dict:
        return self.wait_until(
            lambda: next((s for s in reversed(self.seen.status) if predicate(s)), None), timeout, what
        )

    def scenario_end(self, timeout: float) -> dict:
        """The task manager's status once its scenario has ended, completed or aborted."""
        ended = lambda s: s.get("phase") == "completed" or s.get("phase", "").startswith("aborted")
        return self.wait_status(ended, timeout, "the scenario's end")

    # -- measurements -------------------------------------------------------------------------------
    def assert_stood(self, robot) -> None:
        """The base never sank below the robot's fall height nor 10 cm below where it started."""
        z = self.base_heights()
        assert z.min() > robot.min_base_height and z.min() > z[0] - 0.1, "the robot fell"

    def base_heights(self, t_from: float = 0.0) -> np.ndarray:
        return np.array([p[2] for s, (p, _) in sorted(self.seen.odom.items()) if s * 1e-9 >= t_from])

    def com_at_latest(self) -> np.ndarray:
        return self.seen.com[max(self.seen.com)]


ALL_EXITED_CLEANLY = {"task_manager": 0, "controller": 0, "sim_bridge": 0}  # Bringup.stop() of the three nodes
VIEWER_MESSAGES = ("visualization_msgs", "tf2_msgs")


_ON_DDS: dict[str, tuple[dict[str, str], str]] = {}  # test file -> (nodeid -> outcome, output) of its child


def here_or_on_dds(request, packages=VIEWER_MESSAGES) -> bool:
    """True when this test runs in this process. When this process is on rclpy and the sourced
    ROS 2 lacks `packages` (a minimal Jazzy without the viewers' messages), the test runs instead in
    a child pytest on the DDS backend, which generates every message itself; its failure fails the
    test here, and False is returned. One child per test file runs all of this session's tests of
    that file (one start-up and collection rather than one per test)."""
    import importlib.util

    from hrp_qp_control import ros

    if ros.backend.NAME != "rclpy" or all(importlib.util.find_spec(p) for p in packages):
        return True
    path = request.node.nodeid.split("::")[0]
    if path not in _ON_DDS:
        selected = [item.nodeid for item in request.session.items if item.nodeid.split("::")[0] == path]
        env = dict(os.environ, HRP_ROS_BACKEND="dds")
        argv = [sys.executable, "-m", "pytest", "-q", "-rA", "-p", "no:cacheprovider", *selected]
        done = subprocess.run(argv, env=env, cwd=request.config.rootpath, capture_output=True, text=True, timeout=1200)
        outcomes = {}
        for line in done.stdout.splitlines():  # the -rA summary: "PASSED nodeid", "FAILED nodeid - why"
            word, _, rest = line.partition(" ")
            if word in ("PASSED", "FAILED", "ERROR", "SKIPPED"):
                outcomes[rest.split(" - ")[0]] = word
        _ON_DDS[path] = (outcomes, done.stdout[-6000:] + done.stderr[-2000:])
    outcomes, output = _ON_DDS[path]
    assert outcomes.get(request.node.nodeid) == "PASSED", output
    return False
