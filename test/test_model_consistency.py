"""MuJoCo (the simulator) and pinocchio (the controller's model) describe the same robot.

At random configurations and velocities, after the free-joint state conversion of
docs/architecture.md section 5: mass matrix, bias forces, centre of mass and sole-site Jacobians agree.
"""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from hrp_qp_control.robot.model import build_controller_model, joint_map
from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.robot.state import pinocchio_to_mujoco, quat_wxyz_to_rot

N_SAMPLES = 5


@pytest.fixture(scope="module")
def models():
    desc = RobotDescription.load()
    m = mujoco.MjModel.from_xml_path(str(desc.model_path))
    pm = build_controller_model(desc, mass_error=0.0)
    return desc, m, pm, joint_map(desc, pm)


def random_states(desc, pm, rng):
    lo, hi = desc.position_limits.T
    for _ in range(N_SAMPLES):
        q = pin.neutral(pm)
        q[:3] = rng.uniform(-1, 1, 3)
        quat = rng.normal(size=4)
        q[3:7] = quat / np.linalg.norm(quat)  # xyzw
        q[7:] = rng.uniform(lo, hi)
        v = rng.normal(size=pm.nv)
        yield q, v


def T_matrix(q, nv):
    """qvel_mujoco = T v_pinocchio, T = blockdiag(R, I3, I)."""
    T = np.eye(nv)
    T[:3, :3] = quat_wxyz_to_rot(q[6], *q[3:6])
    return T


def mujoco_at(m, q, v):
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = pinocchio_to_mujoco(q, v)
    mujoco.mj_forward(m, d)
    return d


def test_joint_order_and_mass(models):
    desc, m, pm, jm = models
    assert jm.identity  # this model lists its motors in tree order
    assert pm.nq == m.nq and pm.nv == m.nv
    total = sum(pm.inertias[i].mass for i in range(pm.njoints))
    assert total == pytest.approx(104.835, abs=1e-9)
    assert np.allclose(pm.armature[jm.v_idx], desc.armature)


def test_mass_matrix(models):
    desc, m, pm, _ = models
    pd = pm.createData()
    for q, v in random_states(desc, pm, np.random.default_rng(1)):
        d = mujoco_at(m, q, v)
        M_mj = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M_mj)
        T = T_matrix(q, m.nv)
        M_pin = pin.crba(pm, pd, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        assert np.allclose(M_pin, T.T @ M_mj @ T, atol=1e-10, rtol=0)


def test_bias_forces(models):
    """nle_pin = T^T (bias_mj + M_mj Tdot v) with Tdot v = [R (omega x v_lin); 0]: MuJoCo's qacc
    is the world-frame p'' while pinocchio's base acceleration is the body-frame spatial one."""
    desc, m, pm, _ = models
    pd = pm.createData()
    for q, v in random_states(desc, pm, np.random.default_rng(2)):
        d = mujoco_at(m, q, v)
        M_mj = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M_mj)
        T = T_matrix(q, m.nv)
        Tdot_v = np.zeros(m.nv)
        Tdot_v[:3] = T[:3, :3] @ np.cross(v[3:6], v[:3])
        expected = T.T @ (d.qfrc_bias + M_mj @ Tdot_v)
        assert np.allclose(pin.nonLinearEffects(pm, pd, q, v), expected, atol=1e-8, rtol=1e-10)


def test_centre_of_mass(models):
    desc, m, pm, _ = models
    pd = pm.createData()
    for q, v in random_states(desc, pm, np.random.default_rng(3)):
        d = mujoco_at(m, q, v)
        assert np.allclose(pin.centerOfMass(pm, pd, q), d.subtree_com[0], atol=1e-12)


def test_sole_site_jacobians(models):
    """pinocchio LOCAL_WORLD_ALIGNED J (w.r.t. v) equals MuJoCo's [jacp; jacr] (w.r.t. qvel) T."""
    desc, m, pm, jm = models
    pd = pm.createData()
    for q, v in random_states(desc, pm, np.random.default_rng(4)):
        d = mujoco_at(m, q, v)
        T = T_matrix(q, m.nv)
        pin.computeJointJacobians(pm, pd, q)
        pin.updateFramePlacements(pm, pd)
        for sole in desc.soles.values():
            for site in (sole.center_site, *sole.vertex_sites):
                jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
                mujoco.mj_jacSite(m, d, jacp, jacr, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site))
                fid = pm.getFrameId(site)
                J = pin.getFrameJacobian(pm, pd, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
                assert np.allclose(J, np.vstack([jacp, jacr]) @ T, atol=1e-10), site
                assert np.allclose(pd.oMf[fid].translation, d.site_xpos[m.site(site).id], atol=1e-12)
        assert set(jm.sole_frame_ids) == set(desc.soles)


def test_height_with_legs_extended(models):
    """1.819 m from the sole bottoms to the highest geom point with every joint at 0."""
    desc, m, _, _ = models
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    top = -np.inf
    for g in range(m.ngeom):
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
            continue
        # the geoms' axis-aligned half extent in z (boxes, capsules, cylinders)
        R, size = d.geom_xmat[g].reshape(3, 3), m.geom_size[g]
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            half = np.abs(R[2]) @ size
        else:
            half = abs(R[2, 2]) * size[1] + (
                size[0] if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE else size[0] * np.hypot(R[2, 0], R[2, 1])
            )
        top = max(top, d.geom_xpos[g][2] + half)
    soles = [m.geom(s.geom).id for s in desc.soles.values()]
    bottom = min(d.geom_xpos[g][2] - np.abs(d.geom_xmat[g].reshape(3, 3)[2]) @ m.geom_size[g] for g in soles)
    assert top - bottom == pytest.approx(1.819, abs=1e-3)


def test_keyframe_puts_the_soles_on_the_floor(models):
    desc, m, _, _ = models
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key(desc.initial_keyframe).id)
    mujoco.mj_forward(m, d)
    for s in desc.soles.values():
        assert d.site_xpos[m.site(s.center_site).id][2] == pytest.approx(0.0, abs=1e-6)
