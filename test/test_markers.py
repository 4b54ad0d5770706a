"""The controller's markers (ros/view/markers.py): the support polygon against scipy's convex hull,
the array's markers, and the scene of a real controller step against independent kinematics
(MuJoCo's sole vertex sites) and the step's own command; the MCAP log's markers."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest
from scipy.spatial import ConvexHull

from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.ros.mcap_log import _factory
from hrp_qp_control.ros.view import markers as mk

TYPES = tuple(_factory(t) for t in mk.MARKER_TYPES)


def test_the_support_polygon_is_the_convex_hull_in_x_y():
    rng = np.random.default_rng(3)
    for _ in range(20):
        points = np.column_stack([rng.normal(size=(12, 2)), rng.uniform(0, 0.01, 12)])
        hull = mk.support_polygon(points)
        want = ConvexHull(points[:, :2])
        assert np.array_equal(hull[0], hull[-1])  # closed
        assert {tuple(p) for p in hull[:-1]} == {tuple(points[i]) for i in want.vertices}  # each with its z
        xy = hull[:, :2]
        area = 0.5 * np.sum(xy[:-1, 0] * xy[1:, 1] - xy[1:, 0] * xy[:-1, 1])
        assert area == pytest.approx(want.volume)  # counter-clockwise: a positive area
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 0], [1, 0.5, 0]], float)
    assert len(mk.support_polygon(square)) == 5  # collinear and inner points are not vertices


def test_the_array_shows_the_scene_and_deletes_what_it_lacks():
    s = mk.MarkerSet(TYPES, {"left": "L_sole_center", "right": "R_sole_center"}, ("left_hand",))
    M = TYPES[0]
    scene = mk.Scene(
        com=np.array([0.01, 0.02, 0.8]),
        com_target=np.array([0.0, 0.0, 0.8]),
        support=np.array([[0, 0, 0], [0.2, 0, 0], [0.2, 0.1, 0], [0, 0.1, 0]], float),
        calculated={"left": np.array([1.0, 2.0, 500.0]), "right": np.array([0.0, 0.0, 0.0])},
        measured={"left": np.array([0.0, 0.0, 480.0]), "right": None},
        targets={"left_hand": (np.array([0.3, 0.2, 1.0]), np.array([0.0, 0.0, 0.0, 1.0]))},
    )
    array = s.fill(2_500_000_000, scene)
    by = {m.ns: m for m in array.markers}
    assert (
        len({m.id for m in array.markers}) == len(array.markers) == 8
    )  # com, its target, the polygon, 2 x 2 forces, a target
    assert all((m.header.stamp.sec, m.header.stamp.nanosec) == (2, 500_000_000) for m in array.markers)
    com = by["com"]
    assert (com.type, com.action, com.header.frame_id) == (M.SPHERE, M.ADD, "world")
    assert (com.pose.position.x, com.pose.position.y, com.pose.position.z) == (0.01, 0.02, 0.8)
    poly = by["support_polygon"]
    assert poly.type == M.LINE_STRIP and len(poly.points) == 5
    arrow = by["force_calculated/left"]
    assert (arrow.type, arrow.header.frame_id) == (M.ARROW, "L_sole_center")
    tip = arrow.points[1]
    assert (tip.x, tip.y, tip.z) == pytest.approx((1e-3, 2e-3, 0.5))  # FORCE_SCALE m per N
    assert by["force_measured/left"].action == M.ADD and by["force_measured/right"].action == M.DELETE
    assert by["target/left_hand"].action == M.ADD and by["target/left_hand"].pose.orientation.w == 1.0
    # a later scene without a CoM target nor a polygon: those two are deleted, the rest shown
    array = s.fill(2_600_000_000, mk.Scene(com=np.zeros(3)))
    by = {m.ns: m for m in array.markers}
    assert by["com"].action == M.ADD
    assert all(by[n].action == M.DELETE for n in ("com_target", "support_polygon", "target/left_hand"))


def test_the_scene_of_a_controller_step_is_its_state_and_command():
    """A standing step of the real controller: the CoM and the forces are the command's, the polygon
    the hull of both soles' vertex sites where MuJoCo puts them, the targets the tasks' references."""
    from hrp_qp_control.controller.config import ControllerConfig
    from hrp_qp_control.controller.controller import WholeBodyController
    from hrp_qp_control.experiments.closed_loop import ClosedLoop
    from sim_bridge.params import SimParams
    from sim_bridge.simulator import Simulator

    desc = RobotDescription.load("hrp5p_like")
    ctrl = WholeBodyController(desc, ControllerConfig.load())
    sim = Simulator(desc, SimParams())
    state = ClosedLoop(sim, ctrl).robot_state()
    ctrl.reset(state)
    cmd = ctrl.step(state, state.t)
    targets = mk.target_tasks(ctrl)
    assert set(targets) == set(mk.TARGET_ROLES)  # the packaged tasks on hands and feet
    scene = mk.controller_scene(ctrl, cmd, state.t, {"left": None, "right": None}, targets)
    assert np.array_equal(scene.com, cmd.com)
    assert all(np.array_equal(scene.calculated[s], cmd.expected_wrenches[s][:3]) for s in desc.soles)
    assert all(cmd.expected_wrenches[s][2] > 0 for s in desc.soles)  # both soles loaded standing
    m, d = sim.mj_model, sim.mj_data
    mujoco.mj_kinematics(m, d)
    sites = np.array([d.site(v).xpos for sole in desc.soles.values() for v in sole.vertex_sites])
    assert np.abs(mk.support_polygon(scene.support) - mk.support_polygon(sites)).max() < 1e-9
    com = ctrl.tasks["com"].sample(state.t).pos
    assert np.array_equal(scene.com_target, com)
    # the feet's pose tasks are off while their soles are in contact; the hands' hold their poses
    assert scene.targets["left_foot"] is None and scene.targets["right_foot"] is None
    hand = ctrl.tasks["left_hand"].current_value(ctrl.dyn)
    assert np.allclose(scene.targets["left_hand"][0], hand.pos, atol=1e-12)


def test_the_mcap_log_has_the_markers_of_the_logged_ticks(tmp_path):
    import pinocchio as pin
    from mcap.reader import make_reader

    from hrp_qp_control.experiments.closed_loop import TickLog
    from hrp_qp_control.robot.model import build_controller_model, start_configuration
    from hrp_qp_control.ros.mcap_log import MARKERS_PERIOD_S, typestore, write_closed_loop

    desc = RobotDescription.load("hrp5p_like")
    model = build_controller_model(desc)
    q0 = start_configuration(desc, model)
    n, nj, soles = 50, desc.nj, tuple(desc.soles)
    log = TickLog.allocate(n, model.nq, model.nv, nj, soles, ("com",))
    log.n, log.t[:] = n, np.arange(n) * 0.005
    log.q[:] = q0
    log.com[:] = [0.01, 0.0, 0.8]
    log.wrench_expected[:, :, 2] = [[400.0, 0.0]] * n  # the QP loads the first sole only
    log.wrench_measured[:, :, 2] = 390.0
    com_target = np.full((n, 3), np.nan)
    com_target[20:] = [0.02, 0.0, 0.8]  # the CoM task from tick 20 on
    path = tmp_path / "run.mcap"
    counts = write_closed_loop(
        path,
        log,
        joint_names=desc.joint_names,
        sole_frames={s: desc.soles[s].center_site for s in soles},
        tau_measured=np.zeros((n, nj)),
        mode="passivity",
        period=0.005,
        desired={"com": (com_target, None)},
        robot=desc,
    )
    assert counts[mk.MARKERS] == int(np.ceil(n * 0.005 / MARKERS_PERIOD_S)) == 2
    with open(path, "rb") as f:
        arrays = [
            (m.log_time, typestore().deserialize_cdr(m.data, s.name))
            for s, _, m in make_reader(f).iter_messages(topics=[mk.MARKERS])
        ]
    data = model.createData()
    pin.framesForwardKinematics(model, data, q0)
    loaded = np.array([data.oMf[model.getFrameId(v)].translation for v in desc.soles[soles[0]].vertex_sites])
    for (t, array), k in zip(arrays, (0, 40)):
        assert t == k * 5_000_000
        by = {m.ns: m for m in array.markers}
        p = by["com"].pose.position
        assert (p.x, p.y, p.z) == (0.01, 0.0, 0.8)
        assert by["com_target"].action == (by["com_target"].ADD if k >= 20 else by["com_target"].DELETE)
        poly = np.array([(pt.x, pt.y, pt.z) for pt in by["support_polygon"].points])
        assert np.abs(poly - mk.support_polygon(loaded)).max() < 1e-12
        tip = by[f"force_measured/{soles[1]}"].points[1]
        assert tip.z == pytest.approx(390.0 * mk.FORCE_SCALE)


@pytest.mark.slow
def test_the_docs_picture_is_drawn_from_the_messages(tmp_path):
    """The docs' view (experiments/report/viewer_figure.py): every URDF link placed by the tree, the
    markers of the standing robot with its hand target, drawn with the markers' colours."""
    import matplotlib.image as mpimg

    from hrp_qp_control.experiments.report import viewer_figure as vf

    urdf, transforms, array = vf.viewer_messages("hrp5p_like")
    links = {link.get("name") for link in ET.fromstring(urdf).findall("link")}
    assert set(transforms) == links
    shown = {m.ns for m in array.markers if m.action == m.ADD}
    assert {"com", "com_target", "support_polygon", "target/left_hand"} <= shown
    assert {f"force_{kind}/{s}" for kind in ("calculated", "measured") for s in ("left", "right")} <= shown
    hand = next(m for m in array.markers if m.ns == "target/left_hand").pose.position
    palm = vf._world(RobotDescription.load("hrp5p_like").frames["left_hand"], transforms)[:3, 3]
    assert np.linalg.norm(np.array([hand.x, hand.y, hand.z]) - palm) > 0.05  # the target apart from the hand
    image = mpimg.imread(vf.draw(urdf, transforms, array, tmp_path / "view.png"))[..., :3]
    for color in (mk.COLORS["force_calculated"], mk.COLORS["force_measured"], mk.COLORS["support_polygon"]):
        assert np.any(np.abs(image - np.array(color[:3])).max(axis=-1) < 0.08), color


