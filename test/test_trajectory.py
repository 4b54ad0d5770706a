"""LSPB trajectories: exact ends, blend-boundary formulas, continuity, limits, SO(3) geodesic."""

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrp_qp_control.tasking.trajectory import LSPB, LSPBProfile, OrientationLSPB, PoseLSPB, through_waypoints

finite = st.floats(-2.0, 2.0, allow_nan=False)
vec3 = st.lists(finite, min_size=3, max_size=3).map(np.array)
positive = st.floats(0.05, 5.0)


def dense(traj, n=2001):
    ts = np.linspace(traj.t_start - 0.1, traj.t_end + 0.1, n)
    samples = [traj.sample(t) for t in ts]
    return ts, samples


def test_blend_boundaries_match_spong_formulas():
    # q0 = 1, q1 = 3, tf = 2, V = 1.5 h / tf = 1.5, tb = tf - h / V = 2/3, a = V / tb = 2.25
    t0 = 0.7
    traj = LSPB(1.0, 3.0, 2.0, t0=t0)
    V, tb, a = 1.5, 2.0 / 3.0, 2.25
    assert traj.profile.cruise_velocity == pytest.approx(V)
    assert traj.profile.blend_time == pytest.approx(tb)
    assert traj.profile.blend_acceleration == pytest.approx(a)
    s = traj.sample(t0 + tb)
    assert float(s.pos) == pytest.approx(1.0 + a * tb**2 / 2)
    assert float(s.vel) == pytest.approx(V)
    s = traj.sample(t0 + 2.0 - tb)
    assert float(s.pos) == pytest.approx(3.0 - a * tb**2 / 2)
    assert float(s.vel) == pytest.approx(V)
    assert float(traj.sample(t0 + 1.0).pos) == pytest.approx(2.0)  # symmetric: midpoint at tf / 2
    assert float(traj.sample(t0 + 0.3).acc) == pytest.approx(a)
    assert float(traj.sample(t0 + 1.9).acc) == pytest.approx(-a)
    assert float(traj.sample(t0 + 1.0).acc) == 0.0


def test_exact_start_end_and_clamping():
    p0, p1 = np.array([0.1, -0.2, 0.9]), np.array([0.3, 0.1, 0.8])
    traj = LSPB(p0, p1, 1.5, t0=2.0)
    for t in (0.0, 2.0):
        s = traj.sample(t)
        np.testing.assert_array_equal(s.pos, p0)
        np.testing.assert_array_equal(s.vel, 0.0)
        np.testing.assert_array_equal(s.acc, 0.0)
    for t in (3.5, 10.0):
        s = traj.sample(t)
        np.testing.assert_allclose(s.pos, p1, atol=1e-15)
        np.testing.assert_array_equal(s.vel, 0.0)


def test_time_optimal_durations():
    # trapezoid: h = 1, vmax = 1, amax = 2 -> tf = h/vmax + vmax/amax = 1.5
    assert LSPB(0.0, 1.0, vmax=1.0, amax=2.0).t_end == pytest.approx(1.5)
    # triangle: h = 0.1 < vmax^2/amax -> tf = 2 sqrt(h/amax)
    traj = LSPB(0.0, 0.1, vmax=1.0, amax=2.0)
    assert traj.t_end == pytest.approx(2 * math.sqrt(0.05))
    assert float(traj.sample(traj.t_end / 2).vel) == pytest.approx(math.sqrt(0.1 * 2.0))


@pytest.mark.parametrize(
    "kwargs, needed",
    [
        (dict(duration=0.5, amax=1.0), "needs at least 2 s"),
        (dict(duration=0.5, vmax=1.0), "needs more than 1 s"),
        (dict(duration=1.0, vmax=1.0, amax=1.0), "needs at least 2 s"),
    ],
)
def test_infeasible_requests_rejected_with_the_needed_duration(kwargs, needed):
    with pytest.raises(ValueError, match="LSPB infeasible") as e:
        LSPB(0.0, 1.0, **kwargs)
    assert needed in str(e.value)


