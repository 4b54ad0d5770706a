"""Fast little-endian XCDR1 (plain CDR) codec generated per message type from rosbags' definitions.

cyclonedds-python's generic serializer walks the type at run time (~70 us for a 35-joint
JointState); this module writes one Python function per type instead, with nested structs
inlined and consecutive primitives packed by a single precompiled `struct` call (~10 us).
The wire format is the one rmw_cyclonedds_cpp and rosbags use: each primitive aligned to its
size (at most 8) counted from the end of the 4-byte encapsulation header, strings as uint32
length (with the NUL) + bytes + NUL, sequences as a uint32 count + elements, arrays as elements.
"""

from __future__ import annotations

import struct
from array import array
from collections.abc import Callable, Mapping
from typing import Any

from rosbags.typesys.base import Nodetype

# ROS primitive -> (struct code, size)
PRIMITIVES = {
    "bool": ("?", 1),
    "byte": ("B", 1),
    "char": ("B", 1),
    "int8": ("b", 1),
    "uint8": ("B", 1),
    "int16": ("h", 2),
    "uint16": ("H", 2),
    "int32": ("i", 4),
    "uint32": ("I", 4),
    "int64": ("q", 8),
    "uint64": ("Q", 8),
    "float32": ("f", 4),
    "float64": ("d", 8),
}
# struct code -> array typecode with the same size on every platform we run on
_ARRAY_CODE = {
    "?": "B",
    "B": "B",
    "b": "b",
    "h": "h",
    "H": "H",
    "i": "i",
    "I": "I",
    "q": "q",
    "Q": "Q",
    "f": "f",
    "d": "d",
}
HEADER = b"\x00\x01\x00\x00"  # CDR_LE, options 0
_STAMP = struct.Struct("<iI")  # builtin_interfaces/Time: sec, nanosec


def header_stamp_ns(data: bytes) -> int | None:
    """The stamp (ns) of a message that starts with a std_msgs/Header, from its CDR bytes (the
    encapsulation header included); None when too short."""
    if len(data) < 12:
        return None
    sec, nanosec = _STAMP.unpack_from(data, 4)
    return sec * 1_000_000_000 + nanosec


FieldDefs = Mapping[str, Any]  # rosbags' typestore.fielddefs: ROS type -> (constants, fields)
GetClass = Callable[[str], type]  # ROS type -> its message class
SerializeInto = Callable[[Any, bytearray], None]
DeserializeFrom = Callable[[Any, int], tuple[Any, int]]


def _pad(n: int) -> str:
    return f"((4 - len(out)) % {n})" if n > 1 else "0"


class _Writer:
    """Collects the generated statements of one type's serializer / deserializer."""

    def __init__(self, fielddefs, get_class):
        self.fielddefs = fielddefs
        self.get_class = get_class
        self.env = {"struct": struct, "array": array}
        self.counter = 0

    def name(self, prefix, value):
        self.counter += 1
        key = f"{prefix}{self.counter}"
        self.env[key] = value
        return key

    # ---- flattening ------------------------------------------------------------------------

    def leaves(self, ros_type, path):
        """Fields of `ros_type` with nested structs inlined: (access path, description)."""
        for fname, desc in self.fielddefs[ros_type][1]:
            if desc[0] == Nodetype.NAME:
                yield from self.leaves(desc[1], f"{path}.{fname}")
            else:
                yield f"{path}.{fname}", desc


def _is_primitive(desc):
    return desc[0] == Nodetype.BASE and desc[1][0] != "string"


def _runs(leaves):
    """Group consecutive primitives whose offsets are fixed once the run's first one is aligned."""
    run = []
    for path, desc in leaves:
        if _is_primitive(desc):
            code, size = PRIMITIVES[desc[1][0]]
            if run and size <= run[0][2]:
                run.append((path, code, size))
                continue
            if run:
                yield "run", run
            run = [(path, code, size)]
        else:
            if run:
                yield "run", run
                run = []
            yield "field", (path, desc)
    if run:
        yield "run", run


def _run_format(run):
    fmt, offset = "<", 0
    for _, code, size in run:
        pad = (-offset) % size
        fmt += "x" * pad + code
        offset += pad + size
    return fmt


