"""Two processes over real DDS on loopback (own ROS_DOMAIN_ID): the DDS backend end to end.

The file is also the child program: `python test_ros_pubsub.py talker|driver --ros-args ...`.
- talker: the node under test. Namespace from `-r __ns:=`, parameters from a params file and
  `-p` overrides, use_sim_time; publishes N numbers reliably on its relative topic `chatter`, its
  parameters on a latched topic, and from a 10 ms timer its ROS time on `ticks`; spins until SIGINT.
- driver: plays the simulator clock in lockstep (publishes /clock step k after tick k-1 came
  back), collects chatter, params, what the wire says about the talker's writer, and the node
  names in ros_discovery_info; prints one JSON report.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from hrp_qp_control.ros.launch_support import child_env, stop_process

pytestmark = pytest.mark.integration

HERE = Path(__file__).resolve()
N_MESSAGES = 200
TICK_NS = 10_000_000
N_TICKS = 20
PARAMS_YAML = """
/**:
  ros__parameters:
    label: from_wildcard
    gains:
      kp: 1.5
      kd: 0.5
/robot/talker:
  ros__parameters:
    count: 3
    label: from_file
"""


def talker(argv):
    from hrp_qp_control import ros

    ros.init(argv)
    try:
        node = ros.Node("talker")
        Int64, String = ros.msgs.get("std_msgs/msg/Int64"), ros.msgs.get("std_msgs/msg/String")
        params = {
            name: node.declare_parameter(name, default).value
            for name, default in [("label", ""), ("count", 0), ("gains.kp", 0.0), ("gains.kd", 0.0), ("mode", "none")]
        }
        params["use_sim_time"] = node.get_parameter("use_sim_time").value
        node.create_publisher(String, "params", ros.QOS_LATCHED).publish(String(data=json.dumps(params)))
        deep = ros.QosSpec(reliable=True, depth=N_MESSAGES)
        chatter = node.create_publisher(Int64, "chatter", ros.qos_of(deep))
        ticks = node.create_publisher(Int64, "ticks", ros.QOS_STATE)
        node.create_timer(TICK_NS / 1e9, lambda: ticks.publish(Int64(data=node.get_clock().now().nanoseconds)))
        ros.spin_until(node, lambda: chatter.get_subscription_count() > 0, 120.0)
        for i in range(N_MESSAGES):
            chatter.publish(Int64(data=i))
        node.get_logger().info("published")
        ros.spin(node)
    finally:
        ros.shutdown()
    return 0


def driver(argv):
    from hrp_qp_control import ros
    from hrp_qp_control.ros.middleware import dds_backend

    ros.init(argv)
    node = ros.Node("driver")
    Int64, String = ros.msgs.get("std_msgs/msg/Int64"), ros.msgs.get("std_msgs/msg/String")
    Clock = ros.msgs.get("rosgraph_msgs/msg/Clock")
    got, ticks, params = [], [], []
    deep = ros.QosSpec(reliable=True, depth=N_MESSAGES)
    chatter = node.create_subscription(Int64, "/robot/chatter", lambda m: got.append(m.data), deep)
    node.create_subscription(Int64, "/robot/ticks", lambda m: ticks.append(m.data), ros.QOS_STATE)
    node.create_subscription(String, "/robot/params", lambda m: params.append(json.loads(m.data)), ros.QOS_LATCHED)
    clock = node.create_publisher(Clock, "/clock", ros.QOS_CLOCK)
    graph = dds_backend.GraphListener(dds_backend.context())
    report = {}
    ros.spin_until(node, lambda: clock.get_subscription_count() > 0, 120.0)
    for k in range(1, N_TICKS + 1):
        for _ in range(50):  # /clock is best effort: resend a step until its tick comes back
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(k * TICK_NS, 1_000_000_000)
            clock.publish(msg)
            if ros.spin_until(node, lambda k=k: ticks and ticks[-1] >= k * TICK_NS, 0.2):
                break
    ros.spin_until(node, lambda: len(got) >= N_MESSAGES and params and "/robot/talker" in graph.node_names(), 120.0)
    report.update(
        got=got,
        ticks=ticks,
        params=params[-1] if params else None,
        wire=chatter.matched_publications(),
        nodes=sorted(graph.node_names()),
        graph={gid: nodes for gid, nodes in graph.update().items()},
        clock_readers=clock.matched_subscriptions(),
    )
    print(json.dumps(report), flush=True)
    ros.shutdown()
    return 0


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    params_file = tmp_path_factory.mktemp("params") / "talker.yaml"
    params_file.write_text(PARAMS_YAML)
    env = child_env(HRP_ROS_BACKEND="dds")
    talker_cmd = [
        sys.executable,
        str(HERE),
        "talker",
        "--ros-args",
        "-r",
        "__ns:=/robot",
        "--params-file",
        str(params_file),
        "-p",
        "mode:=passivity",
        "-p",
        "count:=7",
        "-p",
        "use_sim_time:=true",
    ]
    talker_proc = subprocess.Popen(talker_cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        out = subprocess.run(
            [sys.executable, str(HERE), "driver"], env=env, capture_output=True, text=True, timeout=120
        )
        assert out.returncode == 0, out.stderr
        report = json.loads(out.stdout.strip().splitlines()[-1])
        report["talker_rc"] = stop_process(talker_proc, timeout=20)
        report["talker_err"] = talker_proc.stderr.read()
    finally:
        stop_process(talker_proc)
    return report


def test_reliable_delivery_in_order(run):
    assert run["got"] == list(range(N_MESSAGES))


def test_parameters_from_file_wildcard_and_overrides(run):
    assert run["params"] == {
        "label": "from_file",  # the node's own section wins over /** (later in the file)
        "count": 7,  # -p after --params-file wins
        "gains.kp": 1.5,  # nested YAML -> dotted name, from the /** section
        "gains.kd": 0.5,
        "mode": "passivity",
        "use_sim_time": True,
    }


def test_namespace_remap_visible_in_topic_names(run):
    assert [w["topic"] for w in run["wire"]] == ["rt/robot/chatter"]
    assert "/robot/talker" in run["nodes"] and "/driver" in run["nodes"]


def test_discovery_info_gids_are_the_dds_guids(run):
    (writer,) = run["wire"]
    talker_nodes = run["graph"][writer["participant"]]  # keyed by the participant's GUID
    ((ns, name, readers, writers),) = talker_nodes
    assert (ns, name) == ("/robot", "talker")
    assert writer["gid"] in writers and len(writers) == 3  # params, chatter, ticks
    assert len(readers) == 1  # /clock (use_sim_time)
    (clock_reader,) = run["clock_readers"]
    assert clock_reader["gid"] in readers


def test_wire_type_name_and_typehash(run):
    from hrp_qp_control.ros.middleware import dds_messages

    (writer,) = run["wire"]
    assert writer["type"] == "std_msgs::msg::dds_::Int64_"
    assert writer["user_data"] == f"typehash={dds_messages.type_hash('std_msgs/msg/Int64')};"
    (clock_reader,) = run["clock_readers"]
    assert clock_reader["topic"] == "rt/clock" and clock_reader["type"] == "rosgraph_msgs::msg::dds_::Clock_"


def test_timer_follows_clock_with_use_sim_time(run):
    # one tick per 10 ms of /clock, stamped with the sim time (not wall time)
    assert run["ticks"] == [k * TICK_NS for k in range(1, N_TICKS + 1)]


def test_sigint_exits_zero_with_node_prefixed_logs(run):
    assert run["talker_rc"] == 0, run["talker_err"]
    assert "[INFO]" in run["talker_err"] and "[robot.talker]: published" in run["talker_err"]


if __name__ == "__main__":
    role = sys.argv[1]
    sys.exit({"talker": talker, "driver": driver}[role](sys.argv))