@pytest.mark.parametrize(
    "args, kwargs, match",
    [
        ((0.0, 1.0), {}, "give a duration"),
        ((0.0, 1.0, -1.0), {}, "duration must be > 0"),
        ((0.0, 1.0, 1.0), dict(amax=0.0), "max acceleration must be > 0"),
        (([0.0, 1.0], [1.0]), {}, "shape"),
        (([0.0, np.nan], [1.0, 1.0], 1.0), {}, "finite"),
    ],
)
def test_bad_arguments(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        LSPB(*args, **kwargs)


@settings(max_examples=60, deadline=None)
@given(p0=vec3, p1=vec3, vmax=positive, amax=positive, stretch=st.floats(1.0, 3.0))
def test_random_moves_continuous_and_within_limits(p0, p1, vmax, amax, stretch):
    h = np.linalg.norm(p1 - p0)
    t_min = LSPBProfile.min_duration(h, vmax, amax) if h > 0 else 0.1
    traj = LSPB(p0, p1, t_min * stretch, vmax=vmax, amax=amax, t0=0.3)
    a = traj.profile.blend_acceleration
    ts, ss = dense(traj)
    dt = ts[1] - ts[0]
    pos = np.array([s.pos for s in ss])
    vel = np.array([s.vel for s in ss])
    acc = np.array([s.acc for s in ss])
    speed = np.linalg.norm(vel, axis=1)
    assert np.all(speed <= vmax * (1 + 1e-9))
    assert np.all(np.linalg.norm(acc, axis=1) <= a * (1 + 1e-9))
    assert a <= amax * (1 + 1e-9)
    # continuity: steps bounded by the rate bounds (no jumps in position or velocity)
    assert np.all(np.linalg.norm(np.diff(pos, axis=0), axis=1) <= vmax * dt * (1 + 1e-9) + 1e-12)
    assert np.all(np.linalg.norm(np.diff(vel, axis=0), axis=1) <= a * dt * (1 + 1e-9) + 1e-12)
    # velocity is the derivative of position: trapezoidal integral reproduces the displacement
    integral = np.concatenate([np.zeros((1, 3)), np.cumsum((vel[1:] + vel[:-1]) / 2 * dt, axis=0)])
    np.testing.assert_allclose(pos - pos[0], integral, atol=a * dt * dt + 1e-12)
    np.testing.assert_allclose(pos[0], p0)
    np.testing.assert_allclose(pos[-1], p1, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(h=positive, vmax=positive, amax=positive, shrink=st.floats(0.1, 0.98))
def test_random_durations_below_the_minimum_are_rejected(h, vmax, amax, shrink):
    t_min = LSPBProfile.min_duration(h, vmax, amax)
    LSPB(0.0, h, t_min, vmax=vmax, amax=amax)  # exactly the minimum is feasible
    with pytest.raises(ValueError, match="needs at least"):
        LSPB(0.0, h, t_min * shrink, vmax=vmax, amax=amax)


def random_rotation(rng):
    return pin.exp3(rng.uniform(-1.5, 1.5, 3))


def test_orientation_follows_the_geodesic_and_omega_integrates_to_the_rotation():
    rng = np.random.default_rng(4)
    R0, R1 = random_rotation(rng), random_rotation(rng)
    traj = OrientationLSPB(R0, R1, 1.2, t0=0.5)
    np.testing.assert_allclose(traj.sample(0.0).rot, R0, atol=1e-14)
    np.testing.assert_allclose(traj.sample(1.7).rot, R1, atol=1e-12)
    # finite differences: R(t+dt) = exp(omega_world dt) R(t) (world-frame angular velocity)
    dt = 1e-6
    for t in np.linspace(0.5, 1.7, 13):
        a, b = traj.sample(t), traj.sample(t + dt)
        omega_fd = pin.log3(b.rot @ a.rot.T) / dt
        np.testing.assert_allclose(omega_fd, a.omega, atol=1e-4)
    # integrate omega (piecewise-constant rotation steps) from R0 back to R1
    R, ts = R0.copy(), np.linspace(0.5, 1.7, 4001)
    for t, t_next in zip(ts, ts[1:]):
        w = (traj.sample(t).omega + traj.sample(t_next).omega) / 2
        R = pin.exp3(w * (t_next - t)) @ R
    np.testing.assert_allclose(R, R1, atol=1e-6)
    # the path is the geodesic: the relative rotation angle grows monotonically to |log(R0^T R1)|
    angles = [np.linalg.norm(pin.log3(R0.T @ traj.sample(t).rot)) for t in ts[::200]]
    assert np.all(np.diff(angles) >= -1e-12)
    assert angles[-1] == pytest.approx(np.linalg.norm(pin.log3(R0.T @ R1)))


def test_orientation_limits_apply_to_the_angular_speed():
    R1 = pin.exp3(np.array([0.0, 1.0, 0.0]))  # 1 rad about y
    traj = OrientationLSPB(np.eye(3), R1, vmax=0.5, amax=1.0)
    assert traj.t_end == pytest.approx(1.0 / 0.5 + 0.5 / 1.0)
    w = [np.linalg.norm(traj.sample(t).omega) for t in np.linspace(0, traj.t_end, 301)]
    assert max(w) == pytest.approx(0.5)
    with pytest.raises(ValueError, match="not a rotation"):
        OrientationLSPB(2 * np.eye(3), R1, 1.0)


def test_pose_moves_position_and_orientation_together():
    R1 = pin.exp3(np.array([0.0, 0.0, 2.0]))
    traj = PoseLSPB((np.zeros(3), np.eye(3)), (np.array([0.1, 0, 0]), R1), vmax=1.0, amax=1.0, wmax=1.0, dwmax=1.0)
    # the rotation (2 rad) is the slower part: it sets the common duration
    assert traj.t_end == pytest.approx(LSPBProfile.min_duration(2.0, 1.0, 1.0))
    end = traj.sample(traj.t_end)
    np.testing.assert_allclose(end.pos, [0.1, 0, 0])
    np.testing.assert_allclose(end.rot, R1, atol=1e-12)
    mid = traj.sample(traj.t_end / 2)
    assert mid.pos[0] == pytest.approx(0.05) and np.linalg.norm(mid.omega) > 0


def test_waypoints_are_met_at_their_times_with_continuous_velocity():
    start = np.zeros(2)
    times, points = [1.0, 2.5, 3.0], [np.array([1.0, 0]), np.array([1.0, 1.0]), np.array([0.0, 0.0])]
    traj = through_waypoints(lambda a, b, d, t: LSPB(a, b, d, t0=t), start, times, points, t0=10.0)
    assert traj.t_start == 10.0 and traj.t_end == pytest.approx(13.0)
    for t, p in zip(times, points):
        s = traj.sample(10.0 + t)
        np.testing.assert_allclose(s.pos, p, atol=1e-12)
        np.testing.assert_allclose(s.vel, 0.0, atol=1e-12)
    ts = np.linspace(9.9, 13.1, 6401)
    vel = np.array([traj.sample(t).vel for t in ts])
    peak_acc = max(seg.profile.blend_acceleration for seg in traj.segments)
    assert np.all(np.linalg.norm(np.diff(vel, axis=0), axis=1) <= peak_acc * (ts[1] - ts[0]) * (1 + 1e-9))


@pytest.mark.parametrize(
    "times, match",
    [([1.0, 1.0], "increase strictly"), ([2.0, 1.0], "increase strictly"), ([0.0, 1.0], "> 0"), ([], "no waypoint")],
)
def test_waypoint_times_must_increase(times, match):
    with pytest.raises(ValueError, match=match):
        through_waypoints(lambda a, b, d, t: LSPB(a, b, d, t0=t), 0.0, times, [1.0] * len(times))


def test_waypoints_pose_segments_share_the_chain():
    R = [pin.exp3(np.array([0.3, 0, 0])), pin.exp3(np.array([0.3, 0.4, 0]))]
    targets = [(np.array([0, 0, 0.1]), R[0]), (np.array([0.1, 0, 0.1]), R[1])]
    traj = through_waypoints(lambda a, b, d, t: PoseLSPB(a, b, d, t0=t), (np.zeros(3), np.eye(3)), [1.0, 2.0], targets)
    s = traj.sample(1.0)
    np.testing.assert_allclose(s.pos, [0, 0, 0.1], atol=1e-12)
    np.testing.assert_allclose(s.rot, R[0], atol=1e-12)
    np.testing.assert_allclose(traj.sample(5.0).rot, R[1], atol=1e-12)


@pytest.mark.parametrize("h, vmax, amax", [(0.3, 0.5, 2.0), (0.02, 0.5, 2.0)])  # trapezoid, triangle
@pytest.mark.parametrize("rel", [-5e-10, 0.0, 5e-10])
def test_waypoint_segment_within_rounding_of_its_minimum_time_keeps_its_duration(h, vmax, amax, rel):
    """Review: a segment whose duration is within 1e-9 (relative) of t_min was replanned at exactly
    t_min, ended early and the next segment failed the continuity check ("segment starting at
    40.500000036 does not follow one ending at 40.5"). It now ends where asked, reaches its goal
    there at rest, and keeps the limits to that tolerance."""
    from hrp_qp_control.tasking.trajectory import through_waypoints

    t_min = LSPBProfile.min_duration(h, vmax, amax)
    t0 = 40.5 - t_min * (1 + rel)  # the first segment ends near 40.5, as in the review's case
    times = [t_min * (1 + rel), t_min * (1 + rel) + 1.0]
    traj = through_waypoints(
        lambda a, b, d, ts: LSPB(a, b, d, vmax=vmax, amax=amax, t0=ts), [0.0], times, [[h], [0.0]], t0=t0
    )
    first = traj.segments[0]
    assert first.t_end == pytest.approx(t0 + times[0], rel=0, abs=1e-12)
    end = first.sample(first.t_end)
    assert end.pos[0] == pytest.approx(h, abs=1e-12) and end.vel[0] == pytest.approx(0.0, abs=1e-9)
    p = first.profile
    assert p.cruise_velocity <= vmax * (1 + 1e-9) and p.blend_acceleration <= amax * (1 + 2e-9)
    ts = np.linspace(first.t_start, first.t_end, 2001)
    pos = np.array([first.sample(t).pos[0] for t in ts])
    assert np.all(np.diff(pos) >= -1e-15)  # monotone, no overshoot


# --- many samples at once (what the task manager sends): equal to one sample at a time ----------


def _per_sample(traj, ts):
    from hrp_qp_control.controller.reference import stack_samples

    return stack_samples([traj.sample(float(t)) for t in ts])


def _assert_same_samples(many, one, atol=1e-14):
    for field in ("pos", "vel", "acc", "rot", "omega", "domega"):
        a, b = getattr(many, field), getattr(one, field)
        assert (a is None) == (b is None), field
        if a is not None:
            assert a.shape == b.shape, field
            np.testing.assert_allclose(a, b, rtol=0, atol=atol, err_msg=field)


@settings(max_examples=40, deadline=None)
@given(p0=vec3, p1=vec3, w=vec3, duration=positive, t0=st.floats(-1.0, 1.0))
def test_sample_many_equals_sample_at_each_time(p0, p1, w, duration, t0):
    from hrp_qp_control.controller.reference import Constant, sample_many

    R0, R1 = pin.exp3(w), pin.exp3(w[::-1] * 0.7)
    trajectories = [
        LSPB(p0, p1, duration, t0=t0),
        LSPB(float(p0[0]), float(p1[0]), duration, t0=t0),  # a scalar
        OrientationLSPB(R0, R1, duration, t0=t0),
        PoseLSPB((p0, R0), (p1, R1), duration, t0=t0),
        through_waypoints(lambda a, b, d, t: LSPB(a, b, d, t0=t), p0, [duration, 2 * duration], [p1, p0], t0=t0),
        Constant(pos=p0, rot=R0),
    ]
    for traj in trajectories:
        start, end = getattr(traj, "t_start", t0), getattr(traj, "t_end", t0 + duration)
        # before, on and after each blend boundary and the ends, and a dense grid
        ts = np.concatenate([np.linspace(start - 0.1, end + 0.1, 157), [start, end, (start + end) / 2]])
        _assert_same_samples(traj.sample_many(ts), _per_sample(traj, ts))
        _assert_same_samples(sample_many(traj, ts), _per_sample(traj, ts))


def test_sample_many_falls_back_to_sample_for_a_users_reference():
    from hrp_qp_control.controller.reference import Sample, sample_many

    class Wave:  # a user's reference: sample() only
        def sample(self, t):
            return Sample(pos=np.array([math.sin(t), t]), vel=np.array([math.cos(t), 1.0]))

    got = sample_many(Wave(), [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(got.pos[:, 1], [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(got.acc, np.zeros((3, 2)))  # no acceleration given: zero
    assert got.rot is None and got.omega is None

    class Broken:
        def sample(self, t):
            return Sample(pos=np.zeros(2)) if t < 0.5 else Sample()

    with pytest.raises(ValueError, match="'pos' at some times only"):
        sample_many(Broken(), [0.0, 1.0])
