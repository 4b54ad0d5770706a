"""The sampled-reference codec (ros/reference_topics.py over ros/middleware/trajectory_wire.py) on
random references: through CDR bytes and back it gives the samples it was built from; its bytes are
those of the same message built point by point and serialised by the generic codec (cdr.py) and by
rclpy; it decodes those messages exactly like per-point decoding (rotations to the last bits),
whatever the alignment the header leaves the points at; points of other shapes (efforts, a second
transform) are read one by one; a malformed point anywhere, or a truncated message, is refused."""

import struct

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrp_qp_control.controller.reference import Sample
from hrp_qp_control.robot.state import rotation_to_quaternion
from hrp_qp_control.robot.state import quat_wxyz_to_rot
from hrp_qp_control.ros.middleware import dds_messages
from hrp_qp_control.ros import reference_topics as rt
from hrp_qp_control.ros.state_input import JointMap
from hrp_qp_control.ros.conversions import quat_xyzw, set_quat_xyzw, set_time_ns, set_xyz, xyz

T_NS = 5_000_000
get = dds_messages.get
MULTI = (
    get("trajectory_msgs/msg/MultiDOFJointTrajectory"),
    get("trajectory_msgs/msg/MultiDOFJointTrajectoryPoint"),
    get("geometry_msgs/msg/Transform"),
    get("geometry_msgs/msg/Twist"),
)
JT = (get("trajectory_msgs/msg/JointTrajectory"), get("trajectory_msgs/msg/JointTrajectoryPoint"))


class Table:
    """A reference given as sample arrays (the shape the task manager's trajectories have)."""

    def __init__(self, t0_ns, pos, vel, acc, rot=None, omega=None, domega=None):
        self.t0_ns, self.arrays = t0_ns, (pos, vel, acc, rot, omega, domega)
        self.t_end = (t0_ns + (len(pos) - 1) * T_NS) * 1e-9

    def sample(self, t):
        k = int(round((t * 1e9 - self.t0_ns) / T_NS))
        return Sample(*(None if a is None else a[k] for a in self.arrays))


