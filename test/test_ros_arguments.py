"""--ros-args parsing, params files, topic name resolution and logger throttling (no middleware)."""

import pytest

from hrp_qp_control.ros.middleware import cyclone_config
from hrp_qp_control.ros import launch_support
from hrp_qp_control.ros.middleware.arguments import (
    RuleError,
    check_rules,
    flatten,
    parameter_overrides,
    parse_ros_args,
    split_ros_args,
)


def test_split_ros_args_blocks():
    ros, other = split_ros_args(
        ["prog", "--x", "--ros-args", "-p", "a:=1", "--", "tail", "--ros-args", "-r", "__ns:=/n"]
    )
    assert other == ["prog", "--x", "tail"]
    assert ros == ["-p", "a:=1", "-r", "__ns:=/n"]


def test_parse_values_as_yaml_and_remaps():
    args = parse_ros_args(
        [
            "p",
            "--ros-args",
            "-p",
            "f:=1.0",
            "-p",
            "i:=3",
            "-p",
            "b:=true",
            "-p",
            "s:=text",
            "-p",
            "l:=[1, 2]",
            "-p",
            "e:=''",
            "-r",
            "__ns:=robot",
            "-r",
            "__node:=ctl",
            "-r",
            "cmd:=/other",
            "--log-level",
            "warn",
        ]
    )
    values = dict(src for kind, src in args.param_sources)
    assert values == {"f": 1.0, "i": 3, "b": True, "s": "text", "l": [1, 2], "e": ""}
    assert type(values["f"]) is float and type(values["i"]) is int
    assert (args.namespace, args.node_name, args.remaps, args.log_level) == ("/robot", "ctl", {"cmd": "/other"}, "warn")


def test_unsupported_argument_is_an_error():
    with pytest.raises(ValueError):
        parse_ros_args(["--ros-args", "--enclave", "/x"])
    with pytest.raises(ValueError):
        parse_ros_args(["--ros-args", "-p", "no_separator"])


def test_a_rule_without_value_is_refused_as_rcl_does():
    # rcl: "Couldn't parse parameter override rule: '-p scenario:='"; we say it before any middleware
    with pytest.raises(RuleError, match=r"'scenario:=' has no value"):
        check_rules(["node", "--ros-args", "-p", "scenario:="])
    with pytest.raises(RuleError, match="has no name"):
        check_rules(["node", "--ros-args", "-r", ":=/x"])
    check_rules(["node", "--ros-args", "--enclave", "/e", "-p", "a:=''", "-r", "__ns:=/n"])  # rcl's to judge


def test_flatten_nested_dicts_to_dotted_names():
    assert flatten({"a": {"b": {"c": 1}, "d": [1, 2]}, "e": "x"}) == {"a.b.c": 1, "a.d": [1, 2], "e": "x"}


