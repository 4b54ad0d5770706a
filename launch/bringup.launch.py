"""Bring up sim_bridge, controller and task_manager with the package's params files (ROS 2 Jazzy).

    ros2 launch hrp_qp_control bringup.launch.py [scenario:=lifting_feet] [mode:=passivity]
        [realtime:=false] [use_sim_time:=true] [gain_set:=b] [robot:=talos]

`mode` is the controller's integral mode (none | decoupled | passivity); `realtime:=true` runs the
simulator at wall-clock pace instead of lockstep; `robot` (a packaged robot or a robot file)
is the three nodes' `robot` parameter (default hrp5p_like). `hrpqp launch` starts the same processes without ROS.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

PACKAGE = "hrp_qp_control"


def generate_launch_description():
    scenario = LaunchConfiguration("scenario")
    gain_set = LaunchConfiguration("gain_set")
    integral_mode = LaunchConfiguration("mode")
    use_sim_time = ParameterValue(LaunchConfiguration("use_sim_time"), value_type=bool)
    robot = LaunchConfiguration("robot")
    sim_mode = PythonExpression(
        ["'realtime' if '", LaunchConfiguration("realtime"), "'.lower() == 'true' else 'lockstep'"]
    )

    def config(name):
        return PathJoinSubstitution([FindPackageShare(PACKAGE), "config", name])

    def node(executable, params_file, overrides):
        same_robot = {"robot": ParameterValue(robot, value_type=str)}  # one robot for the three nodes
        return Node(
            package=PACKAGE,
            executable=executable,
            name=executable,
            output="screen",
            emulate_tty=True,
            parameters=[config(params_file), {"use_sim_time": use_sim_time, **same_robot, **overrides}],
        )

    return LaunchDescription(
        [
            DeclareLaunchArgument("scenario", default_value="", description="scenario of config/scenarios ('' = hold)"),
            DeclareLaunchArgument("gain_set", default_value="", description="the scenario's gain set (bowing: a | b)"),
            DeclareLaunchArgument(
                "mode", default_value="passivity", description="integral mode: none | decoupled | passivity"
            ),
            DeclareLaunchArgument(
                "realtime", default_value="false", description="wall-clock simulation instead of lockstep"
            ),
            DeclareLaunchArgument(
                "robot",
                default_value="hrp5p_like",
                description="a packaged robot (hrp5p_like, talos, h1) or a robot file, for all three nodes",
            ),
            DeclareLaunchArgument(
                "use_sim_time", default_value="true", description="nodes follow the simulator's /clock"
            ),
            node(
                "sim_bridge",
                "sim_bridge.yaml",
                {"mode": ParameterValue(sim_mode, value_type=str), "wait_for_subscribers": 2},
            ),
            node(
                "controller",
                "controller.yaml",
                {
                    "mode": ParameterValue(sim_mode, value_type=str),
                    "integral.mode": ParameterValue(integral_mode, value_type=str),
                },
            ),
            node(
                "task_manager",
                "task_manager.yaml",
                {
                    "scenario": ParameterValue(scenario, value_type=str),
                    "gain_set": ParameterValue(gain_set, value_type=str),
                },
            ),
        ]
    )