def test_every_float_field_is_a_python_float():
    """rclpy's message classes refuse an int or a numpy scalar in a float64 field: the array and the
    TF tree set Python floats only."""
    from hrp_qp_control.robot.urdf import UrdfTree
    from hrp_qp_control.ros.view.robot_model import TfTree

    s = mk.MarkerSet(TYPES, {"left": "L_sole_center"}, ("left_hand",))
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    scene = mk.Scene(
        com=np.zeros(3),
        com_target=np.ones(3),
        support=square,
        calculated={"left": np.array([0.0, 0.0, 400.0])},
        measured={"left": np.array([0.0, 0.0, 390.0])},
        targets={"left_hand": (np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]))},
    )
    floats = []
    for m in s.fill(1, scene).markers:
        floats += [m.scale.x, m.scale.y, m.scale.z, m.color.r, m.color.g, m.color.b, m.color.a]
        p, o = m.pose.position, m.pose.orientation
        floats += [p.x, p.y, p.z, o.x, o.y, o.z, o.w] + [c for pt in m.points for c in (pt.x, pt.y, pt.z)]
    desc = RobotDescription.load("talos")
    tf = TfTree(
        UrdfTree(desc),
        desc.joint_names,
        *(_factory(t) for t in ("geometry_msgs/msg/TransformStamped", "tf2_msgs/msg/TFMessage")),
    )
    q = np.zeros(7 + desc.nj)
    q[6] = 1.0
    for t in [*tf.fill(1, q[:3], q[3:7], q[7:]).transforms, *tf.fill_static(0).transforms]:
        tr, r = t.transform.translation, t.transform.rotation
        floats += [tr.x, tr.y, tr.z, r.x, r.y, r.z, r.w]
    assert floats and all(type(x) is float for x in floats), {type(x) for x in floats}
