"""Controller dynamics against independent references: MuJoCo's mass matrix, finite differences."""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from hrp_qp_control.robot.dynamics import RobotDynamics
from hrp_qp_control.robot.state import mujoco_to_pinocchio


@pytest.fixture(scope="module")
def dyn(desc):
    return RobotDynamics(pin.buildModelFromMJCF(str(desc.model_path)))


def random_state(dyn, desc, seed):
    """Half-sitting plus noise: a non-trivial configuration and a brisk velocity."""
    rng = np.random.default_rng(seed)
    mm = mujoco.MjModel.from_xml_path(str(desc.model_path))
    md = mujoco.MjData(mm)
    mujoco.mj_resetDataKeyframe(mm, md, 0)
    md.qpos[7:] += rng.uniform(-0.3, 0.3, mm.nv - 6)
    md.qvel[:] = rng.normal(0, 1.0, mm.nv)
    mujoco.mj_forward(mm, md)
    q, v = mujoco_to_pinocchio(md.qpos, md.qvel)
    return q, v, mm, md


def test_mass_matrix_matches_mujoco_with_armature(dyn, desc):
    q, v, mm, md = random_state(dyn, desc, 0)
    dyn.update(q, v)
    M_mj = np.zeros((mm.nv, mm.nv))
    mujoco.mj_fullM(mm, md, M_mj)
    T = np.eye(mm.nv)
    T[:3, :3] = md.xmat[1].reshape(3, 3)  # pinocchio's base linear velocity is in the body frame
    M_ref = T.T @ M_mj @ T
    np.testing.assert_allclose(dyn.M, M_ref, atol=1e-10)
    np.testing.assert_allclose(dyn.M, dyn.M.T, atol=0)
    np.testing.assert_allclose(dyn.C @ v + dyn.g, dyn.nle, atol=1e-9)
    b = np.random.default_rng(0).normal(size=dyn.nv)
    np.testing.assert_allclose(M_ref @ dyn.solve_mass(b), b, atol=1e-9)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_mdot_minus_2c_is_skew_symmetric(dyn, desc, seed):
    q, v, _, _ = random_state(dyn, desc, seed)
    h = 1e-6
    Ms = []
    for sign in (-1, 1):
        dyn.update(pin.integrate(dyn.model, q, sign * h * v), v)
        Ms.append(dyn.M.copy())
    Mdot = (Ms[1] - Ms[0]) / (2 * h)
    dyn.update(q, v)
    N = Mdot - 2 * dyn.C
    scale = np.abs(Mdot).max()
    assert scale > 1.0  # the test is not vacuous
    np.testing.assert_allclose(N + N.T, 0, atol=1e-6 * scale)
    # The check can fail: a symmetric perturbation of C breaks the property.
    C_bad = dyn.C + np.outer(np.ones(dyn.nv), np.ones(dyn.nv)) * 0.01
    Nb = Mdot - 2 * C_bad
    assert np.abs(Nb + Nb.T).max() > 1e3 * 1e-6 * scale


@pytest.mark.parametrize("frame", ["R_hand", "L_sole_center", "Chest_Link2", "Body"])
def test_frame_drift_is_jdot_v(dyn, desc, frame):
    q, v, _, _ = random_state(dyn, desc, 4)
    fid = dyn.frame_id(frame)
    h = 1e-6
    V = []
    for sign in (-1, 1):
        dyn.update(pin.integrate(dyn.model, q, sign * h * v), v)
        V.append(dyn.jacobian(fid) @ v)
    fd = (V[1] - V[0]) / (2 * h)
    dyn.update(q, v)
    np.testing.assert_allclose(dyn.velocity(fid), dyn.jacobian(fid) @ v, atol=1e-12)
    np.testing.assert_allclose(dyn.drift(fid), fd, atol=1e-5 * max(1.0, np.abs(fd).max()))


def test_com_drift_is_jcom_dot_v(dyn, desc):
    q, v, _, _ = random_state(dyn, desc, 5)
    h = 1e-6
    V = []
    for sign in (-1, 1):
        dyn.update(pin.integrate(dyn.model, q, sign * h * v), v)
        V.append(dyn.com_jacobian @ v)
    fd = (V[1] - V[0]) / (2 * h)
    dyn.update(q, v)
    np.testing.assert_allclose(dyn.com_velocity, dyn.com_jacobian @ v, atol=1e-12)
    np.testing.assert_allclose(dyn.com_drift, fd, atol=1e-5 * max(1.0, np.abs(fd).max()))


@pytest.mark.parametrize("seed", [4, 5])
def test_in_place_views_match_fresh_computations_bit_for_bit(dyn, desc, seed):
    """What the tick reads in place (M as data.M, frame poses as views, C on the tick's own Data)
    equals, to the last bit, the same quantities computed afresh on a Data of their own."""
    q, v, _, _ = random_state(dyn, desc, seed)
    model = dyn.model
    fids = [dyn.frame_id(name) for name in desc.frames.values()]
    views = [dyn.pose(f) for f in fids]  # taken before the update: they must follow it
    dyn.update(q, v)
    ref = model.createData()
    M_ref = pin.crba(model, ref, q, pin.Convention.WORLD).copy()
    assert dyn.M.flags.c_contiguous and np.array_equal(dyn.M, M_ref) and np.array_equal(dyn.M, dyn.M.T)
    pin.forwardKinematics(model, ref, q, v, np.zeros(dyn.nv))
    pin.computeJointJacobians(model, ref, q)
    pin.updateFramePlacements(model, ref)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def frame_terms(data):
        return [
            (
                pin.getFrameJacobian(model, data, f, lwa),
                pin.getFrameJacobian(model, data, f, pin.ReferenceFrame.LOCAL),
                pin.getFrameClassicalAcceleration(model, data, f, lwa).vector,
            )
            for f in fids
        ]

    before = frame_terms(dyn.data)
    C = dyn.C.copy()  # computed now, on the tick's Data
    for (R, p), f in zip(views, fids):
        assert np.array_equal(R, ref.oMf[f].rotation) and np.array_equal(p, ref.oMf[f].translation)
    for a, b in zip(frame_terms(dyn.data), before):  # computing C left the frame terms alone
        assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert np.array_equal(dyn.M, M_ref)
    assert np.array_equal(C, pin.computeCoriolisMatrix(model, model.createData(), q, v))
    nle = model.createData()
    assert np.array_equal(dyn.nle, pin.nonLinearEffects(model, nle, q, v))
