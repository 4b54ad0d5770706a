"""TaskManager core and scenarios, driving a recording double of the controller API.

The double tracks perfectly: a task's measured value is its reference at t (its initial,
half-sitting value before any reference), so the contact logic can be checked against the CoM
and foot motions the references command.
"""

import copy
import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest
import yaml

from hrp_qp_control.tasking.goals import ComGoal, PoseGoal, PostureGoal, ReleaseContact, polygon_depth
from hrp_qp_control.controller.reference import Constant, Sample
from hrp_qp_control.robot.description import ConfigError
from hrp_qp_control.tasking.scenario import Scenario, keyframe_posture
from hrp_qp_control.robot.state import rotation_to_quaternion
from hrp_qp_control.tasking.task_manager import TaskManager, TaskManagerParams, measure
from hrp_qp_control.runtime.resources import config_path

from config_edits import edit_at

DT = 0.01


@pytest.fixture(scope="module")
def halfsit(robot):
    """Measured values of every task in the half-sitting keyframe (read from MuJoCo)."""
    m = mujoco.MjModel.from_xml_path(str(robot.model_path))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, robot.initial_keyframe))
    mujoco.mj_forward(m, d)
    out = {"com": Sample(pos=d.subtree_com[0].copy(), vel=np.zeros(3), acc=np.zeros(3))}
    for task, target in robot.frames.items():
        i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, target)
        if i >= 0:
            p, R = d.site_xpos[i].copy(), d.site_xmat[i].reshape(3, 3).copy()
        else:
            i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, target)
            p, R = d.xpos[i].copy(), d.xmat[i].reshape(3, 3).copy()
        out[task] = Sample(pos=p, vel=np.zeros(3), acc=np.zeros(3), rot=R, omega=np.zeros(3), domega=np.zeros(3))
    q = keyframe_posture(robot, robot.initial_keyframe)
    out["posture"] = Sample(pos=q, vel=np.zeros_like(q), acc=np.zeros_like(q))
    return out


class FakeController:
    def __init__(self, initial):
        self.initial, self.refs, self.calls, self.t = initial, {}, [], 0.0

    def set_reference(self, task, ref):
        self.calls.append(("reference", task))
        self.refs[task] = ref

    def set_task_gains(self, task, kp, kv):
        self.calls.append(("gains", task, kp, kv))

    def set_task_weight(self, task, weight):
        self.calls.append(("weight", task, weight))

    def set_task_active(self, task, active):
        self.calls.append(("active", task, active))

    def set_contact(self, sole, active):
        self.calls.append(("contact", sole, active))

    def current_value(self, task):
        ref = self.refs.get(task)
        return ref.sample(self.t) if ref is not None else self.initial[task]

    def of(self, kind):
        return [c[1:] for c in self.calls if c[0] == kind]


@pytest.fixture
def setup(robot, halfsit):
    ctrl = FakeController(halfsit)
    reasons = []
    tm = TaskManager(ctrl, robot, TaskManagerParams(release_timeout=3.0), on_reject=reasons.append)
    return tm, ctrl, reasons


def tick(tm, ctrl, t):
    ctrl.t = t
    tm.update(t, measure(ctrl, tm.tasks))


def run_until(tm, ctrl, t0, t1, dt=DT, stop=None):
    for t in np.arange(t0, t1, dt):
        tick(tm, ctrl, float(t))
        if stop is not None and stop():
            return float(t)
    return t1


def sole_centre(halfsit, side):
    return halfsit[f"{side}_foot"].pos


def quat(R):
    return rotation_to_quaternion(R)