def build_serializer(ros_type: str, fielddefs: FieldDefs, get_class: GetClass | None) -> SerializeInto:
    w = _Writer(fielddefs, get_class)
    lines = []

    def emit(indent, text):
        lines.append("    " * indent + text)

    def string(indent, expr):
        emit(indent, f"_b = {expr}.encode()")
        emit(indent, f"out += b'\\x00' * {_pad(4)}")
        emit(indent, "out += _pack('<I', len(_b) + 1)")
        emit(indent, "out += _b")
        emit(indent, "out += b'\\x00'")

    def element(indent, expr, desc, depth):
        kind, rest = desc
        if kind == Nodetype.NAME:  # struct elements of a sequence/array: the nested type's function
            fn = w.name("_ser_", serializer(rest, fielddefs, get_class))
            emit(indent, f"{fn}({expr}, out)")
        elif kind == Nodetype.BASE and rest[0] == "string":
            string(indent, expr)
        elif kind == Nodetype.BASE:
            code, size = PRIMITIVES[rest[0]]
            emit(indent, f"out += b'\\x00' * {_pad(size)}")
            emit(indent, f"out += _pack('<{code}', {expr})")
        else:
            container(indent, expr, desc, depth)

    def container(indent, expr, desc, depth):
        kind, (sub, length) = desc
        var = f"_v{depth}"
        emit(indent, f"{var} = {expr}")
        if kind == Nodetype.SEQUENCE:
            emit(indent, f"out += b'\\x00' * {_pad(4)}")
            emit(indent, f"out += _pack('<I', len({var}))")
        else:  # fixed-size array: no count on the wire, so a wrong length must not pass silently
            emit(indent, f"if len({var}) != {length}:")
            emit(indent + 1, f"raise ValueError('{expr} needs {length} elements, not %d' % len({var}))")
        if _is_primitive(sub):
            code, size = PRIMITIVES[sub[1][0]]
            emit(indent, f"if len({var}):")
            emit(indent + 1, f"out += b'\\x00' * {_pad(size)}")
            emit(indent + 1, f"out += {var} if type({var}) is bytes else array('{_ARRAY_CODE[code]}', {var}).tobytes()")
        else:
            emit(indent, f"for _e{depth} in {var}:")
            element(indent + 1, f"_e{depth}", sub, depth + 1)

    w.env["_pack"] = struct.pack
    for kind, item in _runs(w.leaves(ros_type, "msg")):
        if kind == "run":
            packer = w.name("_run_", struct.Struct(_run_format(item)))
            emit(1, f"out += b'\\x00' * {_pad(item[0][2])}")
            emit(1, f"out += {packer}.pack({', '.join(path for path, _, _ in item)})")
        else:
            path, desc = item
            element(1, path, desc, 0)
    body = "\n".join(lines) or "    pass"
    source = f"def serialize_into(msg, out):\n{body}\n"
    exec(compile(source, f"<cdr serializer {ros_type}>", "exec"), w.env)
    return w.env["serialize_into"]


def _packed_struct(w: _Writer, desc, values: str):
    """(struct.Struct, expression building the instance from the tuple `values`, alignment) when the
    struct `desc` names has only fixed-size fields and its elements in a sequence follow each other
    at a constant stride (the first field has the widest alignment and the size is a multiple of it:
    Transform, Twist, Duration), so a whole sequence is read by one `iter_unpack`; None otherwise."""
    if desc[0] != Nodetype.NAME:
        return None
    leaves = list(w.leaves(desc[1], "m"))
    if not leaves or not all(_is_primitive(d) for _, d in leaves):
        return None
    sizes = [PRIMITIVES[d[1][0]][1] for _, d in leaves]
    packer = struct.Struct(_run_format([(p, PRIMITIVES[d[1][0]][0], n) for (p, d), n in zip(leaves, sizes)]))
    if sizes[0] != max(sizes) or packer.size % sizes[0]:
        return None
    index = iter(range(len(leaves)))

    def build(rtype):
        cls = w.name("_cls_", w.get_class(rtype))
        fields = [
            build(d[1]) if d[0] == Nodetype.NAME else f"{values}[{next(index)}]" for _, d in w.fielddefs[rtype][1]
        ]
        return f"{cls}({', '.join(fields)})"

    return packer, build(desc[1]), sizes[0]


