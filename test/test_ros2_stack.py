"""Against a real ROS 2 Jazzy (sourced; `make ros2` unpacks the tarball, which `make test` sources): the `ros2` tools
as the client of our nodes on both backends, mixed graphs, the life cycle under signals, the type
hashes, and the README's colcon quick start. Skipped, with one reason, where no Jazzy is sourced."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hrp_qp_control.cli.launch import stop_with_parent
from hrp_qp_control.ros.middleware import dds_messages
from hrp_qp_control.ros.launch_support import child_env, node_commands, wait_for

from launch_fixtures import Bringup

REPO = Path(__file__).resolve().parents[1]
HRPQP = [sys.executable, "-c", "import sys; from hrp_qp_control.cli import main; sys.exit(main())"]
NODES = {"/sim_bridge", "/controller", "/task_manager"}
BAD_LINE = ("Traceback", "[ERROR]", "[FATAL]", "Failed to publish", "died")


def _jazzy_missing() -> str | None:
    try:
        import rclpy  # noqa: F401
    except ImportError:
        return "no ROS 2 Jazzy sourced (source its setup.bash, or `make ros2` with the tarball, then `make test`)"
    if shutil.which("ros2") is None or os.environ.get("ROS_DISTRO") != "jazzy":
        return "no ROS 2 Jazzy sourced (source its setup.bash, or `make ros2` with the tarball, then `make test`)"
    return None


pytestmark = [pytest.mark.integration, pytest.mark.skipif(_jazzy_missing() is not None, reason=str(_jazzy_missing()))]


CLI_WAIT = 180.0  # wall s for one `ros2` command; its start alone takes seconds on a loaded machine


def ros2(env, *args, timeout=CLI_WAIT) -> subprocess.CompletedProcess:
    return subprocess.run(["ros2", *args], env=env, capture_output=True, text=True, timeout=timeout)


def ros2_until(env, *args, expect, timeout=2 * CLI_WAIT) -> subprocess.CompletedProcess:
    """Run `ros2 ARGS` again until `expect(result)` holds; the last result. A parameter request can
    reach the node before the node's reply writer has matched the CLI's reader (discovery is slower
    under load): the reply is lost and the CLI waits for ever, so an attempt that hangs is retried."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            done = ros2(env, *args, timeout=max(1.0, min(60.0, deadline - time.monotonic())))
        except subprocess.TimeoutExpired as e:
            done = subprocess.CompletedProcess(e.cmd, -1, str(e.stdout or ""), f"timed out: {e}")
        if expect(done) or time.monotonic() > deadline:
            return done


_envs: list[dict] = []  # of this test: `ros2 topic echo/pub/hz` start a daemon per domain, stopped after it


def ros_env(discovery_range="LOCALHOST", **extra) -> dict:
    env = child_env(ROS_AUTOMATIC_DISCOVERY_RANGE=discovery_range, **extra)
    env.pop("CYCLONEDDS_URI", None)
    env.pop("HRP_ROS_BACKEND", None)
    _envs.append(env)
    return env


@pytest.fixture(autouse=True)
def stop_ros2_daemons():
    yield
    while _envs:
        stop_ros2_daemon(_envs.pop())


def stop_ros2_daemon(env) -> None:
    """`ros2 daemon stop` without a CLI start-up of its own (seconds on a loaded machine): the
    daemon's XML-RPC shutdown at its address (ros2cli.daemon: 127.0.0.1, port 11511 + domain id),
    then wait until it is gone; a refused connection is no daemon."""
    import xmlrpc.client

    url = f"http://127.0.0.1:{11511 + int(env.get('ROS_DOMAIN_ID', '0'))}/ros2cli/"

    def gone() -> bool:
        try:
            xmlrpc.client.ServerProxy(url).system.listMethods()
        except ConnectionRefusedError:
            return True
        return False

    if not gone():
        xmlrpc.client.ServerProxy(url, allow_none=True).system.shutdown()
        wait_for(gone, CLI_WAIT, interval=0.1, what=f"the ros2 daemon of domain {env.get('ROS_DOMAIN_ID')} to stop")


def start(argv, env, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, preexec_fn=stop_with_parent, **kw
    )