def test_goals_applied_in_arrival_order(setup, halfsit):
    tm, ctrl, reasons = setup
    chest = halfsit["chest"]
    assert tm.submit(PoseGoal("chest", tuple(chest.pos), quat(pin.rpy.rpyToMatrix(0, 0.3, 0) @ chest.rot)))
    assert tm.submit(ComGoal(tuple(halfsit["com"].pos + [0.01, 0, 0])))
    assert tm.submit(PostureGoal(("WP",), (1.0,), ((0.2,),)))
    assert tm.submit(ComGoal(tuple(halfsit["com"].pos + [0.02, 0, 0])))
    assert ctrl.calls == []  # nothing happens before the tick
    tick(tm, ctrl, 0.0)
    assert ctrl.of("reference") == [("chest",), ("com",), ("posture",), ("com",)]
    assert not reasons
    # the later CoM goal is in force, and it started where the first one was at that time (its start)
    end = tm.references["com"].sample(10.0).pos
    np.testing.assert_allclose(end, halfsit["com"].pos + [0.02, 0, 0])


def test_a_new_goal_starts_from_the_current_reference(setup, halfsit):
    tm, ctrl, _ = setup
    c0 = halfsit["com"].pos
    tm.submit(ComGoal(tuple(c0 + [0.04, 0, 0]), duration=2.0))
    tick(tm, ctrl, 0.0)
    first = tm.references["com"]
    tm.submit(ComGoal(tuple(c0 + [0.0, 0.03, 0]), duration=2.0))
    tick(tm, ctrl, 1.0)
    second = tm.references["com"]
    assert second is not first
    np.testing.assert_allclose(second.sample(1.0).pos, first.sample(1.0).pos)
    np.testing.assert_allclose(second.sample(3.0).pos, c0 + [0.0, 0.03, 0])


def test_posture_goal_moves_only_the_named_joints(setup, halfsit, robot):
    tm, ctrl, _ = setup
    tm.submit(PostureGoal(("WP", "HY"), (1.0, 2.0), ((0.2, 0.1), (0.3, -0.1))))
    tick(tm, ctrl, 0.5)
    ref = tm.references["posture"]
    i_wp, i_hy = robot.joint_names.index("WP"), robot.joint_names.index("HY")
    q1, q2 = ref.sample(1.5).pos, ref.sample(2.5).pos
    assert (q1[i_wp], q1[i_hy]) == pytest.approx((0.2, 0.1))
    assert (q2[i_wp], q2[i_hy]) == pytest.approx((0.3, -0.1))
    others = np.setdiff1d(np.arange(robot.nj), [i_wp, i_hy])
    np.testing.assert_allclose(q2[others], halfsit["posture"].pos[others])


def test_bad_goal_rejected_and_references_kept(setup, halfsit):
    tm, ctrl, reasons = setup
    tm.submit(ComGoal(tuple(halfsit["com"].pos + [0.01, 0, 0])))
    tick(tm, ctrl, 0.0)
    held = tm.references["com"]
    assert not tm.submit(ComGoal((0.0, math.nan, 0.8)))
    assert not tm.submit(PoseGoal("chest", (0, 0, 1), (0, 0, 0, 1), frame_id="Body"))
    tick(tm, ctrl, 0.1)
    assert tm.rejections == 2 and len(reasons) == 2
    assert "frame 'world'" in tm.last_rejection
    assert tm.references["com"] is held and ctrl.of("reference") == [("com",)]
    status = tm.status().as_dict()
    assert status["rejections"] == 2 and status["last_rejection"] == tm.last_rejection
    assert status["active_contacts"] == ["left", "right"]


def test_state_dependent_rejections_at_the_tick(setup, halfsit):
    tm, ctrl, reasons = setup
    tm.submit(ComGoal((0.5, 0.0, 0.85)))  # numbers fine, but far in front of the feet
    tm.submit(ComGoal(tuple(halfsit["com"].pos), duration=0.01))  # no move: feasible
    tm.submit(ComGoal(tuple(halfsit["com"].pos + [0.05, 0, 0]), duration=0.05))  # too fast for amax
    tick(tm, ctrl, 0.0)
    assert "outside the support polygon of left+right" in reasons[0]
    assert "LSPB infeasible" in reasons[1] and "needs at least" in reasons[1]
    assert tm.rejections == 2