def test_params_file_node_patterns(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("""
/**:
  ros__parameters: {all: 1, shared: wildcard}
controller:
  ros__parameters: {root_only: 2}
/ns/*:
  ros__parameters: {one_level: 3}
/ns/controller:
  ros__parameters: {shared: exact, integral: {mode: passivity, lambda: 200.0}}
""")
    args = parse_ros_args(["--ros-args", "--params-file", str(f), "-p", "integral.mode:=none"])
    # -p applies to every node of the process
    assert parameter_overrides(args, "/controller") == {
        "all": 1,
        "shared": "wildcard",
        "root_only": 2,
        "integral.mode": "none",
    }
    assert parameter_overrides(args, "/ns/controller") == {
        "all": 1,
        "shared": "exact",
        "one_level": 3,
        "integral.mode": "none",
        "integral.lambda": 200.0,
    }
    assert parameter_overrides(args, "/ns/deeper/controller") == {
        "all": 1,
        "shared": "wildcard",
        "integral.mode": "none",
    }


def test_child_env_reserves_distinct_domains():
    a, b = launch_support.child_env(), launch_support.child_env()
    assert a["ROS_DOMAIN_ID"] != b["ROS_DOMAIN_ID"]
    assert a["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    config = cyclone_config.participant_config(a)
    assert "<AllowMulticast>false</AllowMulticast>" in config and '<Peer address="localhost"/>' in config


def test_cyclone_config_follows_rmw_cyclonedds_per_discovery_range():
    cfg = lambda **env: cyclone_config.participant_config(env)
    localhost = cfg(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_STATIC_PEERS="10.1.2.3;", CYCLONEDDS_URI="<x/>")
    assert '<NetworkInterface name="lo"/>' in localhost and "<AllowMulticast>false" in localhost
    assert '<Peer address="localhost"/><Peer address="10.1.2.3"/>' in localhost and localhost.endswith(",<x/>")
    for subnet in (cfg(), cfg(ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET")):  # unset is SUBNET in rcl
        assert "<MaxAutoParticipantIndex>32<" in subnet and "Multicast" not in subnet and "<Peers>" not in subnet
    assert "<Tag>ros_discovery_off_" in cfg(ROS_AUTOMATIC_DISCOVERY_RANGE="OFF", ROS_STATIC_PEERS="10.1.2.3")
    assert "10.1.2.3" not in cfg(ROS_AUTOMATIC_DISCOVERY_RANGE="OFF", ROS_STATIC_PEERS="10.1.2.3")
    assert cfg(ROS_AUTOMATIC_DISCOVERY_RANGE="SYSTEM_DEFAULT") is None
    assert '<Peer address="localhost"/>' in cfg(ROS_LOCALHOST_ONLY="1", ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET")


def test_logger_throttle_and_once(capsys):
    from hrp_qp_control.ros.middleware.dds_backend import Logger

    log = Logger("ns.node")
    for _ in range(5):
        log.warn("throttled", throttle_duration_sec=3600.0)
        log.info("once", once=True)
        log.info("skip first", skip_first=True)
    log.debug("hidden")
    lines = capsys.readouterr().err.splitlines()
    assert sum("throttled" in l for l in lines) == 1
    assert sum("]: once" in l for l in lines) == 1
    assert sum("skip first" in l for l in lines) == 4
    assert not any("hidden" in l for l in lines)
    assert lines[0].startswith("[WARN] [") and lines[0].endswith("] [ns.node]: throttled")


def test_declared_parameters_take_overrides_of_their_type_only(monkeypatch):
    from hrp_qp_control.ros.middleware import dds_backend

    for key, value in launch_support.child_env().items():
        monkeypatch.setenv(key, value)
    dds_backend.init(["prog", "--ros-args", "-p", "gain:=1", "-p", "rate:=200.0", "-p", "name:=x"])
    try:
        node = dds_backend.Node("typed")
        assert node.declare_parameter("rate", 100.0).value == 200.0
        assert node.declare_parameter("name", "").value == "x"
        assert node.declare_parameter("unset", 5).value == 5
        assert node.get_parameter("use_sim_time").value is False
        with pytest.raises(TypeError):
            node.declare_parameter("gain", 1.0)  # an int override for a double, refused as rclpy does
        with pytest.raises(KeyError):
            node.get_parameter("never_declared")
    finally:
        dds_backend.shutdown()


def test_stream_with_prefix_and_stop_process():
    import io
    import subprocess
    import sys

    code = (
        "import signal; signal.pthread_sigmask(signal.SIG_BLOCK, [signal.SIGINT]); print('one'); "
        "print('two', flush=True); signal.sigwait([signal.SIGINT])"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    sink = io.StringIO()
    pump = launch_support.stream_with_prefix(proc.stdout, "node_a", sink)
    launch_support.wait_for(lambda: sink.getvalue().count("\n") == 2, timeout=10, what="two lines")
    assert launch_support.stop_process(proc, timeout=10) == 0  # the child takes SIGINT and returns
    pump.join(timeout=10)
    assert sink.getvalue() == "[node_a] one\n[node_a] two\n"
