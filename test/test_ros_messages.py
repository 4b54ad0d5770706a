"""Generated DDS message classes: bytes equal rosbags' CDR reference for every Jazzy message type."""

import numpy as np
import pytest
from rosbags.typesys.base import Nodetype

from hrp_qp_control.ros.middleware import dds_messages as dm
from hrp_qp_control.ros.conversions import message_to_dict

TS = dm.typestore()
COMMON_INTERFACES = {
    "builtin_interfaces",
    "std_msgs",
    "geometry_msgs",
    "sensor_msgs",
    "nav_msgs",
    "trajectory_msgs",
    "diagnostic_msgs",
    "rosgraph_msgs",
    "actionlib_msgs",
    "shape_msgs",
    "stereo_msgs",
    "visualization_msgs",
}
NUMPY = {
    "bool": np.bool_,
    "byte": np.uint8,
    "char": np.uint8,
    "int8": np.int8,
    "uint8": np.uint8,
    "int16": np.int16,
    "uint16": np.uint16,
    "int32": np.int32,
    "uint32": np.uint32,
    "int64": np.int64,
    "uint64": np.uint64,
    "float32": np.float32,
    "float64": np.float64,
}


def _value(desc, seed, seq_len):
    """A deterministic, non-trivial value for one field (strings of varying length, odd floats)."""
    kind, rest = desc
    if kind == Nodetype.BASE:
        name, bound = rest
        if name == "string":
            text = "é" * (seed % 3) + "x" * (seed % 7)
            return text[: bound or None]
        if name == "bool":
            return seed % 2 == 1
        if name.startswith("float"):
            return seed + 0.25
        return (seed * 37) % 120 - (60 if name.startswith("int") else 0)
    if kind == Nodetype.NAME:
        return _fill(rest, seed, seq_len)
    sub, length = rest
    if kind == Nodetype.SEQUENCE:
        length = min(length or seq_len, seq_len)
    return [_value(sub, seed + i, seq_len) for i in range(length)]


def _fill(ros_type, seed, seq_len):
    return {n: _value(d, seed + 3 * i, seq_len) for i, (n, d) in enumerate(TS.fielddefs[ros_type][1])}


def _to_rosbags(ros_type, values):
    def conv(desc, x):
        kind, rest = desc
        if kind == Nodetype.BASE:
            return x
        if kind == Nodetype.NAME:
            return _to_rosbags(rest, x)
        sub = rest[0]
        if sub[0] == Nodetype.BASE and sub[1][0] != "string":
            return np.array(x, dtype=NUMPY[sub[1][0]])
        return [conv(sub, e) for e in x]

    fields = TS.fielddefs[ros_type][1]
    return TS.types[ros_type](**{n: conv(d, values[n]) for n, d in fields})


def _to_dds(ros_type, values):
    def conv(desc, x):
        kind, rest = desc
        if kind == Nodetype.BASE:
            return x
        if kind == Nodetype.NAME:
            return _to_dds(rest, x)
        return [conv(rest[0], e) for e in x]

    fields = TS.fielddefs[ros_type][1]
    return dm.get(ros_type)(**{n: conv(d, values[n]) for n, d in fields})


def test_typestore_covers_common_interfaces():
    packages = {name.split("/")[0] for name in dm.message_names()}
    assert COMMON_INTERFACES <= packages


@pytest.mark.parametrize("ros_type", dm.message_names())
@pytest.mark.parametrize("seed,seq_len", [(1, 0), (2, 3), (5, 1)])
def test_serialized_bytes_equal_rosbags(ros_type, seed, seq_len):
    values = _fill(ros_type, seed, seq_len)
    reference = bytes(TS.serialize_cdr(_to_rosbags(ros_type, values), ros_type))
    msg = _to_dds(ros_type, values)
    assert msg.serialize() == reference  # the generated codec
    assert msg.__idl__.serialize(msg, use_version_2=False) == reference  # cyclonedds' own machine
    # reading the reference bytes back gives the same message, with both decoders
    cls = dm.get(ros_type)
    expected = message_to_dict(msg)
    assert message_to_dict(cls.deserialize(reference)) == expected
    assert message_to_dict(cls.__idl__.deserialize(reference)) == expected


def test_names_defaults_and_constants():
    js = dm.get("sensor_msgs/msg/JointState")
    assert js.__idl_typename__ == "sensor_msgs::msg::dds_::JointState_"
    assert dm.ros_type_name(js.__idl_typename__) == "sensor_msgs/msg/JointState"
    msg = js()
    assert msg.name == [] and msg.header.frame_id == "" and msg.header.stamp.sec == 0
    assert js().position is not msg.position  # no shared mutable defaults
    marker = dm.get("visualization_msgs/msg/Marker")
    assert (marker.ARROW, marker.ADD, marker.DELETEALL) == (0, 0, 3)
    assert len(dm.get("rmw_dds_common/msg/Gid")().data) == 16
    assert dm.type_hash("std_msgs/msg/String").startswith("RIHS01_")


def test_fixed_array_of_wrong_length_is_refused():
    odom = dm.get("nav_msgs/msg/Odometry")()
    odom.pose.covariance = [0.0] * 35
    with pytest.raises(ValueError, match="36"):
        odom.serialize()


def test_numpy_arrays_serialize_like_lists():
    js = dm.get("sensor_msgs/msg/JointState")
    a = js(name=["a", "b"], position=np.array([1.0, -2.5]), effort=np.arange(2.0))
    b = js(name=["a", "b"], position=[1.0, -2.5], effort=[0.0, 1.0])
    assert a.serialize() == b.serialize()