def test_lift_waits_for_the_com_over_the_other_sole(setup, halfsit):
    tm, ctrl, reasons = setup
    lf = halfsit["left_foot"]
    tm.submit(PoseGoal("left_foot", tuple(lf.pos + [0, 0, 0.07]), quat(lf.rot), duration=1.0))
    run_until(tm, ctrl, 0.0, 0.5)
    assert ctrl.of("contact") == [] and tm.status().pending_releases == ("left",)
    assert "waiting for the CoM" in tm.status().phase
    target = sole_centre(halfsit, "right").copy()
    target[2] = halfsit["com"].pos[2]
    tm.submit(ComGoal(tuple(target), duration=2.0))
    t_release = run_until(tm, ctrl, 0.5, 3.0, stop=lambda: ctrl.of("contact"))
    assert ctrl.of("contact") == [("left", False)] and not reasons
    # released at the first tick the CoM was margin-deep inside the right sole's polygon
    poly = tm.support().polygon({"right"})
    com = tm.references["com"]
    assert polygon_depth(poly, com.sample(t_release).pos) >= tm.params.com_margin
    assert polygon_depth(poly, com.sample(t_release - DT).pos) < tm.params.com_margin
    # the controller was told to release before the foot reference, which starts after the force ramp
    assert ctrl.calls[-2:] == [("contact", "left", False), ("reference", "left_foot")]
    foot = tm.references["left_foot"]
    assert foot.t_start == pytest.approx(t_release + tm.params.release_delay)
    np.testing.assert_allclose(foot.sample(t_release + 0.1).pos, lf.pos)
    np.testing.assert_allclose(foot.sample(foot.t_end).pos, lf.pos + [0, 0, 0.07])
    assert tm.status().active_contacts == ("right",)


def lift_left(tm, ctrl, halfsit, t0=0.0):
    target = sole_centre(halfsit, "right").copy()
    target[2] = halfsit["com"].pos[2]
    tm.submit(ComGoal(tuple(target), duration=1.5))
    lf = halfsit["left_foot"]
    tm.submit(PoseGoal("left_foot", tuple(lf.pos + [0, 0, 0.07]), quat(lf.rot), duration=1.0))
    return run_until(tm, ctrl, t0, t0 + 4.0)


def test_the_only_support_sole_cannot_lift(setup, halfsit):
    tm, ctrl, reasons = setup
    t = lift_left(tm, ctrl, halfsit)
    rf = halfsit["right_foot"]
    tm.submit(PoseGoal("right_foot", tuple(rf.pos + [0, 0, 0.05]), quat(rf.rot)))
    tm.submit(ReleaseContact("right"))
    tm.submit(ComGoal(tuple(halfsit["com"].pos)))  # between the feet: outside the right sole alone
    tick(tm, ctrl, t)
    assert "would lift the right sole, the only support" in reasons[0]
    assert "the right sole is the only support" in reasons[1]
    assert "outside the support polygon of right" in reasons[2]
    assert ctrl.of("contact") == [("left", False)]


def test_touch_down_re_establishes_contact(setup, halfsit):
    tm, ctrl, reasons = setup
    t = lift_left(tm, ctrl, halfsit)
    lf = halfsit["left_foot"]
    tm.submit(PoseGoal("left_foot", tuple(lf.pos), quat(lf.rot), duration=1.0))
    tick(tm, ctrl, t)
    down = tm.references["left_foot"]
    assert down.t_end == pytest.approx(t + 1.0)
    assert "touch-down" in tm.status().phase
    t_contact = run_until(tm, ctrl, t + DT, t + 2.0, stop=lambda: len(ctrl.of("contact")) == 2)
    assert ctrl.of("contact") == [("left", False), ("left", True)] and not reasons
    assert down.t_end <= t_contact < down.t_end + 2 * DT
    assert tm.status().active_contacts == ("left", "right") and "left_foot" not in tm.references


def test_a_foot_goal_on_the_ground_while_in_contact_is_rejected(setup, halfsit):
    tm, ctrl, reasons = setup
    lf = halfsit["left_foot"]
    tm.submit(PoseGoal("left_foot", tuple(lf.pos + [0.05, 0, 0]), quat(lf.rot)))
    tick(tm, ctrl, 0.0)
    assert "would drag it" in reasons[0] and ctrl.of("contact") == []


