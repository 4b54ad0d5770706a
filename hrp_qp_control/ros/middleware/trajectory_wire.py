"""trajectory_msgs' MultiDOFJointTrajectory and JointTrajectory straight between CDR bytes and arrays.

A reference is hundreds of points of a few doubles each. Built or read as message objects, every
point is several Python objects (a 2 s MultiDOFJointTrajectory: about 10 ms each way with the
generated codec, cdr.py, and more through rclpy's classes); here the points' doubles are written
and read by numpy at offsets computed once per shape. The bytes are plain little-endian CDR, the
same as cdr.py's and rmw_cyclonedds_cpp's for the same message (tested against both).

When every point has the same shape (the sequence lengths of the first point), each point's
fields sit at fixed offsets from its start, which depend only on the start's alignment (mod 8):
`PointLayout` walks a point once per alignment. A message whose points differ in shape is read
by `cdr.py` instead (`fallback`), so any valid message decodes.
"""

from __future__ import annotations

import functools
import struct
from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import cdr

MULTI_DOF = "trajectory_msgs/msg/MultiDOFJointTrajectory"
JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
MULTI_DOF_WIDTHS = (7, 6, 6)  # transform (translation, rotation x y z w), velocity, acceleration (twists)
MULTI_DOF_SHAPE = "every point needs one transform, one velocity and one acceleration"
JOINT_SHAPE = "every point needs positions, velocities and accelerations for every joint"

_U32, _TIME = struct.Struct("<I"), struct.Struct("<iI")


@dataclass(frozen=True)
class Trajectory:
    """The fields of either message the references use, as arrays.

    `values`: (n, k) doubles per point, in field order (MultiDOF: the 19 numbers of transform,
    velocity, acceleration; JointTrajectory: positions, velocities, accelerations, each
    len(names) wide); `time_from_start_ns`: (n,) int64."""

    stamp_ns: int
    frame_id: str
    names: tuple[str, ...]
    values: np.ndarray
    time_from_start_ns: np.ndarray