def random_table(seed, n, oriented, width=3):
    rng = np.random.default_rng(seed)
    vec = lambda: rng.normal(scale=rng.choice([1e-6, 1.0, 1e3]), size=(n, width))
    rot = omega = domega = None
    if oriented:
        rot, omega, domega = np.array([pin.exp3(rng.normal(size=3)) for _ in range(n)]), vec(), vec()
    return Table(int(rng.integers(0, 10**12)) // T_NS * T_NS, vec(), vec(), vec(), rot, omega, domega)


# --- the per-point codec the vectorised one replaced ------------------------------------------


def per_point_cartesian_msg(task, ref, t0_ns, types=MULTI):
    Traj, Point, Transform, Twist = types
    msg = Traj()
    set_time_ns(msg.header.stamp, t0_ns)
    msg.header.frame_id = "world"
    msg.joint_names = [task]
    zero = np.zeros(3)
    for dt_ns in rt.grid_times(ref, t0_ns, T_NS).tolist():
        s = ref.sample((t0_ns + dt_ns) * 1e-9)
        tf, vel, acc = Transform(), Twist(), Twist()
        set_xyz(tf.translation, s.pos)
        set_quat_xyzw(tf.rotation, rotation_to_quaternion(np.eye(3) if s.rot is None else s.rot))
        for v, value in ((vel.linear, s.vel), (vel.angular, s.omega), (acc.linear, s.acc), (acc.angular, s.domega)):
            set_xyz(v, zero if value is None else value)
        p = Point(transforms=[tf], velocities=[vel], accelerations=[acc])
        p.time_from_start.sec, p.time_from_start.nanosec = divmod(dt_ns, 1_000_000_000)
        msg.points.append(p)
    return msg


def per_point_cartesian_decode(msg):
    pts = msg.points

    def rotation(q):
        x, y, z, w = q / np.linalg.norm(q)
        return quat_wxyz_to_rot(w, x, y, z)

    return dict(
        pos=np.array([xyz(p.transforms[0].translation) for p in pts]),
        rot=np.array([rotation(quat_xyzw(p.transforms[0].rotation)) for p in pts]),
        vel=np.array([xyz(p.velocities[0].linear) for p in pts]),
        omega=np.array([xyz(p.velocities[0].angular) for p in pts]),
        acc=np.array([xyz(p.accelerations[0].linear) for p in pts]),
        domega=np.array([xyz(p.accelerations[0].angular) for p in pts]),
    )


def per_point_posture_msg(names, ref, t0_ns, types=JT):
    Traj, Point = types
    msg = Traj()
    set_time_ns(msg.header.stamp, t0_ns)
    msg.joint_names = list(names)
    for dt_ns in rt.grid_times(ref, t0_ns, T_NS).tolist():
        s = ref.sample((t0_ns + dt_ns) * 1e-9)
        p = Point(positions=list(s.pos), velocities=list(s.vel), accelerations=list(s.acc))
        p.time_from_start.sec, p.time_from_start.nanosec = divmod(dt_ns, 1_000_000_000)
        msg.points.append(p)
    return msg


# --- tests ------------------------------------------------------------------------------------


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 60),
    oriented=st.booleans(),
    name=st.text("ab_", min_size=1, max_size=9),
)
def test_cartesian_round_trip_and_same_bytes_as_per_point(seed, n, oriented, name):
    """The task name's length moves the points to either alignment (mod 8)."""
    ref = random_table(seed, n, oriented)
    data = rt.cartesian_reference_bytes(name, ref, ref.t0_ns, T_NS)
    msg = MULTI[0].deserialize(data)  # the generic codec reads the bytes and writes them back as they are
    assert msg.serialize() == data
    want = per_point_cartesian_msg(name, ref, ref.t0_ns)
    assert (msg.joint_names, msg.header) == (want.joint_names, want.header) and len(msg.points) == n
    # quaternions to the last bit (normalised another way), the rest exactly
    got_q = np.array([quat_xyzw(p.transforms[0].rotation) for p in msg.points])
    want_q = np.array([quat_xyzw(p.transforms[0].rotation) for p in want.points])
    np.testing.assert_allclose(got_q, want_q, rtol=0, atol=4e-16)
    rest = lambda m: [(p.transforms[0].translation, p.velocities, p.accelerations, p.time_from_start) for p in m.points]
    assert rest(msg) == rest(want)
    task, got = rt.decode_cartesian_reference(data, T_NS)
    assert task == name and len(got) == n and got.t0_ns == ref.t0_ns
    pos, vel, acc, rot, omega, domega = ref.arrays
    np.testing.assert_array_equal(got.pos, pos)
    np.testing.assert_array_equal(got.vel, vel)
    np.testing.assert_array_equal(got.acc, acc)
    if oriented:
        np.testing.assert_allclose(got.rot, rot, atol=1e-14)
        np.testing.assert_array_equal(got.omega, omega)
        np.testing.assert_array_equal(got.domega, domega)
    else:
        np.testing.assert_array_equal(got.rot, np.broadcast_to(np.eye(3), (n, 3, 3)))
        assert not got.omega.any() and not got.domega.any()


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 40))
def test_cartesian_decode_equals_per_point_decode_on_any_quaternions(seed, n):
    """Raw messages as any sender may write them: unnormalised quaternions, arbitrary values. The
    rotations agree to the last bits only: the quaternion norm is summed in another order."""
    rng = np.random.default_rng(seed)
    ref = random_table(seed, n, True)
    msg = per_point_cartesian_msg("com", ref, ref.t0_ns)
    for p in msg.points:
        set_quat_xyzw(p.transforms[0].rotation, rng.normal(scale=rng.choice([1e-3, 1.0, 1e3]), size=4))
    _, got = rt.decode_cartesian_reference(msg.serialize(), T_NS)
    want = per_point_cartesian_decode(msg)
    for name in ("pos", "vel", "acc", "omega", "domega"):
        np.testing.assert_array_equal(getattr(got, name), want[name])
    np.testing.assert_allclose(got.rot, want["rot"], rtol=0, atol=2e-15)


@pytest.mark.parametrize("field", ["transforms", "velocities", "accelerations"])
@pytest.mark.parametrize("where", [0, 5, 8])
def test_a_malformed_or_non_finite_point_anywhere_is_refused(field, where):
    ref = random_table(1, 9, True)
    msg = per_point_cartesian_msg("chest", ref, ref.t0_ns)
    getattr(msg.points[where], field).append(getattr(msg.points[where], field)[0])
    with pytest.raises(ValueError, match="one transform, one velocity and one acceleration"):
        rt.decode_cartesian_reference(msg.serialize(), T_NS)
    getattr(msg.points[where], field).clear()
    with pytest.raises(ValueError, match="one transform, one velocity and one acceleration"):
        rt.decode_cartesian_reference(msg.serialize(), T_NS)
    msg = per_point_cartesian_msg("chest", ref, ref.t0_ns)
    msg.points[7].transforms[0].rotation.w = float("nan")
    with pytest.raises(ValueError, match="non-finite"):
        rt.decode_cartesian_reference(msg.serialize(), T_NS)
    for p in msg.points[6:8]:  # a zero quaternion has no rotation
        set_quat_xyzw(p.transforms[0].rotation, np.zeros(4))
    with pytest.raises(ValueError, match="non-finite"):
        rt.decode_cartesian_reference(msg.serialize(), T_NS)


def test_points_off_the_controllers_grid_are_refused():
    ref = random_table(4, 6, False)
    msg = per_point_cartesian_msg("com", ref, ref.t0_ns)
    msg.points[4].time_from_start.nanosec += 1
    with pytest.raises(ValueError, match="k \\* 5000000 ns"):
        rt.decode_cartesian_reference(msg.serialize(), T_NS)
    msg = per_point_cartesian_msg("com", ref, ref.t0_ns)
    for k, p in enumerate(msg.points):
        p.time_from_start.sec, p.time_from_start.nanosec = divmod(2 * k * T_NS, 1_000_000_000)
    with pytest.raises(ValueError, match="samples every 10000000 ns"):
        rt.decode_cartesian_reference(msg.serialize(), T_NS)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 40), joints=st.integers(1, 12))