def test_a_lift_without_the_com_over_the_other_sole_times_out(setup, halfsit):
    tm, ctrl, reasons = setup
    tm.submit(ReleaseContact("left"))
    run_until(tm, ctrl, 0.0, 3.5)
    assert "did not come over the right sole within 3 s" in reasons[0]
    assert ctrl.of("contact") == [] and tm.status().pending_releases == ()


# ---- scenarios ----------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["bowing", "lifting_feet"])
def test_scenario_files_load(robot, name):
    s = Scenario.load(name, robot)
    assert s.name == name and s.phases
    assert s.nominal_starts()[0] == 0.0


def test_scenario_contents_match_the_paper(robot):
    bow = Scenario.load("bowing", robot)
    assert [p.name for p in bow.phases] == ["half_sitting", "bow", "return"]
    assert bow.gains_for("com", "a") == (50, 15) and bow.gains_for("chest", "b") == (100, 20)
    assert bow.phases[1].targets[0].interpolation == "step" and bow.phases[1].targets[0].rpy_deg == (0, 60, 0)
    lift = Scenario.load("lifting_feet", robot)
    assert len(lift.phases) == 9
    assert all(lift.gains_for(t, None) == (100, 20) for t in ("com", "posture", "chest", "left_foot"))
    assert [p.releases for p in lift.phases if p.releases] == [("left",), ("right",)]


def bowing_raw():
    with open(config_path("scenarios/bowing.yaml")) as f:
        return yaml.safe_load(f)


@pytest.mark.parametrize(
    "change, words",
    [
        (edit_at(["phases", 1, "targets", "chest", "rpy"], [0, 60, 0]), "phases[1].targets.chest.rpy"),
        (edit_at(["phases", 1, "durration"], 2.0), "phases[1].durration"),
        (edit_at(["phases", 0, "duration"], KeyError), "phases[0].duration"),
        (edit_at(["phases", 0, "duration"], -1), "phases[0].duration"),
        (edit_at(["phases", 1, "targets", "elbow"], {"offset": [0, 0, 0]}), "phases[1].targets.elbow"),
        (edit_at(["phases", 0, "targets", "posture", "keyframe"], "squat"), "phases[0].targets.posture.keyframe"),
        (edit_at(["phases", 1, "targets", "chest", "over_sole"], "left"), "phases[1].targets.chest.over_sole"),
        (edit_at(["phases", 1, "contacts"], {"middle": "release"}), "phases[1].contacts.middle"),
        (edit_at(["gains", "default"], KeyError), "gains.default"),
        (edit_at(["gain_sets", "b", "chest"], {"kp": 100}), "gain_sets.b.chest"),
        (edit_at(["default_gain_set"], "c"), "default_gain_set"),
        (edit_at(["speed"], 2), "speed"),
    ],
)
def test_bad_scenario_keys_fail_naming_the_key(robot, change, words):
    raw = change(copy.deepcopy(bowing_raw()))
    with pytest.raises(ConfigError) as e:
        Scenario.from_dict(raw, robot)
    assert words in str(e.value)


@pytest.mark.parametrize(
    "change, problem",
    [
        (edit_at(["phases", 0, "duration"], -1), "phases[0].duration: must be > 0, got -1.0"),
        (edit_at(["phases", 0, "duration"], KeyError), "phases[0].duration: missing"),
        (
            edit_at(["phases", 1, "targets", "chest", "rpy"], [0, 60, 0]),
            "phases[1].targets.chest.rpy: unknown key (known: [",
        ),
        (
            edit_at(["phases", 1, "targets", "chest", "rpy_deg"], [0, 60]),
            "phases[1].targets.chest.rpy_deg: needs a list of 3 numbers",
        ),
        (edit_at(["gain_sets", "b", "chest"], {"kp": 100}), "gain_sets.b.chest.kv: missing"),
        (edit_at(["speed"], 2), "speed: unknown key (known: ["),
        (edit_at(["phases"], []), "phases: must be a non-empty list"),
        (edit_at(["weights"], {"com": 0}), "weights.com: must be > 0, got 0.0"),
    ],
)
def test_scenario_errors_are_one_line_naming_the_key(robot, change, problem):
    raw = change(copy.deepcopy(bowing_raw()))
    with pytest.raises(ConfigError) as e:
        Scenario.from_dict(raw, robot, source=config_path("scenarios/bowing.yaml"))
    assert str(e.value).startswith(f"scenario file {config_path('scenarios/bowing.yaml')}: {problem}"), str(e.value)