def node_list(env) -> set[str]:
    try:
        out = ros2(env, "node", "list", "--no-daemon", "--spin-time", "2")
    except subprocess.TimeoutExpired:  # polled: the next call may see them
        return set()
    return set(out.stdout.split())


def first_line_with(argv, env, text, timeout=CLI_WAIT) -> str:
    """Run a never-ending command (`ros2 topic hz`) until a line with `text`; that line."""
    proc = start(argv, env)
    try:
        return wait_for(
            lambda: next((l for l in iter(proc.stdout.readline, "") if text in l), "EOF"), timeout, what=text
        )
    finally:
        proc.kill()
        proc.wait()


def clean_exit(proc, timeout=CLI_WAIT) -> str:
    """Its output after it exits (asserted 0, without a traceback or an error line)."""
    out, _ = proc.communicate(timeout=timeout)
    bad = [line for line in out.splitlines() if any(b in line for b in BAD_LINE)]
    assert proc.returncode == 0 and not bad, f"exit {proc.returncode}, {bad}\n{out[-3000:]}"
    return out


def test_type_hashes_match_the_installed_jazzy():
    """Every type the DDS backend knows hashes as the installed Jazzy's rosidl output says
    (share/<pkg>/msg/<Name>.json), the types with `char` fields included."""
    prefixes = [Path(p) for p in os.environ["AMENT_PREFIX_PATH"].split(os.pathsep) if p]
    compared = {}
    for name in dds_messages.message_names():
        pkg, _, msg = name.split("/")
        found = next(
            (
                p / "share" / pkg / "msg" / f"{msg}.json"
                for p in prefixes
                if (p / "share" / pkg / "msg" / f"{msg}.json").exists()
            ),
            None,
        )
        if found is not None:
            hashes = json.loads(found.read_text())["type_hashes"]
            compared[name] = next(h["hash_string"] for h in hashes if h["type_name"] == name)
    assert len(compared) > 100
    for char_type in (
        "rmw_dds_common/msg/Gid",
        "rmw_dds_common/msg/ParticipantEntitiesInfo",
        "rmw_dds_common/msg/NodeEntitiesInfo",
        "std_msgs/msg/Char",
        "service_msgs/msg/ServiceEventInfo",
    ):
        assert char_type in compared
    wrong = {n: (dds_messages.type_hash(n), h) for n, h in compared.items() if dds_messages.type_hash(n) != h}
    assert not wrong


@pytest.mark.parametrize(
    "backend, discovery_range, ros_first",
    [
        ("dds", "LOCALHOST", False),
        ("dds", "LOCALHOST", True),
        ("dds", "SUBNET", False),
        ("dds", "SUBNET", True),
        ("rclpy", "LOCALHOST", False),
    ],
)
def test_a_plain_ros2_shell_sees_and_hears_the_nodes(backend, discovery_range, ros_first):
    """Same domain and range, nothing else configured on the ROS side, whichever starts first."""
    env = ros_env(discovery_range)
    echo = start(["ros2", "topic", "echo", "--once", "/clock", "rosgraph_msgs/msg/Clock"], env) if ros_first else None
    launch = start(HRPQP + ["launch"], dict(env, HRP_ROS_BACKEND=backend), start_new_session=True)
    try:
        wait_for(lambda: NODES <= node_list(env), CLI_WAIT, what="ros2 node list showing the three nodes")
        if echo is not None:
            out, _ = echo.communicate(timeout=CLI_WAIT)
            assert echo.returncode == 0 and "clock:" in out, out
        else:
            topics = ros2(env, "topic", "list", "-t", "--no-daemon").stdout
            assert "/floating_base/odom [nav_msgs/msg/Odometry]" in topics, topics
            odom = ros2(env, "topic", "echo", "--once", "/floating_base/odom", "nav_msgs/msg/Odometry")
            assert "child_frame_id: base_link" in odom.stdout, odom.stdout + odom.stderr
            assert "average rate:" in first_line_with(["ros2", "topic", "hz", "/clock"], env, "average rate:")
            goal = ros2(
                env,
                "topic",
                "pub",
                "--once",
                "-w",
                "1",
                "/task_manager/scenario",
                "std_msgs/msg/String",
                "{data: no_such_scenario}",
            )
            assert goal.returncode == 0, goal.stdout + goal.stderr
    finally:
        if echo is not None and echo.poll() is None:
            echo.kill()
        launch.send_signal(signal.SIGINT)
    out = clean_exit(launch)
    assert "exit codes: sim_bridge 0, controller 0, task_manager 0" in out
    if not ros_first:  # the task manager heard the goal of `ros2 topic pub`
        assert "goal rejected: " in out and "no_such_scenario" in out, out[-3000:]


