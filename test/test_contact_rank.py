"""The soles' rows (34) cut to an independent subset where they are dependent (kernels.independent_rows,
compiled and as Python, and contact_rank.independent_rows_numpy) against the SVD: the rank, the rows
left out, the right-hand side projected on range(J); nothing written where every row is independent;
and the note a robot gets when its soles' rows are dependent at its start posture (Unitree H1, legs of
five joints) or none (the six-joint legs of the HRP-5P-like robot and of TALOS)."""

import numpy as np
import pytest

from hrp_qp_control.controller.qp import kernels
from hrp_qp_control.controller.qp.contact_rank import (
    DEPENDENT_ROW_TOLERANCE,
    dependent_soles_note,
    independent_rows_numpy,
)
from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.robot.dynamics import RobotDynamics
from hrp_qp_control.robot.model import build_controller_model, joint_map, start_configuration

TOL = DEPENDENT_ROW_TOLERANCE
NB = 6  # rows before the soles' (the underactuation rows (32)), untouched
VERSIONS = {
    "compiled": kernels.independent_rows,
    "python": kernels.independent_rows.py_func,
    "numpy": independent_rows_numpy,
}


def equality_rows(J, extra_cols=5, seed=0):
    """A_eq, b_eq with NB rows of their own, then J (zero on the variables' columns), random b."""
    rng = np.random.default_rng(seed)
    k, nv = J.shape
    A = np.zeros((NB + k + 3, nv + extra_cols))
    A[:NB] = rng.normal(size=(NB, nv + extra_cols))
    A[NB : NB + k, :nv] = J
    b = rng.normal(size=len(A))
    return A, b


def cut(version, A, b, k, nv):
    removed = np.full(k, -1, dtype=np.int64)
    kept = VERSIONS[version](A, b, NB, NB + k, nv, TOL, removed)
    return kept, removed


def sole_rows(robot: str):
    """The two soles' stacked rows (34) (LOCAL_WORLD_ALIGNED, as the QP has them) at the robot's start."""
    desc = RobotDescription.load(robot)
    model = build_controller_model(desc)
    dyn = RobotDynamics(model)
    dyn.update(start_configuration(desc, model), np.zeros(model.nv))
    fids = joint_map(desc, model).sole_frame_ids
    return dyn, fids, np.vstack([dyn.jacobian(f) for f in fids.values()])


@pytest.fixture(scope="module")
def h1():
    return sole_rows("h1")


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("robot", ["hrp5p_like", "talos"])
def test_independent_rows_are_left_bit_for_bit(version, robot):
    """Six-joint legs: every row independent, nothing written (the QP is the paper's, bit for bit)."""
    _, _, J = sole_rows(robot)
    A, b = equality_rows(J)
    A0, b0 = A.copy(), b.copy()
    kept, removed = cut(version, A, b, len(J), J.shape[1])
    assert kept == 12 and (removed == -1).all()
    assert A.tobytes() == A0.tobytes() and b.tobytes() == b0.tobytes()
    assert np.linalg.svd(J, compute_uv=False)[-1] > 10 * TOL  # and not near the tolerance


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("seed", range(5))
def test_dependent_rows_are_cut_to_the_rank_with_b_projected_on_the_range(version, seed):
    """J of 12 rows, rank 9 (three rows combinations of the others): 9 rows kept, each an original
    row, their b the SVD's projection of b on range(J); the rows before and the variables' columns
    untouched; the kept system's least-norm solution is J's least-squares one."""
    rng = np.random.default_rng(seed)
    nv, k = 25, 12
    J = rng.normal(size=(9, nv))
    J = np.vstack([J, rng.normal(size=(3, 9)) @ J])[rng.permutation(k)]
    A, b = equality_rows(J, seed=seed)
    A0, b0 = A.copy(), b.copy()
    kept, removed = cut(version, A, b, k, nv)
    assert kept == 9 == np.linalg.matrix_rank(J)
    left_out = removed[removed >= 0]
    assert len(left_out) == 3 and (np.diff(left_out) > 0).all() and (removed[3:] == -1).all()
    rows = np.setdiff1d(np.arange(k), left_out)
    np.testing.assert_array_equal(A[NB : NB + 9], A0[NB + rows])  # the kept rows themselves, in order
    np.testing.assert_array_equal(A[:NB], A0[:NB])
    np.testing.assert_array_equal(b[:NB], b0[:NB])
    U = np.linalg.svd(J)[0][:, :9]
    projected = U @ (U.T @ b0[NB : NB + k])
    np.testing.assert_allclose(b[NB : NB + 9], projected[rows], atol=1e-12 * np.abs(projected).max())
    a = np.linalg.pinv(A[NB : NB + 9, :nv]) @ b[NB : NB + 9]
    np.testing.assert_allclose(a, np.linalg.lstsq(J, b0[NB : NB + k], rcond=None)[0], atol=1e-10)
    np.testing.assert_allclose(J @ a, projected, atol=1e-10)  # the left-out rows hold too: consistent