def test_unknown_scenario_and_gain_set(setup):
    tm, _, _ = setup
    with pytest.raises(ConfigError, match="scenario file not found"):
        tm.run_scenario("dancing")
    with pytest.raises(ConfigError, match="gain set 'c'"):
        tm.run_scenario("bowing", "c")


def run_scenario(tm, ctrl, name, gain_set=None, t_max=40.0):
    run = tm.run_scenario(name, gain_set)
    phases, heights = [], []
    for t in np.arange(0.0, t_max, DT):
        tick(tm, ctrl, float(t))
        if not phases or phases[-1] != run.phase:
            phases.append(run.phase)
        heights.append(ctrl.current_value("left_foot").pos[2])
        if run.finished:
            break
    return run, phases, np.array(heights)


def test_a_goal_after_a_finished_scenario_takes_over_the_status(setup, halfsit):
    tm, ctrl, reasons = setup
    run, _, _ = run_scenario(tm, ctrl, "bowing", "b")
    assert run.completed and tm.status().phase == "completed" and tm.status().scenario == "bowing"
    t = run.phase_times[-1][2] + DT
    assert tm.submit(ComGoal(tuple(ctrl.current_value("com").pos + [0.02, 0, 0]), duration=1.0))
    tick(tm, ctrl, t)
    assert tm.status().phase == "moving" and tm.status().scenario is None and not reasons


def test_bowing_scenario_sets_gains_and_steps_the_chest(setup, halfsit):
    tm, ctrl, reasons = setup
    run, phases, _ = run_scenario(tm, ctrl, "bowing", "b")
    assert run.completed and not reasons
    assert phases == ["1/3 half_sitting", "2/3 bow", "3/3 return", "completed"]
    gains = {c[0]: c[1:] for c in ctrl.of("gains")}
    assert gains["chest"] == (100, 20) and gains["com"] == (50, 15) and gains["posture"] == (50, 15)
    assert set(gains) == set(tm.tasks)
    starts = [start for _, start, _ in run.phase_times]
    assert starts == pytest.approx([0.0, 1.0, 6.0], abs=DT)
    step = tm.references["chest"]  # the return step: back to the initial orientation
    assert isinstance(step, Constant)
    np.testing.assert_allclose(step.sample(0).rot, halfsit["chest"].rot, atol=1e-12)


def test_bowing_chest_reference_is_a_60_degree_step(setup):
    tm, ctrl, _ = setup
    run = tm.run_scenario("bowing", "a")
    for t in np.arange(0.0, 1.5, DT):
        tick(tm, ctrl, float(t))
    bow = tm.references["chest"]
    assert isinstance(bow, Constant) and run.phase == "2/3 bow"
    pitch = pin.rpy.matrixToRpy(bow.sample(0).rot)[1]
    assert math.degrees(pitch) == pytest.approx(60.0)


def test_lifting_feet_scenario_sequences_contacts(setup, halfsit):
    tm, ctrl, reasons = setup
    run, phases, heights = run_scenario(tm, ctrl, "lifting_feet")
    assert run.completed and not reasons, (run.phase, reasons)
    assert [p.split(" ", 1)[-1] for p in phases] == [
        "half_sitting",
        "hands_up",
        "com_over_right",
        "lift_left",
        "left_down",
        "com_over_left",
        "lift_right",
        "right_down",
        "return",
        "completed",
    ]
    assert ctrl.of("contact") == [("left", False), ("left", True), ("right", False), ("right", True)]
    assert heights.max() == pytest.approx(halfsit["left_foot"].pos[2] + 0.07)
    assert tm.status().active_contacts == ("left", "right")
    # everything returned to the initial values
    for task in ("com", "left_hand", "right_hand"):
        np.testing.assert_allclose(ctrl.current_value(task).pos, halfsit[task].pos, atol=1e-9)
    np.testing.assert_allclose(ctrl.current_value("posture").pos, halfsit["posture"].pos, atol=1e-9)