@pytest.mark.parametrize("backend", ["dds", "rclpy"])
@pytest.mark.parametrize("robot", ["hrp5p_like", "talos", "file"])
def test_ros2_topic_echo_prints_the_robots_urdf(backend, robot, tmp_path):
    """`ros2 topic echo --once /robot_description` (latched) from a plain shell: a URDF pinocchio's
    loader reads, with the robot's joints; the packaged robots and one given as a file."""
    import pinocchio as pin
    import yaml

    from hrp_qp_control.robot.description import RobotDescription

    from small_humanoid import write_small_humanoid

    robot = str(write_small_humanoid(tmp_path)) if robot == "file" else robot
    env = ros_env()
    sim = start(
        [sys.executable, "-m", "sim_bridge.bridge_node", "--ros-args", "-p", f"robot:={robot}"],
        dict(env, HRP_ROS_BACKEND=backend),
        start_new_session=True,
    )
    try:
        echo = ros2(
            env,
            *("topic", "echo", "--once", "--full-length", "/robot_description", "std_msgs/msg/String"),
            *("--qos-durability", "transient_local", "--qos-reliability", "reliable"),
        )
    finally:
        sim.send_signal(signal.SIGINT)
    clean_exit(sim)
    assert echo.returncode == 0, echo.stdout[-2000:] + echo.stderr
    urdf = next(yaml.safe_load_all(echo.stdout))["data"]
    model = pin.buildModelFromXML(urdf, pin.JointModelFreeFlyer())
    assert {model.names[i] for i in range(2, model.njoints)} == set(RobotDescription.load(robot).joint_names)


@pytest.mark.parametrize("backend", ["rclpy", "dds"])
def test_hrpqp_launch_stops_cleanly_on_sigterm(backend):
    """SIGTERM to the launcher (SIGINT is in the test above, a terminal's Ctrl-C under `ros2 launch`
    in the workspace test): every node exits 0, no traceback, no error line."""
    env = ros_env(HRP_ROS_BACKEND=backend)
    launch = start(HRPQP + ["launch"], env, start_new_session=True)
    lines = []
    try:
        for line in launch.stdout:
            lines.append(line)
            if "running (lockstep)" in line:
                break
        wait_for(lambda: NODES <= node_list(env), CLI_WAIT, what="the three nodes")
    finally:
        launch.send_signal(signal.SIGTERM)
    out = "".join(lines) + clean_exit(launch)
    assert "exit codes: sim_bridge 0, controller 0, task_manager 0" in out
    assert out.count("stopped") >= 3  # every node said its last line


def param_get(env, node: str, name: str) -> subprocess.CompletedProcess:
    """`ros2 param get` until it answers with a value (retried while the reply is lost, ros2_until)."""
    return ros2_until(env, "param", "get", node, name, "--no-daemon", expect=lambda r: "value is:" in r.stdout)


def test_ros2_param_serves_the_rclpy_controller():
    env = ros_env(HRP_ROS_BACKEND="rclpy")
    ctl = start(
        [sys.executable, "-m", "hrp_qp_control.nodes.controller_node", "--ros-args", "-p", "integral.mode:=decoupled"],
        env,
    )
    try:
        wait_for(lambda: "/controller" in node_list(env), CLI_WAIT, what="/controller")
        listed = ros2_until(
            env, "param", "list", "/controller", "--no-daemon", expect=lambda r: "integral.mode" in r.stdout
        )
        assert "integral.mode" in listed.stdout.split(), listed.stdout + listed.stderr
        got = param_get(env, "/controller", "integral.mode")
        assert got.stdout.strip() == "String value is: decoupled", got.stdout + got.stderr
        put = ros2_until(
            env,
            *("param", "set", "/controller", "diagnostics_period", "0.2", "--no-daemon"),
            expect=lambda r: "Set parameter successful" in r.stdout,
        )
        assert "Set parameter successful" in put.stdout, put.stdout + put.stderr
        got = param_get(env, "/controller", "diagnostics_period")
        assert got.stdout.strip() == "Double value is: 0.2", got.stdout + got.stderr
    finally:
        ctl.send_signal(signal.SIGINT)
    clean_exit(ctl)


