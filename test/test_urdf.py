"""The robot's URDF (robot/urdf.py) against its MJCF, and the TF tree (ros/view/robot_model.py) against
pinocchio's forward kinematics of that URDF.

The URDF is parsed by pinocchio's URDF loader (an independent parser), posed at random configurations,
and its link, site and shape frames compared with MuJoCo's own kinematics of the MJCF; the /tf and
/tf_static messages the simulator would publish are composed from the world down and compared with
pinocchio's frames of the parsed URDF."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.robot.urdf import UrdfTree
from hrp_qp_control.ros.mcap_log import _factory
from hrp_qp_control.ros.view.robot_model import TfTree

from small_humanoid import write_small_humanoid

TOL = 1e-9
TETRAHEDRON = "v 0 0 0\nv 0.2 0 0\nv 0 0.1 0\nv 0 0 0.3\nv 0.05 0.05 0.02\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"


def _offbeat_robot(folder):
    """The small humanoid of a robot file, with what the packaged robots lack: welded joints (bodies
    without a joint), a hinge off its body's origin, an unlimited hinge, a slide joint, a sphere, an
    ellipsoid, a cylinder, a mesh."""
    robot = write_small_humanoid(folder, without=("hip_yaw",))
    model = folder / "models" / "little.xml"
    xml = model.read_text()
    xml = xml.replace(
        '<joint name="left_knee" axis="0 1 0"', '<joint name="left_knee" pos="0.01 -0.02 0.03" axis="0 1 0"'
    )
    xml = xml.replace(
        '<joint name="right_elbow" axis="0 1 0" range="-2.5 0"/>',
        '<joint name="right_elbow" axis="0 1 0" limited="false"/>',
    )
    xml = xml.replace(
        '<site name="left_palm" pos="0 0 -0.24"/>',
        '<site name="left_palm" pos="0 0 -0.24" euler="0.3 -0.2 1.1"/>'
        '<body name="left_slider" pos="0 0 -0.2"><inertial pos="0.01 0 0.02" mass="0.2" diaginertia="0.0001 0.0002 0.0003"/>'
        '<joint name="left_slide" type="slide" axis="0.6 0 0.8" range="-0.05 0.05"/>'
        '<geom type="sphere" size="0.02" pos="0.01 0 0"/><geom type="ellipsoid" size="0.01 0.02 0.03" euler="0.4 0 0"/>'
        '<geom type="cylinder" size="0.01 0.03" euler="0 1.2 0.3" pos="0 0.02 0"/></body>',
    )
    (folder / "models" / "tet.obj").write_text(TETRAHEDRON)
    xml = xml.replace("<worldbody>", '<asset><mesh name="tet" file="tet.obj" scale="1 2 0.5"/></asset><worldbody>')
    xml = xml.replace(
        '<geom type="box" size="0.09 0.14 0.16" pos="0 0 0.18"/>',
        '<geom type="box" size="0.09 0.14 0.16" pos="0 0 0.18"/>'
        '<geom type="mesh" mesh="tet" pos="0.1 0.02 0.3" euler="0.3 0.2 0.1"/>',
    )
    model.write_text(
        xml.replace("</actuator>", '<motor name="left_slide" joint="left_slide" ctrlrange="-50 50"/></actuator>')
    )
    return robot


@pytest.fixture(scope="module", params=["hrp5p_like", "talos", "h1", "file"])
def robot(request, tmp_path_factory):
    if request.param == "file":
        return RobotDescription.load(_offbeat_robot(tmp_path_factory.mktemp("robot")))
    return RobotDescription.load(request.param)


def _random_pose(desc, m, rng):
    """A random configuration: MuJoCo's qpos and the URDF model's joint positions by name."""
    qpos = m.qpos0.copy()
    base = m.body(desc.floating_base_body).jntadr[0]
    a = m.jnt_qposadr[base]
    qpos[a : a + 3] = rng.normal(size=3)
    quat = rng.normal(size=4)
    qpos[a + 3 : a + 7] = quat / np.linalg.norm(quat)
    by_name = {}
    for j in range(m.njnt):
        if j == base:
            continue
        low, high = m.jnt_range[j] if m.jnt_limited[j] else (-np.pi, np.pi)
        qpos[m.jnt_qposadr[j]] = by_name[m.joint(j).name] = rng.uniform(low, high)
    return qpos, by_name


def _pin_q(model, qpos_base, by_name):
    q = pin.neutral(model)
    q[:3], q[3:7] = qpos_base[:3], [*qpos_base[4:7], qpos_base[3]]  # (w, x, y, z) -> (x, y, z, w)
    for name, value in by_name.items():
        joint = model.joints[model.getJointId(name)]
        if joint.nq == 2:  # a continuous joint: (cos, sin)
            q[joint.idx_q : joint.idx_q + 2] = np.cos(value), np.sin(value)
        else:
            q[joint.idx_q] = value
    return q


def _se3(xyz, quat_wxyz) -> pin.SE3:
    return pin.SE3(pin.Quaternion(*quat_wxyz).normalized().toRotationMatrix(), np.asarray(xyz, float))


def test_the_urdf_has_the_mjcfs_names_limits_and_inertias(robot):
    tree = UrdfTree(robot)
    doc = ET.fromstring(tree.xml())
    m = mujoco.MjModel.from_xml_path(str(robot.model_path))
    joints = {j.get("name"): j for j in doc.findall("joint")}
    links = {l.get("name") for l in doc.findall("link")}
    for b in range(1, m.nbody):
        assert m.body(b).name in links
    for s in range(m.nsite):
        assert m.site(s).name in links and joints[f"{m.site(s).name}_fixed"].get("type") == "fixed"
    for j in range(m.njnt):
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            continue
        el = joints[m.joint(j).name]
        kind = "prismatic" if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE else "revolute"
        if not m.jnt_limited[j]:
            assert el.get("type") == "continuous"
            continue
        assert el.get("type") == kind
        limit = el.find("limit")
        assert (float(limit.get("lower")), float(limit.get("upper"))) == tuple(m.jnt_range[j])
    for name, torque in zip(robot.joint_names, robot.torque_limits):
        assert float(joints[name].find("limit").get("effort")) == torque
    # pinocchio's URDF loader: the same joints and, link by link, the MJCF's masses and inertias
    model = pin.buildModelFromXML(tree.xml(), pin.JointModelFreeFlyer())
    assert {model.names[i] for i in range(2, model.njoints)} == {j.name for j in tree.movable}
    mj_model = pin.buildModelFromMJCF(str(robot.model_path))
    assert sum(i.mass for i in model.inertias) == pytest.approx(float(np.sum(m.body_mass)), abs=1e-9)
    for i in range(2, model.njoints):
        k = mj_model.getJointId(model.names[i])
        assert model.inertias[i].mass == pytest.approx(mj_model.inertias[k].mass, abs=1e-9)


def test_the_urdfs_kinematics_are_the_mjcfs_at_random_configurations(robot):
    tree = UrdfTree(robot)
    model = pin.buildModelFromXML(tree.xml(), pin.JointModelFreeFlyer())
    data = model.createData()
    m = mujoco.MjModel.from_xml_path(str(robot.model_path))
    d = mujoco.MjData(m)
    a = m.jnt_qposadr[m.body(robot.floating_base_body).jntadr[0]]
    rng = np.random.default_rng(27)
    for _ in range(5):
        qpos, by_name = _random_pose(robot, m, rng)
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        pin.framesForwardKinematics(model, data, _pin_q(model, qpos[a : a + 7], by_name))
        for b in range(1, m.nbody):
            j = m.body_jntadr[b]
            on_joint = m.jnt_pos[j] if j >= 0 and m.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE else np.zeros(3)
            f = data.oMf[model.getFrameId(m.body(b).name)]
            R = d.xmat[b].reshape(3, 3)
            # the link's frame sits on the body's joint
            assert np.abs(f.translation - (d.xpos[b] + R @ on_joint)).max() < TOL
            assert np.abs(f.rotation - R).max() < TOL
        for s in range(m.nsite):
            f = data.oMf[model.getFrameId(m.site(s).name)]
            assert np.abs(f.translation - d.site_xpos[s]).max() < TOL
            assert np.abs(f.rotation - d.site_xmat[s].reshape(3, 3)).max() < TOL
    # each box, sphere and cylinder of the MJCF has a visual of its size at its place
    pin.framesForwardKinematics(model, data, _pin_q(model, qpos[a : a + 7], by_name))
    doc = ET.fromstring(tree.xml())
    shapes = {}
    for link in doc.findall("link"):
        oMl = data.oMf[model.getFrameId(link.get("name"))]
        for v in link.findall("visual"):
            o = v.find("origin")
            xyz = np.array(o.get("xyz").split(), float)
            rpy = np.array(o.get("rpy").split(), float)
            world = oMl * pin.SE3(pin.rpy.rpyToMatrix(rpy), xyz)
            shape = v.find("geometry")[0]
            shapes.setdefault(shape.tag, []).append((world, shape.attrib))
    G = mujoco.mjtGeom
    for g in range(m.ngeom):
        kind = G(m.geom_type[g])
        if m.geom_bodyid[g] == 0 or kind not in (G.mjGEOM_BOX, G.mjGEOM_SPHERE, G.mjGEOM_CYLINDER):
            continue
        tag = {G.mjGEOM_BOX: "box", G.mjGEOM_SPHERE: "sphere", G.mjGEOM_CYLINDER: "cylinder"}[kind]
        here = [
            (w, attr)
            for w, attr in shapes.get(tag, [])
            if np.abs(w.translation - d.geom_xpos[g]).max() < TOL
            and np.abs(w.rotation - d.geom_xmat[g].reshape(3, 3)).max() < TOL
        ]
        size = m.geom_size[g]
        want = {
            "box": {"size": 2 * size},
            "sphere": {"radius": size[:1]},
            "cylinder": {"radius": size[:1], "length": 2 * size[1:2]},
        }[tag]
        assert any(
            all(np.allclose(np.array(attr[k].split(), float), v) for k, v in want.items()) for _, attr in here
        ), m.geom(g).name


def test_the_tf_tree_is_pinocchios_forward_kinematics_of_the_urdf(robot):
    """/tf (every movable joint, and world -> base_link) and /tf_static, composed from the world down,
    are pinocchio's frames of the parsed URDF: every link, within 1e-9."""
    tree = UrdfTree(robot)
    model = pin.buildModelFromXML(tree.xml(), pin.JointModelFreeFlyer())
    data = model.createData()
    tf = TfTree(
        tree, robot.joint_names, _factory("geometry_msgs/msg/TransformStamped"), _factory("tf2_msgs/msg/TFMessage")
    )
    m = mujoco.MjModel.from_xml_path(str(robot.model_path))
    a = m.jnt_qposadr[m.body(robot.floating_base_body).jntadr[0]]
    rng = np.random.default_rng(9)
    for _ in range(5):
        qpos, by_name = _random_pose(robot, m, rng)
        base = qpos[a : a + 7]
        positions = [by_name[n] for n in robot.joint_names]
        msg = tf.fill(123_456_789_012, base[:3], [*base[4:7], base[3]], positions)
        static = tf.fill_static(0)
        q = _pin_q(model, base, {n: by_name[n] for n in robot.joint_names})
        pin.framesForwardKinematics(model, data, q)
        parent_of = {}
        for t in [*msg.transforms, *static.transforms]:
            r, p = t.transform.rotation, t.transform.translation
            parent_of[t.child_frame_id] = (t.header.frame_id, _se3((p.x, p.y, p.z), (r.w, r.x, r.y, r.z)))
        assert all(t.header.stamp.sec == 123 and t.header.stamp.nanosec == 456_789_012 for t in msg.transforms)
        assert set(parent_of) == set(tree.links)  # every link, each once
        for link in tree.links:
            pose, frame = pin.SE3.Identity(), link
            while frame != "world":
                frame, step = parent_of[frame]
                pose = step * pose
            f = data.oMf[model.getFrameId(link)]
            assert np.abs(pose.translation - f.translation).max() < TOL, link
            assert np.abs(pose.rotation - f.rotation).max() < TOL, link


