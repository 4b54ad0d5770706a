"""ROS 2 Jazzy message classes for the DDS backend, generated from rosbags' typestore.

Each ROS type `pkg/msg/Name` becomes a cyclonedds `IdlStruct` with the DDS type name
`pkg::msg::dds_::Name_` (what rmw_cyclonedds_cpp registers), the ROS field names and order,
XCDR1 encoding (`@cdrv0`, final extensibility: plain CDR as rmw_cyclonedds sends it), ROS
defaults (zeros, empty strings and sequences) and the message constants as class attributes,
so node code reads and writes fields exactly as with the rclpy classes.
"""

from __future__ import annotations

import dataclasses
import functools
import threading
from typing import Any, cast

from cyclonedds.idl import IdlMeta, IdlStruct, types
from cyclonedds.idl._support import Endianness
from cyclonedds.idl.annotations import cdrv0
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.base import Nodetype

from . import cdr

# ROS IDL primitive -> cyclonedds type. ROS `char` is IDL uint8, ROS `byte` is IDL octet.
_BASE = {
    "bool": bool,
    "byte": types.byte,
    "char": types.uint8,
    "int8": types.int8,
    "uint8": types.uint8,
    "int16": types.int16,
    "uint16": types.uint16,
    "int32": types.int32,
    "uint32": types.uint32,
    "int64": types.int64,
    "uint64": types.uint64,
    "float32": types.float32,
    "float64": types.float64,
}
_ZERO = {"bool": False, "float32": 0.0, "float64": 0.0}

_lock = threading.RLock()


@functools.cache
def typestore():
    return get_typestore(Stores.ROS2_JAZZY)


def dds_type_name(ros_type: str) -> str:
    """`pkg/msg/Name` -> `pkg::msg::dds_::Name_` (rmw_cyclonedds_cpp's naming)."""
    pkg, kind, name = ros_type.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


def ros_type_name(dds_name: str) -> str:
    """Inverse of `dds_type_name`."""
    pkg, kind, _, name = dds_name.split("::")
    return f"{pkg}/{kind}/{name.removesuffix('_')}"


def type_hash(ros_type: str) -> str:
    """RIHS01 type hash as ROS 2 Jazzy puts it in endpoint USER_DATA.

    Jazzy hashes the type description of the message's IDL, where a `.msg` `char` is `uint8`
    (rosidl_adapter's mapping); rosbags hashes it as CHAR, so `char` fields are hashed as uint8.
    """
    return _hashing_typestore().hash_rihs01(ros_type)


def _char_as_uint8(desc):
    kind, rest = desc
    if kind == Nodetype.BASE:
        return (kind, ("uint8", rest[1])) if rest[0] == "char" else desc
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        return (kind, (_char_as_uint8(rest[0]), rest[1]))
    return desc


@functools.cache
def _hashing_typestore():
    store = get_typestore(Stores.EMPTY)
    store.register(
        {
            name: (consts, [(f, _char_as_uint8(d)) for f, d in fields])
            for name, (consts, fields) in typestore().fielddefs.items()
        }
    )
    return store


def message_names() -> list[str]:
    return sorted(n for n in typestore().fielddefs if "/msg/" in n)


def _field_type(desc):
    kind, rest = desc
    if kind == Nodetype.BASE:
        name, bound = rest
        if name == "string":
            return types.bounded_str[bound] if bound else str
        return _BASE[name]
    if kind == Nodetype.NAME:
        return get(rest)
    if kind == Nodetype.ARRAY:
        sub, length = rest
        return types.array[_field_type(sub), length]
    if kind == Nodetype.SEQUENCE:
        sub, bound = rest
        return types.sequence[_field_type(sub), bound] if bound else types.sequence[_field_type(sub)]
    raise TypeError(f"unsupported field description {desc!r}")


