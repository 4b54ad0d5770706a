"""bringup.launch.py's viewer arguments, evaluated by ROS 2's `launch` (a sourced Jazzy) without
starting anything: `robot_state_publisher:=true` adds robot_state_publisher with the robot's URDF as
its `robot_description` and turns the simulator's own tree off (`robot_model` false); `rviz:=true`
adds RViz on the package's view; neither by default. robot_state_publisher and RViz themselves are
not needed (their packages are only looked up when the launch runs)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
import yaml

pytest.importorskip("launch_ros", reason="needs a sourced ROS 2 Jazzy (launch, launch_ros)")

from launch import LaunchContext  # noqa: E402
from launch.actions import DeclareLaunchArgument, OpaqueFunction  # noqa: E402
from launch.utilities import perform_substitutions  # noqa: E402
from launch_ros.actions import Node  # noqa: E402

from hrp_qp_control.robot.description import RobotDescription  # noqa: E402
from hrp_qp_control.robot.urdf import urdf_of  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.integration


@pytest.fixture
def share(tmp_path, monkeypatch):
    """An ament prefix where FindPackageShare finds this package (its config files only)."""
    (tmp_path / "share/ament_index/resource_index/packages").mkdir(parents=True)
    (tmp_path / "share/ament_index/resource_index/packages/hrp_qp_control").touch()
    (tmp_path / "share/hrp_qp_control").mkdir()
    (tmp_path / "share/hrp_qp_control/config").symlink_to(REPO / "config")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path))
    return tmp_path


def _launch(**arguments):
    """The launch's nodes, their parameters substituted: executable -> (Node, parameters dict)."""
    spec = importlib.util.spec_from_file_location("bringup", REPO / "launch" / "bringup.launch.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    context = LaunchContext()
    context.launch_configurations.update(arguments)
    nodes = []
    for entity in module.generate_launch_description().entities:
        if isinstance(entity, DeclareLaunchArgument):
            entity.visit(context)  # its default where not given
        elif isinstance(entity, OpaqueFunction):
            nodes += entity.visit(context) or []
        elif isinstance(entity, Node):
            nodes.append(entity)
    out = {}
    for node in nodes:
        node._perform_substitutions(context)
        params = {}
        for path, _ in node._Node__expanded_parameter_arguments:
            for section in yaml.safe_load(Path(path).read_text()).values():
                params.update(section["ros__parameters"])
        out[node.node_executable] = (node, params)
    return out


def test_by_default_the_simulator_publishes_the_tree_and_no_viewer_starts(share):
    nodes = _launch()
    assert set(nodes) == {"sim_bridge", "controller", "task_manager"}
    assert nodes["sim_bridge"][1]["robot_model"] is True


@pytest.mark.parametrize("robot", ["hrp5p_like", "talos"])
def test_robot_state_publisher_gets_the_robots_urdf_and_the_simulator_stops_its_tree(share, robot):
    nodes = _launch(robot_state_publisher="true", robot=robot)
    rsp, params = nodes["robot_state_publisher"]
    assert rsp.node_package == "robot_state_publisher"
    assert params["robot_description"] == urdf_of(RobotDescription.load(robot))
    assert params["use_sim_time"] is True
    assert nodes["sim_bridge"][1]["robot_model"] is False
    assert "rviz2" not in nodes


def test_rviz_opens_the_packages_view(share):
    nodes = _launch(rviz="true", use_sim_time="false")
    rviz, params = nodes["rviz2"]
    assert rviz.node_package == "rviz2" and params["use_sim_time"] is False
    context = LaunchContext()
    args = [perform_substitutions(context, a) for a in rviz.cmd[1:]]  # [0]: rviz2's executable, not installed
    assert args[:2] == ["-d", str(share / "share/hrp_qp_control/rviz/hrp_qp_control.rviz")], args
    assert "robot_state_publisher" not in nodes and nodes["sim_bridge"][1]["robot_model"] is True