@pytest.mark.parametrize("sim_backend, mode", [("dds", "lockstep"), ("rclpy", "realtime")])
def test_mixed_graph_stands(sim_backend, mode):
    """The simulator on one backend, the controller and the task manager on the other."""
    other = {"dds": "rclpy", "rclpy": "dds"}[sim_backend]
    cmds = node_commands(realtime=mode == "realtime")
    cmds = {
        name: ["env", f"HRP_ROS_BACKEND={sim_backend if name == 'sim_bridge' else other}", *argv]
        for name, argv in cmds.items()
    }
    b = Bringup(cmds).start()
    try:
        b.wait_sim_time(1.5, 120.0)
        heights = b.base_heights(0.5)
        assert heights.min() > 0.6, heights.min()  # standing, not fallen
        assert b.wait_status(lambda s: s.get("phase") == "idle", 120.0, "task manager idle")
    finally:
        codes = b.stop()
    assert codes == {"task_manager": 0, "controller": 0, "sim_bridge": 0}, b.log_text()
    bad = [line for n in codes for line in b.log_lines(n) if any(x in line for x in BAD_LINE)]
    assert not bad, bad


@pytest.fixture(scope="module")
def colcon_ws(tmp_path_factory):
    """The README's quick start: clone into ws/src, `python -m colcon build` with the interpreter
    that has the dependencies (this venv), source the install."""
    ws = tmp_path_factory.mktemp("ros2_ws")
    files = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True).stdout.split()
    for rel in files:
        if (REPO / rel).is_file():
            (ws / "src/hrp_qp_control" / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / rel, ws / "src/hrp_qp_control" / rel)
    built = subprocess.run(
        [
            sys.executable,
            "-m",
            "colcon",
            "build",
            "--packages-select",
            "hrp_qp_control",
            "--event-handlers",
            "console_direct-",
        ],
        cwd=ws,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert built.returncode == 0, built.stdout[-2000:] + built.stderr[-2000:]
    return ws


def in_ws(ws, command: str) -> list[str]:
    return ["bash", "-c", f"source {ws}/install/setup.bash && exec {command}"]


def test_ros2_run_and_ros2_launch_from_the_workspace(colcon_ws):
    env = ros_env()
    helped = subprocess.run(
        in_ws(colcon_ws, "ros2 run hrp_qp_control controller --help"),
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert helped.returncode == 0 and "integral.mode" in helped.stdout, helped.stderr[-2000:]
    # Ctrl-C in the terminal of `ros2 launch`: SIGINT to the process group, each node gets it twice
    launch = start(in_ws(colcon_ws, "ros2 launch hrp_qp_control bringup.launch.py"), env, start_new_session=True)
    try:
        wait_for(lambda: NODES <= node_list(env), CLI_WAIT, what="the launched nodes")
        got = param_get(env, "/controller", "integral.mode")
        assert got.stdout.strip() == "String value is: passivity", got.stdout + got.stderr
    finally:
        os.killpg(launch.pid, signal.SIGINT)
    out, _ = launch.communicate(timeout=CLI_WAIT)
    assert launch.returncode == 0, out[-3000:]
    bad = [line for line in out.splitlines() if any(b in line for b in BAD_LINE)]
    assert not bad, bad
    for node in ("sim_bridge", "controller", "task_manager"):
        assert f"[{node}-" in out and "process has finished cleanly" in out, out[-3000:]


@pytest.mark.timeout(1200)
def test_colcon_test_and_test_result_report_our_tests(colcon_ws):
    """`colcon test` as a ROS user runs it, a tier chosen through --pytest-args: the layer rules
    (unit) and the launch test (one launch_testing item; here on rclpy alone, launch_test below runs
    both backends); `colcon test-result` reads them."""
    env = ros_env(HRP_LAUNCH_TEST_BACKENDS="rclpy")
    tested = subprocess.run(
        in_ws(
            colcon_ws,
            "python -m colcon test --packages-select hrp_qp_control --event-handlers console_direct- "
            "--pytest-args -k 'test_layers or test_bringup_launch'",
        ),
        cwd=colcon_ws,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert tested.returncode == 0, tested.stdout[-3000:] + tested.stderr[-3000:]
    result = subprocess.run(
        in_ws(colcon_ws, "python -m colcon test-result --verbose"),
        cwd=colcon_ws,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    layers = sum(1 for name in _test_names(colcon_ws) if "test_layers" in name)
    assert layers >= 3 and any("test_bringup_launch" in name for name in _test_names(colcon_ws))
    assert (
        result.returncode == 0 and f"Summary: {layers + 1} tests, 0 errors, 0 failures, 0 skipped" in result.stdout
    ), result.stdout + result.stderr


def _test_names(ws) -> list[str]:
    import xml.etree.ElementTree as ET

    tree = ET.parse(ws / "build/hrp_qp_control/pytest.xml")
    return [f"{case.get('classname')}.{case.get('name')}" for case in tree.iter("testcase")]


@pytest.mark.timeout(1200)
def test_launch_test_runs_the_packages_launch_tests(colcon_ws):
    """`launch_test` on the package's launch test: bringup.launch.py on each backend, green."""
    env = ros_env()
    test_file = colcon_ws / "src/hrp_qp_control/test/launch_tests/test_bringup_launch.py"
    done = subprocess.run(
        in_ws(colcon_ws, f"launch_test {test_file}"), env=env, capture_output=True, text=True, timeout=600
    )
    out = done.stdout + done.stderr
    assert done.returncode == 0, out[-4000:]
    for backend in ("rclpy", "dds"):
        assert f"test_stands_follows_a_com_goal_and_rejects_a_bad_one[{backend}]" in out and (
            f"test_every_process_exits_cleanly[{backend}]" in out
        ), out[-4000:]
    assert out.count("\nOK\n") == 4 and "FAILED" not in out, out[-4000:]


def test_the_launch_plugins_load_in_our_pytest(pytestconfig):
    """Jazzy's launch_testing, launch_testing_ros and launch_pytest plugins load in this suite's pytest
    (the test extra's pytest range is the one they accept), and ours collect as launch tests."""
    for plugin in ("launch_testing", "launch_ros", "launch_pytest"):
        assert pytestconfig.pluginmanager.has_plugin(plugin), plugin
    collected = subprocess.run(
        [sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider", "test/launch_tests"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert collected.returncode == 0, collected.stdout[-2000:] + collected.stderr[-2000:]
    assert "test/launch_tests/test_bringup_launch.py::test_bringup_launch" in collected.stdout, collected.stdout


def test_a_users_cyclone_config_naming_lo_is_merged_not_doubled():
    """A CYCLONEDDS_URI that already selects `lo` (a common loopback-only set-up): `hrpqp launch` on the
    DDS backend starts and stands, and a plain ROS 2 shell with the same environment lists its nodes."""
    from test_cyclone_user_config import LO

    env = dict(ros_env(), CYCLONEDDS_URI=LO)
    launch = start(HRPQP + ["launch"], dict(env, HRP_ROS_BACKEND="dds"), start_new_session=True)
    try:
        wait_for(lambda: NODES <= node_list(env), CLI_WAIT, what="ros2 node list showing the three nodes")
        com = ros2(env, "topic", "echo", "--once", "/controller/com", "geometry_msgs/msg/PointStamped")
        z = float(com.stdout.split("z:")[1].split()[0])
        assert 0.6 < z < 1.0, com.stdout  # the CoM at standing height
    finally:
        launch.send_signal(signal.SIGINT)
    out = clean_exit(launch)
    assert "exit codes: sim_bridge 0, controller 0, task_manager 0" in out
    assert "selected twice" not in out and "fell True" not in out