def _default(desc):
    """A dataclass field default matching the rclpy class's default value."""
    kind, rest = desc
    if kind == Nodetype.BASE:
        name, _ = rest
        return dataclasses.field(default="" if name == "string" else _ZERO.get(name, 0))
    if kind == Nodetype.NAME:
        return dataclasses.field(default_factory=get(rest))
    if kind == Nodetype.ARRAY:
        sub, length = rest
        element = _default(sub)
        if element.default_factory is not dataclasses.MISSING:
            factory = element.default_factory
            return dataclasses.field(default_factory=lambda: [factory() for _ in range(length)])
        value = element.default
        return dataclasses.field(default_factory=lambda: [value] * length)
    return dataclasses.field(default_factory=list)


def get(ros_type: str) -> type[IdlStruct]:
    """The generated class of `pkg/msg/Name` (built once, with its nested types)."""
    with _lock:
        return _build(ros_type)


def wire_class(ros_type: str) -> type[IdlStruct]:
    """`ros_type`'s DDS type (the same name and type information as `get`'s class) whose instances
    only carry their CDR bytes, `wire`: published as they are and taken without decoding, for the
    topics whose messages the package encodes and decodes itself (trajectory_wire)."""
    with _lock:
        return _build(ros_type, wire=True)


@functools.cache
def _build(ros_type: str, wire: bool = False) -> type[IdlStruct]:
    try:
        consts, fields = typestore().fielddefs[ros_type]
    except KeyError:
        raise KeyError(f"unknown message type {ros_type!r} (not in the ROS 2 Jazzy typestore)") from None
    class_name = ros_type.rsplit("/", 1)[1]
    # cyclonedds types these as `Mapping` and `IdlMeta`; at run time the namespace is the plain
    # dict `type.__prepare__` returns and the metaclass call makes a subclass of IdlStruct.
    namespace = cast(dict[str, Any], IdlMeta.__prepare__(class_name, (IdlStruct,), typename=dds_type_name(ros_type)))
    for name, desc in fields:
        namespace["__annotations__"][name] = _field_type(desc)
        namespace[name] = _default(desc)
    namespace["serialize"] = _wire_serialize if wire else _fast_serialize
    namespace["deserialize"] = classmethod(_wire_deserialize if wire else _fast_deserialize)
    namespace["__ros_type__"] = ros_type
    namespace["__wire__"] = wire
    namespace["__ros_fields__"] = tuple(name for name, _ in fields)
    struct = cast(type[IdlStruct], IdlMeta(class_name, (IdlStruct,), namespace))
    cls = dataclasses.dataclass(cdrv0(struct))
    for name, _, value in consts:
        setattr(cls, name, value)
    return cls


# The generated codec (hrp_qp_control.ros.middleware.cdr) for little-endian XCDR1, the only encoding we
# write and what ROS 2 hosts send; cyclonedds' generic machine for anything else.


def _fast_serialize(self, buffer=None, endianness=None, use_version_2=None) -> bytes:
    if use_version_2 or buffer is not None or (endianness or Endianness.native()) != Endianness.Little:
        return IdlStruct.serialize(self, buffer=buffer, endianness=endianness, use_version_2=use_version_2)
    out = bytearray(cdr.HEADER)
    cdr.serializer(self.__ros_type__, typestore().fielddefs, get)(self, out)
    return bytes(out)


def _fast_deserialize(cls, data, has_header: bool = True, use_version_2=None):
    if has_header and data[:2] == cdr.HEADER[:2]:
        return cdr.deserializer(cls.__ros_type__, typestore().fielddefs, get)(data, 4)[0]
    return cls.__idl__.deserialize(data, has_header=has_header, use_version_2=use_version_2)


def _wire_serialize(self, buffer=None, endianness=None, use_version_2=None) -> bytes:
    return self.wire


def _wire_deserialize(cls, data, has_header: bool = True, use_version_2=None):
    sample = cls()
    sample.wire = bytes(data)
    return sample