def test_posture_round_trip_in_description_order(seed, n, joints):
    ref = random_table(seed, n, False, width=joints)
    names = [f"j{i}" for i in range(joints)]
    sent = list(np.random.default_rng(seed).permutation(names))  # the sender's own joint order
    perm = [names.index(j) for j in sent]
    shuffled = Table(ref.t0_ns, *(a[:, perm] for a in ref.arrays[:3]))
    data = rt.posture_reference_bytes(sent, shuffled, ref.t0_ns, T_NS)
    msg = per_point_posture_msg(sent, shuffled, ref.t0_ns)
    assert data == msg.serialize()
    got = rt.decode_posture_reference(data, JointMap(names), T_NS)
    assert len(got) == n and got.t0_ns == ref.t0_ns
    for have, want in zip((got.pos, got.vel, got.acc), ref.arrays[:3]):
        np.testing.assert_array_equal(have, want)
    # efforts on some points (another sender's): the points are read one by one, the efforts ignored
    for p in msg.points[::3]:
        p.effort = [1.0] * joints
    got = rt.decode_posture_reference(msg.serialize(), JointMap(names), T_NS)
    for have, want in zip((got.pos, got.vel, got.acc), ref.arrays[:3]):
        np.testing.assert_array_equal(have, want)
    msg.points[n // 2].velocities = msg.points[n // 2].velocities[:-1]
    with pytest.raises(ValueError, match="for every joint"):
        rt.decode_posture_reference(msg.serialize(), JointMap(names), T_NS)


def test_a_truncated_message_is_an_error_not_fewer_points():
    ref = random_table(2, 12, True)
    data = rt.cartesian_reference_bytes("chest", ref, ref.t0_ns, T_NS)
    point = len(data) // 12  # roughly one point's bytes: cut inside the sequence of points
    for cut in (len(data) - 1, len(data) - point, len(data) - 5 * point, 30, 9):
        with pytest.raises(ValueError, match="truncated"):
            rt.decode_cartesian_reference(data[:cut], T_NS)
    table = random_table(2, 12, False, width=2)
    posture = rt.posture_reference_bytes(["a", "b"], table, table.t0_ns, T_NS)
    for cut in (len(posture) - 1, len(posture) // 2):
        with pytest.raises(ValueError, match="truncated"):
            rt.decode_posture_reference(posture[:cut], JointMap(["a", "b"]), T_NS)
    with pytest.raises(ValueError, match="not little-endian plain CDR"):
        rt.decode_cartesian_reference(b"\x00\x00\x00\x00" + data[4:], T_NS)


def test_the_generic_codec_refuses_a_truncated_sequence():
    multi = MULTI[1](transforms=[MULTI[2]() for _ in range(4)])  # a sequence of 4 transforms cut after 2
    with pytest.raises(struct.error, match="beyond the end"):
        MULTI[1].deserialize(multi.serialize()[: 4 + 4 + 2 * 56])


def _rclpy_types():
    pytest.importorskip("rclpy", reason="rclpy does not import (no ROS 2 Jazzy sourced)")
    from hrp_qp_control.ros.middleware import rclpy_backend

    return tuple(rclpy_backend.message(m.__ros_type__) for m in (*MULTI, *JT))


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 60), oriented=st.booleans())
def test_the_reference_bytes_are_rclpys_both_ways(seed, n, oriented):
    """On rclpy the reference topics carry these bytes as they are (published serialised, taken
    raw): they are rclpy's own serialisation of the same message, and rclpy reads ours back."""
    rclpy_types = _rclpy_types()  # skips where rclpy does not import
    from rclpy.serialization import deserialize_message, serialize_message

    ref = random_table(seed, n, oriented)
    ours = rt.cartesian_reference_bytes("chest", ref, ref.t0_ns, T_NS)
    back = deserialize_message(ours, rclpy_types[0])  # rclpy reads ours and writes the same bytes
    assert serialize_message(back) == ours
    assert [p.transforms[0].translation.x for p in back.points] == list(ref.arrays[0][:, 0])
    theirs = serialize_message(per_point_cartesian_msg("chest", ref, ref.t0_ns, rclpy_types[:4]))
    _, from_theirs = rt.decode_cartesian_reference(theirs, T_NS)
    _, from_ours = rt.decode_cartesian_reference(ours, T_NS)
    for field in ("pos", "vel", "acc", "omega", "domega"):
        np.testing.assert_array_equal(getattr(from_theirs, field), getattr(from_ours, field))
    np.testing.assert_allclose(from_theirs.rot, from_ours.rot, rtol=0, atol=1e-15)
    names = [f"joint_{i}" for i in range(7)]
    posture = random_table(seed, n, False, width=7)
    ours = rt.posture_reference_bytes(names, posture, posture.t0_ns, T_NS)
    assert ours == serialize_message(per_point_posture_msg(names, posture, posture.t0_ns, rclpy_types[4:]))