def test_the_mcap_log_has_the_robot_description_and_every_link_on_tf(tmp_path):
    from mcap.reader import make_reader

    from hrp_qp_control.experiments.closed_loop import TickLog
    from hrp_qp_control.ros.mcap_log import typestore, write_closed_loop

    desc = RobotDescription.load("talos")
    tree = UrdfTree(desc)
    nj = desc.nj
    log = TickLog.allocate(3, 7 + nj, 6 + nj, nj, tuple(desc.soles), ("com",))
    log.n, log.t[:] = 3, [0.0, 0.005, 0.01]
    log.q[:, 6] = 1.0
    log.q[:, 7:] = np.random.default_rng(1).uniform(-0.3, 0.3, (3, nj))
    path = tmp_path / "run.mcap"
    counts = write_closed_loop(
        path,
        log,
        joint_names=desc.joint_names,
        sole_frames={s: desc.soles[s].center_site for s in desc.soles},
        tau_measured=np.zeros((3, nj)),
        mode="passivity",
        period=0.005,
        robot=desc,
    )
    assert (counts["/robot_description"], counts["/tf_static"], counts["/tf"]) == (1, 1, 3)
    with open(path, "rb") as f:
        messages = {}
        for schema, channel, m in make_reader(f).iter_messages(topics=["/robot_description", "/tf", "/tf_static"]):
            messages.setdefault(channel.topic, []).append(typestore().deserialize_cdr(m.data, schema.name))
    urdf = messages["/robot_description"][0].data
    model = pin.buildModelFromXML(urdf, pin.JointModelFreeFlyer())
    assert {model.names[i] for i in range(2, model.njoints)} == set(desc.joint_names)
    children = {t.child_frame_id for t in messages["/tf_static"][0].transforms}
    for k, tf in enumerate(messages["/tf"]):
        assert children | {t.child_frame_id for t in tf.transforms} == set(tree.links)
        moving = {t.child_frame_id: t for t in tf.transforms}
        j = tree.movable[5]
        angle = log.q[k, 7 + desc.joint_names.index(j.name)]
        r = moving[j.child].transform.rotation
        want = pin.Quaternion(*j.quat).toRotationMatrix() @ pin.AngleAxis(angle, j.axis).toRotationMatrix()
        assert np.abs(pin.Quaternion(r.w, r.x, r.y, r.z).toRotationMatrix() - want).max() < TOL