def test_a_rejected_scenario_goal_aborts_the_run(setup, robot):
    tm, ctrl, reasons = setup
    raw = bowing_raw()
    raw["phases"][1]["targets"] = {"com": {"position": [0.6, 0.0, 0.85]}}  # in front of the toes
    run = tm.run_scenario(Scenario.from_dict(raw, robot))
    for t in np.arange(0.0, 8.0, DT):
        tick(tm, ctrl, float(t))
    assert run.aborted and run.phase.startswith("aborted: bow: com goal")
    assert not run.completed and [name for name, _, _ in run.phase_times] == ["half_sitting", "bow"]
    assert "outside the support polygon" in reasons[0] and "com" not in tm.references


def test_a_tilted_sole_lands_on_its_lowest_corner(setup, halfsit):
    tm, ctrl, reasons = setup
    t = lift_left(tm, ctrl, halfsit)
    lf = halfsit["left_foot"]
    toe_down = pin.rpy.rpyToMatrix(0, math.radians(10), 0) @ lf.rot  # toe 0.125 sin(10 deg) = 22 mm below the centre
    tm.submit(PoseGoal("left_foot", tuple(lf.pos + [0, 0, 0.02]), quat(toe_down), duration=1.0))
    run_until(tm, ctrl, t, t + 1.5)
    assert ctrl.of("contact") == [("left", False), ("left", True)] and not reasons
    # the same centre height, sole level: still in the air, no contact
    ctrl2 = FakeController(halfsit)
    tm2 = TaskManager(ctrl2, tm.robot)
    t = lift_left(tm2, ctrl2, halfsit)
    tm2.submit(PoseGoal("left_foot", tuple(lf.pos + [0, 0, 0.02]), quat(lf.rot), duration=1.0))
    run_until(tm2, ctrl2, t, t + 1.5)
    assert ctrl2.of("contact") == [("left", False)] and tm2.status().active_contacts == ("right",)


# ---- a new simulation ---------------------------------------------------------------------------


def test_reset_drops_what_is_timed_on_the_old_simulation_and_keeps_queued_goals(setup, halfsit):
    tm, ctrl, reasons = setup
    tm.run_scenario("lifting_feet")
    run_until(tm, ctrl, 0.0, 30.0, stop=lambda: tm.status().phase.endswith("left_down"))
    assert tm.status().active_contacts == ("right",) and tm.contact_switch_pending
    c0 = halfsit["com"].pos
    tm.submit(ComGoal(tuple(c0 + [0.0, 0.02, 0.0]), duration=1.0))  # arrives with the old simulation gone
    tm.reset()
    # the new simulation starts at t = 0 in half-sitting, under a reset controller holding it
    ctrl.refs.clear()
    ctrl.calls.clear()
    tick(tm, ctrl, 0.0)
    status = tm.status()
    assert status.scenario is None and status.phase == "moving" and status.active_contacts == ("left", "right")
    assert set(tm.references) == {"com"} and ctrl.of("reference") == [("com",)]
    com = tm.references["com"]  # from the new measurement, on the new timeline
    np.testing.assert_allclose(com.sample(0.0).pos, c0)
    assert com.t_end == pytest.approx(1.0)
    run_until(tm, ctrl, DT, 3.0)
    assert tm.status().phase == "idle" and ctrl.of("contact") == [] and ctrl.of("reference") == [("com",)]
    assert not reasons


def test_reset_drops_a_pending_lift(setup):
    tm, ctrl, reasons = setup
    tm.submit(ReleaseContact("left"))
    tick(tm, ctrl, 0.0)
    assert tm.status().pending_releases == ("left",)
    tm.reset()
    run_until(tm, ctrl, 0.0, 5.0)  # past the release timeout: the dropped lift neither releases nor times out
    assert tm.status().pending_releases == () and ctrl.of("contact") == [] and not reasons