@pytest.mark.parametrize("version", VERSIONS)
def test_a_row_is_dependent_within_the_tolerance_of_the_others_span(version):
    """A row at distance 0.3 tol from the span of the others: one row (of the combination) left
    out; at 3 tol none (the distance: the least-squares residual against the other rows)."""
    rng = np.random.default_rng(7)
    nv = 20
    base = rng.normal(size=(11, nv))
    off = rng.normal(size=nv)
    off -= base.T @ np.linalg.lstsq(base.T, off, rcond=None)[0]  # orthogonal to the others' span
    off /= np.linalg.norm(off)
    for factor, expected in ((0.3, 11), (3.0, 12)):
        J = np.vstack([base, rng.normal(size=11) @ base + factor * TOL * off])
        resid = J[-1] - J[:-1].T @ np.linalg.lstsq(J[:-1].T, J[-1], rcond=None)[0]
        assert np.linalg.norm(resid) == pytest.approx(factor * TOL)
        A, b = equality_rows(J)
        kept, removed = cut(version, A, b, 12, nv)
        assert kept == expected and np.count_nonzero(removed >= 0) == 12 - expected


@pytest.mark.parametrize("version", VERSIONS)
def test_the_h1_soles_rows_lose_one_at_the_start(version, h1):
    """Unitree H1 at its straight-legged start: 12 rows of rank 11 (smallest singular value ~1e-17);
    one row left out, the remaining 11 of rank 11 and their b the projection."""
    _, _, J = h1
    s = np.linalg.svd(J, compute_uv=False)
    assert s[-1] < 1e-12 and s[-2] > 5 * TOL
    A, b = equality_rows(J)
    b0 = b.copy()
    kept, removed = cut(version, A, b, 12, J.shape[1])
    assert kept == 11 and removed[0] in range(12) and (removed[1:] == -1).all()
    assert np.linalg.matrix_rank(A[NB : NB + 11, : J.shape[1]]) == 11
    U = np.linalg.svd(J)[0][:, :11]
    rows = np.setdiff1d(np.arange(12), removed[:1])
    np.testing.assert_allclose(b[NB : NB + 11], (U @ (U.T @ b0[NB : NB + 12]))[rows], atol=1e-12)


def test_the_compiled_and_numpy_versions_state_the_same_constraint(h1):
    """Which row a tie leaves out may differ between versions (left and right sole are mirror
    images); the constraint, its least-norm solution, is the same."""
    _, _, J = h1
    nv = J.shape[1]
    solutions = []
    for version in VERSIONS:
        A, b = equality_rows(J)
        kept, _ = cut(version, A, b, 12, nv)
        solutions.append(np.linalg.pinv(A[NB : NB + kept, :nv]) @ b[NB : NB + kept])
    for x in solutions[1:]:
        np.testing.assert_allclose(x, solutions[0], atol=1e-9)


def test_h1_is_told_which_soles_and_directions_are_dependent(h1):
    """One line: the soles' lateral translation and roll, left against right (the legs have no
    ankle roll: the hip's roll and the foot's sway are one motion for both legs at once)."""
    dyn, fids, _ = h1
    note = dependent_soles_note(dyn, fids)
    assert note is not None and "\n" not in note
    assert note.startswith("1 of the soles' 12 contact rows (34) dependent at the start posture")
    for part in ("left y +0.53", "left roll -0.46", "right y -0.53", "right roll +0.46"):
        assert part in note, note
    assert "pitch" not in note and " z " not in note


@pytest.mark.parametrize("robot", ["hrp5p_like", "talos"])
def test_six_joint_legs_get_no_note(robot):
    dyn, fids, _ = sole_rows(robot)
    assert dependent_soles_note(dyn, fids) is None