def test_a_mesh_is_its_file_where_mujoco_puts_it(tmp_path):
    """MuJoCo moves a mesh's vertices to its inertial frame: the URDF's visual, applied to the file's
    scaled vertices, puts them where MuJoCo does."""
    desc = RobotDescription.load(_offbeat_robot(tmp_path))
    tree = UrdfTree(desc)
    model = pin.buildModelFromXML(tree.xml(), pin.JointModelFreeFlyer())
    data = model.createData()
    m = mujoco.MjModel.from_xml_path(str(desc.model_path))
    d = mujoco.MjData(m)
    a = m.jnt_qposadr[m.body(desc.floating_base_body).jntadr[0]]
    qpos, by_name = _random_pose(desc, m, np.random.default_rng(5))
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    pin.framesForwardKinematics(model, data, _pin_q(model, qpos[a : a + 7], by_name))
    (g,) = [g for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH]
    link = next(l for l in ET.fromstring(tree.xml()).findall("link") if l.find("visual/geometry/mesh") is not None)
    assert link.get("name") == m.body(m.geom_bodyid[g]).name
    visual = next(v for v in link.findall("visual") if v.find("geometry/mesh") is not None)
    mesh = visual.find("geometry/mesh")
    assert mesh.get("filename") == (tmp_path / "models" / "tet.obj").resolve().as_uri()
    o = visual.find("origin")
    frame = data.oMf[model.getFrameId(link.get("name"))] * pin.SE3(
        pin.rpy.rpyToMatrix(np.array(o.get("rpy").split(), float)), np.array(o.get("xyz").split(), float)
    )
    file_vertices = np.array([l.split()[1:] for l in TETRAHEDRON.splitlines() if l.startswith("v ")], float)
    scaled = file_vertices * np.array(mesh.get("scale").split(), float)
    ours = scaled @ frame.rotation.T + frame.translation
    k = m.geom_dataid[g]
    compiled = m.mesh_vert[m.mesh_vertadr[k] : m.mesh_vertadr[k] + m.mesh_vertnum[k]]
    mujocos = compiled @ d.geom_xmat[g].reshape(3, 3).T + d.geom_xpos[g]
    assert len(compiled) == len(file_vertices)
    # MuJoCo keeps the vertices in float32: each of ours within that of one of its own
    assert all(np.abs(mujocos - v).max(axis=1).min() < 1e-6 for v in ours)
