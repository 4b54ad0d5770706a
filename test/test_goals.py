"""Goal validation: each kind of bad goal is rejected with a reason; good goals pass."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrp_qp_control.tasking.goals import (
    ComGoal,
    GoalRejected,
    GoalValidator,
    PoseGoal,
    PoseTrajectoryGoal,
    PostureGoal,
    ReleaseContact,
    Support,
    convex_hull,
    foot_tasks,
    polygon_depth,
    sole_vertex_offsets,
)

UP = (0.0, 0.0, 0.0, 1.0)


@pytest.fixture(scope="module")
def validator(robot):
    return GoalValidator.from_robot(robot, com_margin=0.02)


def square(cx, cy, half):
    return np.array([[cx + dx, cy + dy, 0.0] for dx in (-half, half) for dy in (-half, half)])


@pytest.fixture
def support():
    return Support(frozenset({"left", "right"}), {"left": square(0.0, 0.1, 0.05), "right": square(0.0, -0.1, 0.05)})


def rejected(fn, *args):
    with pytest.raises(GoalRejected) as e:
        fn(*args)
    assert e.value.reason
    return e.value.reason


@pytest.mark.parametrize(
    "goal, words",
    [
        (ComGoal((0.0, math.nan, 0.8)), "NaN or inf"),
        (ComGoal((0.0, 0.0)), "expected 3 values"),
        (ComGoal((0.0, 0.0, 0.8), frame_id="base_link"), "must be given in frame 'world'"),
        (ComGoal((0.0, 0.0, 0.8), duration=-1.0), "duration"),
        (ComGoal((0.0, 0.0, 0.8), interpolation="cubic"), "interpolation"),
        (PoseGoal("left_hand", (0.2, math.inf, 0.8), UP), "NaN or inf"),
        (PoseGoal("left_elbow", (0.2, 0.4, 0.8), UP), "unknown pose task 'left_elbow'"),
        (PoseGoal("chest", (0.0, 0.0, 0.9), (0.0, 0.0, 0.0, 1.1)), "quaternion norm 1.1"),
        (PoseGoal("chest", (0.0, 0.0, 0.9), (0.0, 0.0, 0.0, 0.0)), "quaternion norm 0"),
        (PoseGoal("chest", (0.0, 0.0, 0.9), UP, frame_id="map"), "frame_id 'map'"),
        (PostureGoal(("WP", "KNEE"), (1.0,), ((0.1, 0.2),)), "unknown joint(s) ['KNEE']"),
        (PostureGoal(("WP",), (1.0,), ((math.radians(100),),)), "joint WP = 1.745 rad is outside [-0.5236, 1.571]"),
        (PostureGoal(("WP", "WR"), (1.0,), ((0.1,),)), "expected 1x2 values"),
        (PostureGoal(("WP",), (1.0, 0.5), ((0.1,), (0.2,))), "times must increase strictly"),
        (PostureGoal(("WP",), (0.0,), ((0.1,),)), "the first time must be > 0 s"),
        (PostureGoal(("WP", "WP"), (1.0,), ((0.1, 0.1),)), "named twice"),
        (PoseTrajectoryGoal("left_hand", (1.0, 1.0), ((0, 0, 1),) * 2, (UP,) * 2), "times must increase strictly"),
        (PoseTrajectoryGoal("left_hand", (1.0, 2.0), ((0, 0, 1),) * 2, (UP,)), "expected 2x4 values"),
        (PoseTrajectoryGoal("left_hand", (1.0,), ((0, 0, 1),), ((0, 0, 0, 2.0),)), "quaternion norm 2"),
        (ReleaseContact("middle"), "unknown sole 'middle'"),
        ("com 0 0 0.8", "unknown goal type str"),
    ],
)
def test_bad_goals_rejected_with_a_reason(validator, goal, words):
    assert words in rejected(validator.check, goal)


def test_good_goals_accepted_and_normalised(validator):
    d = validator.check(ComGoal((0.01, 0.0, 0.85), duration=2.0))
    np.testing.assert_array_equal(d["position"], [0.01, 0.0, 0.85])
    s = math.sin(math.radians(30)) * (1 + 5e-4)  # within the tolerance: normalised
    d = validator.check(PoseGoal("chest", (0.0, 0.0, 0.9), (0.0, s, 0.0, math.cos(math.radians(30)))))
    R = d["rotation"]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert math.degrees(math.atan2(R[0, 2], R[2, 2])) == pytest.approx(60.0, abs=0.1)
    d = validator.check(PostureGoal(("WP", "RKP"), (1.0, 2.0), ((0.1, 0.5), (0.2, 0.6))))
    assert d["positions"].shape == (2, 2)
    d = validator.check(PoseTrajectoryGoal("right_hand", (0.5, 1.0), ((0, 0, 1), (0, 0, 1.1)), (UP, UP)))
    assert len(d["rotations"]) == 2


def test_foot_goals_against_the_support(validator, support):
    assert validator.feet == {"left_foot": "left", "right_foot": "right"}
    validator.check_foot("left_foot", [0.07], support)  # lift with the other sole down: fine
    assert "would drag it" in rejected(validator.check_foot, "left_foot", [0.001], support)
    only_left = Support(frozenset({"left"}), support.vertices)
    assert "the only support" in rejected(validator.check_foot, "left_foot", [0.07], only_left)
    validator.check_foot("right_foot", [0.05, 0.0], only_left)  # the lifted foot moves freely
    assert "only support" in rejected(validator.check_release, "left", only_left)
    assert "not in contact" in rejected(validator.check_release, "right", only_left)


def test_com_goal_inside_the_support_polygon(validator, support):
    validator.check_com(np.array([0.0, 0.0, 0.8]), support, {"left", "right"})
    validator.check_com(np.array([0.02, 0.12, 0.8]), support, {"left"})
    reason = rejected(validator.check_com, np.array([0.0, 0.0, 0.8]), support, {"left"})
    assert "outside the support polygon of left" in reason
    reason = rejected(validator.check_com, np.array([0.04, 0.0, 0.8]), support, {"left", "right"})
    assert "depth 0.010 m < margin 0.02 m" in reason
    assert "no support polygon" in rejected(validator.check_com, np.zeros(3), support, set())


def test_convex_hull_and_depth_on_a_known_polygon():
    pts = np.array([[0, 0], [2, 0], [2, 1], [0, 1], [1, 0.5], [1, 0]])
    hull = convex_hull(pts)
    assert {tuple(p) for p in hull} == {(0, 0), (2, 0), (2, 1), (0, 1)}
    assert polygon_depth(hull, (1.0, 0.5)) == pytest.approx(0.5)
    assert polygon_depth(hull, (1.9, 0.5)) == pytest.approx(0.1)
    assert polygon_depth(hull, (3.0, 0.5)) == pytest.approx(-1.0)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(-100, 100), st.integers(-100, 100)), min_size=3, max_size=20, unique=True))
def test_hull_contains_every_point(points):
    pts = np.array(points, dtype=float)  # integer coordinates: exact orientation tests
    hull = convex_hull(pts)
    if len(hull) < 3:  # collinear input
        return
    edges = np.roll(hull, -1, axis=0) - hull
    assert np.all(edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1] - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0] > 0)
    assert all(polygon_depth(hull, p) >= -1e-9 for p in pts)


def test_sole_vertices_in_the_foot_frame_match_the_model(robot):
    feet = foot_tasks(robot)
    offsets = sole_vertex_offsets(robot, {sole: robot.frames[task] for task, sole in feet.items()})
    # the model's sole: 0.25 m x 0.14 m, its centre site in the middle, z = 0 on the sole surface
    for sole in ("left", "right"):
        v = offsets[sole]
        np.testing.assert_allclose(np.sort(np.abs(v[:, 0])), [0.125] * 4, atol=1e-9)
        np.testing.assert_allclose(np.abs(v[:, 1]), [0.07] * 4, atol=1e-9)
        np.testing.assert_allclose(v[:, 2], 0.0, atol=1e-9)
