"""The ROS layer: one small rclpy-shaped API over real rclpy or a ROS-compatible Cyclone DDS backend.

Backend: real `rclpy` if importable, else `dds`; `HRP_ROS_BACKEND=rclpy|dds` forces one (BackendError
on first use if it names neither or rclpy cannot be imported).
Node code is written once against this module::

    from hrp_qp_control import ros

    def main(argv=None):
        ros.init(argv)                         # parses --ros-args; SIGINT/SIGTERM -> spin returns
        try:
            node = ros.Node("controller")      # rclpy.node.Node or the DDS look-alike
            JointState = ros.msgs.get("sensor_msgs/msg/JointState")
            pub = node.create_publisher(JointState, "/joint_commands", ros.QOS_STATE)
            node.create_subscription(JointState, "/joint_states", on_state, ros.QOS_STATE)
            node.create_timer(0.005, tick)      # on ROS time (sim time when use_sim_time)
            gain = node.declare_parameter("integral.mode", "passivity").value
            node.get_logger().warn("late", throttle_duration_sec=1.0)
            ros.spin(node)
        finally:
            ros.shutdown()
        return 0

Only this package imports rclpy or cyclonedds.
"""

from __future__ import annotations

import os
from types import SimpleNamespace

from .middleware import profiles


class BackendError(Exception):
    """HRP_ROS_BACKEND asks for a backend that cannot be used: the user's configuration, not a bug,
    so executables report it in one line."""


def _select():
    forced = os.environ.get("HRP_ROS_BACKEND", "").strip().lower()
    if forced not in ("", "rclpy", "dds"):
        raise BackendError(f"HRP_ROS_BACKEND must be 'rclpy' or 'dds', not {forced!r}")
    if forced != "dds":
        try:
            from .middleware import rclpy_backend

            return rclpy_backend
        except ImportError as e:
            if forced == "rclpy":
                raise BackendError(
                    f"HRP_ROS_BACKEND=rclpy but rclpy cannot be imported ({e}): source a ROS 2 "
                    "Jazzy setup, or unset HRP_ROS_BACKEND for the DDS backend"
                ) from e
    from .middleware import dds_backend

    return dds_backend


# Chosen on first use (module __getattr__), so that modules of this package that need only the
# message definitions (e.g. mcap_log) never load a middleware.
_FROM_BACKEND = (
    "Node",
    "Time",
    "init",
    "ok",
    "shutdown",
    "create_node",
    "spin",
    "spin_once",
    "spin_until",
    "create_draining_subscription",
    "create_codec_publisher",
    "create_codec_subscription",
    "codec_message",
    "create_wire_publisher",
    "create_wire_subscription",
    "remove_ros_args",
    "QOS_STATE",
    "QOS_CLOCK",
    "QOS_LATCHED",
    "qos_of",
    "CONFIG_ERRORS",
)
QosSpec = profiles.QosSpec


def __getattr__(name: str):
    if name not in _FROM_BACKEND and name not in ("backend", "BACKEND", "msgs"):
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")  # e.g. a submodule not yet imported
    if "backend" not in globals():
        globals()["backend"] = _select()
    b = globals()["backend"]
    if name == "backend":
        return b
    if name == "BACKEND":
        value = b.NAME
    elif name == "msgs":  # msgs.get("sensor_msgs/msg/JointState"): the rclpy class or the generated DDS class
        value = SimpleNamespace(get=b.message)
    else:
        value = getattr(b, name)
    globals()[name] = value
    return value