def build_deserializer(ros_type: str, fielddefs: FieldDefs, get_class: GetClass) -> DeserializeFrom:
    """Generates `deserialize_from(buf, pos) -> (msg, pos)` with `pos` counted from the buffer start
    and alignment counted from byte 4 (after the encapsulation header)."""
    w = _Writer(fielddefs, get_class)
    lines = []

    def emit(indent, text):
        lines.append("    " * indent + text)

    def align(indent, n):
        if n > 1:
            emit(indent, f"pos += (-(pos - 4)) % {n}")

    def read_string(indent, target):
        align(indent, 4)
        emit(indent, "_n = _u32(buf, pos)[0]")
        emit(indent, f"{target} = str(buf[pos + 4:pos + 3 + _n], 'utf-8')")
        emit(indent, "pos += 4 + _n")

    def read(indent, target, desc, depth):
        kind, rest = desc
        if kind == Nodetype.NAME:
            fn = w.name("_des_", deserializer(rest, fielddefs, get_class))
            emit(indent, f"{target}, pos = {fn}(buf, pos)")
        elif kind == Nodetype.BASE and rest[0] == "string":
            read_string(indent, target)
        elif kind == Nodetype.BASE:
            code, size = PRIMITIVES[rest[0]]
            align(indent, size)
            unpacker = w.name("_one_", struct.Struct("<" + code))
            emit(indent, f"{target} = {unpacker}.unpack_from(buf, pos)[0]")
            emit(indent, f"pos += {size}")
        else:
            sub, length = rest
            count = f"_c{depth}"
            if kind == Nodetype.SEQUENCE:
                align(indent, 4)
                emit(indent, f"{count} = _u32(buf, pos)[0]")
                emit(indent, "pos += 4")
            else:
                emit(indent, f"{count} = {length}")
            if _is_primitive(sub):
                code, size = PRIMITIVES[sub[1][0]]
                if size > 1:
                    emit(indent, f"if {count}:")
                    align(indent + 1, size)
                conv = "list(map(bool, {}))" if code == "?" else "list({})"
                emit(indent, f"{target} = " + conv.format(f"struct.unpack_from('<%d{code}' % {count}, buf, pos)"))
                emit(indent, f"pos += {count} * {size}")
            elif (packed := _packed_struct(w, sub, "_t")) is not None:
                unpacker, make = w.name("_run_", packed[0]), packed[1]
                emit(indent, f"if {count} == 1:")  # the usual case (one transform per point): no slice, no loop
                align(indent + 1, packed[2])
                emit(indent + 1, f"_t = {unpacker}.unpack_from(buf, pos)")
                emit(indent + 1, f"{target} = [{make}]")
                emit(indent + 1, f"pos += {unpacker}.size")
                emit(indent, "else:")
                emit(indent + 1, f"if {count}:")
                align(indent + 2, packed[2])
                emit(indent + 1, f"_n = {count} * {unpacker}.size")
                emit(indent + 1, "if pos + _n > len(buf):")  # a slice would quietly come out short
                emit(
                    indent + 2,
                    "raise struct.error('sequence of %d elements beyond the end of the buffer' % " + count + ")",
                )
                emit(indent + 1, f"{target} = [{make} for _t in {unpacker}.iter_unpack(buf[pos:pos + _n])]")
                emit(indent + 1, "pos += _n")
            else:
                items = f"_l{depth}"
                emit(indent, f"{items} = []")
                emit(indent, f"for _ in range({count}):")
                read(indent + 1, f"_x{depth}", sub, depth + 1)
                emit(indent + 1, f"{items}.append(_x{depth})")
                emit(indent, f"{target} = {items}")

    w.env["_u32"] = struct.Struct("<I").unpack_from
    run: list = []  # (local, code, size): consecutive primitives, nested structs included, read at once
    built: list = []  # constructions waiting for the run that holds their fields

    def flush(indent):
        if run:
            unpacker = w.name("_run_", struct.Struct(_run_format(run)))
            align(indent, run[0][2])
            emit(indent, f"{', '.join(local for local, _, _ in run)}, = {unpacker}.unpack_from(buf, pos)")
            emit(indent, f"pos += {unpacker}.size")
            run.clear()
        for line in built:
            emit(indent, line)
        built.clear()

    def struct_body(rtype, indent, target):
        """Read all fields of `rtype` into local names, then build the instance `target`; a struct of
        fixed-size fields (Vector3, Transform, Twist) is read with the primitives around it by one
        precompiled `struct` call."""
        cls = w.name("_cls_", get_class(rtype))
        names = []
        for fname, desc in fielddefs[rtype][1]:
            local = f"_f{w.counter}_{fname}"
            w.counter += 1
            names.append(local)
            if desc[0] == Nodetype.NAME:
                struct_body(desc[1], indent, local)
            elif _is_primitive(desc):
                code, size = PRIMITIVES[desc[1][0]]
                if run and size > run[0][2]:
                    flush(indent)
                run.append((local, code, size))
            else:
                flush(indent)
                read(indent, local, desc, 0)
        built.append(f"{target} = {cls}({', '.join(names)})")

    struct_body(ros_type, 1, "msg")
    flush(1)
    source = "def deserialize_from(buf, pos):\n" + "\n".join(lines) + "\n    return msg, pos\n"
    exec(compile(source, f"<cdr deserializer {ros_type}>", "exec"), w.env)
    return w.env["deserialize_from"]


_serializers: dict[str, SerializeInto] = {}
_deserializers: dict[str, DeserializeFrom] = {}


def serializer(ros_type: str, fielddefs: FieldDefs, get_class: GetClass | None) -> SerializeInto:
    """`serialize_into(msg, out: bytearray)` for `ros_type` (built once)."""
    if ros_type not in _serializers:
        _serializers[ros_type] = build_serializer(ros_type, fielddefs, get_class)
    return _serializers[ros_type]


def deserializer(ros_type: str, fielddefs: FieldDefs, get_class: GetClass) -> DeserializeFrom:
    """`deserialize_from(buf, pos) -> (msg, pos)` for `ros_type` (built once)."""
    if ros_type not in _deserializers:
        _deserializers[ros_type] = build_deserializer(ros_type, fielddefs, get_class)
    return _deserializers[ros_type]