class PointLayout:
    """Offsets of one point's fields for a shape: sequences (`counts[i]` elements of `widths[i]`
    doubles each) and a trailing builtin_interfaces/Duration. Positions count from the end of the
    4-byte encapsulation header, where CDR's alignment counts from."""

    def __init__(self, counts: tuple[int, ...], widths: tuple[int, ...]):
        self.counts, self.widths = counts, widths
        walks = [self._walk(start) for start in (0, 4)]
        self.count_at, self.double_at, self.duration_at, self.size = (
            np.array([w[i] for w in walks], dtype=np.int64) for i in range(4)
        )  # each indexed by the start's alignment: 0 (mod 8) or 4

    def _walk(self, start: int):
        pos = start
        count_at: list[int] = []
        double_at: list[int] = []
        for count, width in zip(self.counts, self.widths):
            count_at.append(pos)
            pos += 4
            if count * width:
                pos += -pos % 8
                double_at.extend(range(pos, pos + 8 * count * width, 8))
                pos += 8 * count * width
        pos += -pos % 4
        return [p - start for p in count_at], [p - start for p in double_at], pos - start, pos + 8 - start

    def starts(self, first: int, n: int) -> tuple[np.ndarray, int]:
        """Start of each of `n` points from `first` (a multiple of 4), and the end of the last."""
        out, pos, size = np.empty(n, dtype=np.int64), first, self.size.tolist()
        for k in range(n):
            out[k] = pos
            pos += size[(pos % 8) // 4]
        return out, pos

    def slots(self, starts: np.ndarray):
        """(count, double, duration) positions of every point: (n, c), (n, d), (n,)."""
        odd = (starts % 8) // 4
        return (
            starts[:, None] + self.count_at[odd],
            starts[:, None] + self.double_at[odd],
            starts + self.duration_at[odd],
        )


@functools.lru_cache(maxsize=64)
def _layout(counts: tuple[int, ...], widths: tuple[int, ...]) -> PointLayout:
    return PointLayout(counts, widths)


# --- writing ------------------------------------------------------------------------------------


def _string(out: bytearray, text: str) -> None:
    raw = text.encode()
    out += b"\0" * (-(len(out) - 4) % 4)
    out += _U32.pack(len(raw) + 1) + raw + b"\0"


def _head(stamp_ns: int, frame_id: str, names) -> bytearray:
    out = bytearray(cdr.HEADER)
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    out += _TIME.pack(sec, nanosec)
    _string(out, frame_id)
    out += b"\0" * (-(len(out) - 4) % 4)
    out += _U32.pack(len(names))
    for name in names:
        _string(out, name)
    out += b"\0" * (-(len(out) - 4) % 4)
    return out


def _encode(head: bytearray, layout: PointLayout, values: np.ndarray, time_from_start_ns: np.ndarray) -> bytes:
    n = len(values)
    head += _U32.pack(n)
    first = len(head) - 4
    starts, end = layout.starts(first, n)
    count_at, double_at, duration_at = layout.slots(starts)
    out = bytearray(end + 4)
    out[: len(head)] = head
    # positions p count from byte 4: a double at p is the (p // 8)-th of a view from byte 4
    np.frombuffer(out, "<u4", offset=4)[count_at // 4] = np.array(layout.counts, dtype=np.uint32)
    np.frombuffer(out, "<f8", offset=4, count=(len(out) - 4) // 8)[double_at // 8] = values
    sec, nanosec = np.divmod(np.asarray(time_from_start_ns, dtype=np.int64), 1_000_000_000)
    words = np.frombuffer(out, "<i4", offset=4)
    words[duration_at // 4] = sec
    words.view("<u4")[duration_at // 4 + 1] = nanosec
    return bytes(out)


def encode_multi_dof(stamp_ns: int, frame_id: str, names, values, time_from_start_ns) -> bytes:
    """A MultiDOFJointTrajectory of one transform, velocity and acceleration per point: `values`
    (n, 19) as `Trajectory` orders them."""
    values = np.asarray(values, dtype=float).reshape(len(time_from_start_ns), sum(MULTI_DOF_WIDTHS))
    return _encode(_head(stamp_ns, frame_id, names), _layout((1, 1, 1), MULTI_DOF_WIDTHS), values, time_from_start_ns)


def encode_joint_trajectory(
    stamp_ns: int, frame_id: str, names, positions, velocities, accelerations, time_from_start_ns
) -> bytes:
    """A JointTrajectory with positions, velocities and accelerations (no efforts) per point, each (n, m)."""
    n, m = len(time_from_start_ns), len(names)
    values = np.hstack([np.asarray(a, dtype=float).reshape(n, m) for a in (positions, velocities, accelerations)])
    layout = _layout((m, m, m, 0), (1, 1, 1, 1))
    return _encode(_head(stamp_ns, frame_id, names), layout, values, time_from_start_ns)


# --- reading ------------------------------------------------------------------------------------


class _Reader:
    """Plain CDR read from `data` (with its encapsulation header) at `pos`."""

    def __init__(self, data: bytes):
        if len(data) < 8 or data[:2] != cdr.HEADER[:2]:
            raise ValueError("not little-endian plain CDR")
        self.data, self.pos = data, 4

    def align(self, n: int) -> None:
        self.pos += -(self.pos - 4) % n

    def unpack(self, fmt: struct.Struct) -> tuple:
        self.align(min(fmt.size, 8) if fmt.format[-1] in "dq" else 4)
        if self.pos + fmt.size > len(self.data):
            raise ValueError("truncated message")
        values = fmt.unpack_from(self.data, self.pos)
        self.pos += fmt.size
        return values

    def u32(self) -> int:
        return self.unpack(_U32)[0]

    def string(self) -> str:
        n = self.u32()
        if n == 0 or self.pos + n > len(self.data):
            raise ValueError("truncated or malformed string")
        text = self.data[self.pos : self.pos + n - 1].decode()
        self.pos += n
        return text

    def head(self) -> tuple[int, str, tuple[str, ...]]:
        stamp = cdr.header_stamp_ns(self.data)
        if stamp is None:
            raise ValueError("truncated message")
        self.pos += 8
        frame_id = self.string()
        count = self.u32()
        if count > len(self.data):
            raise ValueError("truncated message")
        return stamp, frame_id, tuple(self.string() for _ in range(count))

    def point(self, widths: tuple[int, ...]) -> tuple[list[tuple[float, ...]], int]:
        """One point read field by field: (each sequence's doubles, time_from_start ns)."""
        fields = []
        for width in widths:
            count = self.u32()
            fields.append(self.unpack(struct.Struct(f"<{count * width}d")) if count * width else ())
        sec, nanosec = self.unpack(_TIME)
        return fields, sec * 1_000_000_000 + nanosec


def _points(r: _Reader, widths: tuple[int, ...], keep: Callable[[tuple[int, ...]], int | None], shape: str):
    """(values, time_from_start_ns) of the points at `r`: `keep(counts)` says how many leading
    doubles of a point of those sequence lengths are its values (None: a point the reference cannot
    use, ValueError `shape`). Points of the first point's shape are read at once; else one by one."""
    n = r.u32()
    if n == 0:
        return np.zeros((0, 0)), np.zeros(0, dtype=np.int64)
    probe = _Reader(r.data)
    probe.pos = r.pos
    counts = tuple(len(field) // width for field, width in zip(probe.point(widths)[0], widths))
    width = keep(counts)
    if width is None:
        raise ValueError(shape)
    layout = _layout(counts, widths)
    starts, end = layout.starts(r.pos - 4, n)
    if end + 4 <= len(r.data):
        count_at, double_at, duration_at = layout.slots(starts)
        if (np.frombuffer(r.data, "<u4", offset=4, count=end // 4)[count_at // 4] == counts).all():
            values = np.frombuffer(r.data, "<f8", offset=4, count=end // 8)[double_at[:, :width] // 8]
            words = np.frombuffer(r.data, "<i4", offset=4, count=end // 4)
            sec = words[duration_at // 4].astype(np.int64)
            return values, sec * 1_000_000_000 + words.view("<u4")[duration_at // 4 + 1]
    rows, times = [], []  # points of other shapes (or a truncated message): one by one
    for _ in range(n):
        fields, t = r.point(widths)
        counts = tuple(len(field) // w for field, w in zip(fields, widths))
        if keep(counts) != width:
            raise ValueError(shape)
        rows.append([x for field in fields for x in field][:width])
        times.append(t)
    return np.array(rows, dtype=float), np.array(times, dtype=np.int64)


def decode_multi_dof(data: bytes) -> Trajectory:
    """A MultiDOFJointTrajectory whose points have one transform, velocity and acceleration each
    (ValueError otherwise, or if the bytes are not such a message)."""
    r = _Reader(data)
    stamp, frame_id, names = r.head()
    values, times = _points(r, MULTI_DOF_WIDTHS, lambda c: 19 if c == (1, 1, 1) else None, MULTI_DOF_SHAPE)
    return Trajectory(stamp, frame_id, names, values, times)


def decode_joint_trajectory(data: bytes) -> Trajectory:
    """A JointTrajectory whose points have positions, velocities and accelerations of every joint
    (efforts, if any, are not read); ValueError otherwise."""
    r = _Reader(data)
    stamp, frame_id, names = r.head()
    m = len(names)
    keep = lambda c: 3 * m if c[:3] == (m, m, m) else None
    values, times = _points(r, (1, 1, 1, 1), keep, JOINT_SHAPE)
    return Trajectory(stamp, frame_id, names, values, times)
