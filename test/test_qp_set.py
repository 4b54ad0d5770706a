"""The recorded QP test set (bench/qp_set.py) and `hrpqp bench --solvers` over it: the file holds
what it says (feasible and infeasible QPs, references that solve them, the working sets of the
previous solutions), and the solver bench tells an exact backend from an inexact one and every
infeasible QP from a solved one (correctness only: no time is asserted)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from hrp_qp_control.controller.qp.problem import QPProblem
from hrp_qp_control.controller.qp.solver import QPSettings
from hrp_qp_control.experiments.bench import qp_set
from hrp_qp_control.experiments.bench.solvers import (
    RESIDUAL_BAR,
    TORQUE_BAR,
    available,
    compare,
    run_repeat,
    summarise,
)

HEADER, QPS = qp_set.load()


def test_the_set_holds_every_kind_of_recorded_qp():
    segments = {q.segment.split("/")[0] for q in QPS}
    assert segments == {"bench", "lifting_feet", "infeasible"}
    assert {q.problem.A.shape[0] for q in QPS} == {12, 18}  # one and two soles in contact
    assert {q.problem.H.shape[0] for q in QPS} == {53, 73}  # the wrench and pyramid models
    infeasible = [q for q in QPS if not q.feasible]
    assert 0 < len(infeasible) < len(QPS) and all(q.segment.startswith("infeasible/") for q in infeasible)
    assert HEADER["provenance"]["command"].startswith("hrpqp bench --record-qps")
    assert all(q.first == (i == 0 or QPS[i - 1].segment != q.segment) for i, q in enumerate(QPS))


def test_each_reference_solves_its_qp_and_the_infeasible_ones_are_infeasible():
    """Every feasible QP's stored reference meets its constraints; HiGHS, run again here on every
    fifth QP, agrees with the stored verdict."""
    for q in QPS:
        if q.feasible:
            p, x = q.problem, q.x_ref
            assert np.abs(p.A @ x - p.b).max() < 1e-8
            assert np.all(p.C @ x <= p.u + 1e-8) and np.all(p.C @ x >= p.l - 1e-8)
            assert np.all(x <= p.u_box + 1e-8) and np.all(x >= p.l_box - 1e-8)
    for q in QPS[::5]:
        assert qp_set.feasible(q.problem) == q.feasible


def test_each_previous_solution_solved_the_previous_qp_and_its_working_set_is_stored():
    """Within a segment, a QP's prev_x is the controller's solution of the QP before it (feasible
    there within the solver's tolerance) and prev_working_set the rows active at it."""
    checked = 0
    for before, q in zip(QPS, QPS[1:]):
        if q.first or not before.feasible:
            continue
        p, x = before.problem, q.prev_x
        assert np.abs(p.A @ x - p.b).max() < 1e-5
        np.testing.assert_array_equal(q.prev_working_set, qp_set.working_set(p, x))
        checked += 1
    assert checked > 200


def test_the_working_set_marks_the_bounds_a_point_meets():
    p = QPProblem(
        np.eye(2),
        np.zeros(2),
        np.zeros((0, 2)),
        np.zeros(0),
        np.array([[1.0, 1.0]]),
        np.array([-1.0]),
        np.array([1.0]),
        np.array([0.0, -np.inf]),
        np.array([np.inf, 2.0]),
    )
    np.testing.assert_array_equal(qp_set.working_set(p, np.array([0.0, 1.0])), [1, -1, 0])
    np.testing.assert_array_equal(qp_set.working_set(p, np.array([0.5, 0.5])), [1, 0, 0])
    np.testing.assert_array_equal(qp_set.working_set(p, np.array([0.2, -1.2])), [-1, 0, 0])


def test_a_saved_set_loads_back_the_same(tmp_path):
    """save then load: every array and particular of each QP, and the provenance, unchanged
    (the file holds no pickled object: np.load reads it with allow_pickle=False)."""
    arrays = lambda q: (*q.problem, q.prev_x, q.prev_working_set, q.x_ref)
    particulars = lambda q: (q.feasible, q.n_torque_rows, q.segment, q.tick, q.first)
    kept = [QPS[0], next(q for q in QPS if not q.feasible), QPS[-1]]
    path = tmp_path / "set.npz"
    qp_set.save(kept, path, {"command": "test"})
    header, back = qp_set.load(path)
    assert header["provenance"] == {"command": "test"} and len(back) == len(kept)
    for q, b in zip(kept, back):
        assert particulars(q) == particulars(b)
        for a, c in zip(arrays(q), arrays(b)):
            assert a.dtype == c.dtype
            np.testing.assert_array_equal(a, c)


def _segments(*names):
    return [q for q in QPS if q.segment in names]


def test_the_solver_bench_tells_exact_from_inexact_and_finds_every_infeasible_qp():
    names, _ = available(["proxsuite", "daqp", "daqp_reduced"])
    qps = _segments("bench/wrench/passivity", "lifting_feet/pyramid/switch1", "infeasible/wrench")
    runs = run_repeat(qps, names, QPSettings())
    out = {n: summarise([runs[n]]) for n in names}
    for n in names:
        f, i = out[n]["feasible"], out[n]["infeasible"]
        assert f["qps"] + i["qps"] == len(qps) - 3  # each segment's first QP warms the solvers
        assert i["qps"] == 20 and i["reported_solved"] == 0
        assert all(r["wall_s"] > 0 for r in runs[n])
    for n in ("daqp", "daqp_reduced"):  # exact: machine precision, the reference's torques
        f = out[n]["feasible"]
        assert out[n]["passes_bar"] and f["solved"] == f["qps"]
        assert f["primal_max"] < 1e-9 and f["dual_max"] < 1e-9 and f["torque_err_max_nm"] < 1e-6
    p = out["proxsuite"]["feasible"]  # within its own tolerance, not the reference's torques
    assert p["primal_max"] <= RESIDUAL_BAR and p["dual_max"] <= RESIDUAL_BAR
    assert p["torque_err_max_nm"] > 1e-6
    c = compare([runs["daqp"]], [runs["daqp_reduced"]])
    assert c["both_solved"] == out["daqp"]["feasible"]["qps"] and c["torque_diff_max_nm"] < TORQUE_BAR * 1e-3


@pytest.mark.slow
def test_hrpqp_bench_solvers_writes_the_table_and_the_json(tmp_path):
    out, plot = tmp_path / "s.json", tmp_path / "s.png"
    entry = "import sys; from hrp_qp_control.cli import main; sys.exit(main(sys.argv[1:]))"
    done = subprocess.run(
        [sys.executable, "-c", entry, "bench", "--solvers", "--tiny", "--json", str(out), "--plot", str(plot)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    r = json.loads(out.read_text())
    assert r["provenance"]["command"].startswith("hrpqp bench --solvers")
    assert {"proxsuite", "daqp", "quadprog"} <= set(r["solvers"]) and "daqp" in r["reduced_vs_full"]
    assert "daqp" in r["passing"] and r["fastest_passing"] in r["passing"]
    assert "daqp" in done.stdout and plot.read_bytes()[:4] == b"\x89PNG"
