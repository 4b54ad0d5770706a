"""`hrpqp sweep`: the same seeds give the same sweep.json on local worker processes and on a Dask
cluster (a LocalCluster of two workers); the outputs and the success criterion."""

import json
import os

import pytest

from hrp_qp_control.cli import main as hrpqp
from hrp_qp_control.experiments.report.runs import RUN_ENV, isolated, success

pytestmark = pytest.mark.slow

# Tiny: two modes x one torque scale x two seeds, 2 s each (into the hands-up move).
ARGS = ["sweep", "--seeds", "2", "--torque-scales", "0.9", "--modes", "decoupled", "passivity", "--duration", "2.0"]


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep_local")
    assert hrpqp(ARGS + ["--jobs", "2", "--out", str(out)]) == 0
    return out


def test_local_sweep_outputs(local_sweep):
    sweep = json.loads((local_sweep / "sweep.json").read_text())
    assert sweep["modes"] == ["decoupled", "passivity"] and sweep["seeds"] == [0, 1]
    assert sweep["torque_scales"] == [0.9]
    assert [(r["mode"], r["seed"]) for r in sweep["runs"]] == [
        ("decoupled", 0),
        ("decoupled", 1),
        ("passivity", 0),
        ("passivity", 1),
    ]
    for r in sweep["runs"]:
        assert r["duration_s"] == pytest.approx(2.0) and not r["fell"]
        # a run cut before the scenario's end has not completed it: not a success
        assert r["completed"] is False and r["success"] is False
    # the seeds are different mass draws: different tracking
    dec = [r["com_xy_rms_m"] for r in sweep["runs"] if r["mode"] == "decoupled"]
    assert dec[0] != dec[1]
    assert sweep["success_rate"] == {"decoupled": {"0.9": 0.0, "all": 0.0}, "passivity": {"0.9": 0.0, "all": 0.0}}
    for name in ("sweep.md", "sweep_success_decoupled.png", "sweep_success_passivity.png"):
        assert (local_sweep / name).stat().st_size > 0
    assert "| decoupled | 0/2 (0%) | 0/2 (0%) |" in (local_sweep / "sweep.md").read_text()
    assert not (local_sweep / "report.md").exists()  # no reproduction in that directory


def test_dask_cluster_gives_the_same_sweep_json(local_sweep, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        assert hrpqp(ARGS + ["--scheduler", cluster.scheduler_address, "--out", str(tmp_path)]) == 0
    dask, local = (json.loads((d / "sweep.json").read_text()) for d in (tmp_path, local_sweep))
    assert "--scheduler" in dask.pop("provenance")["command"] and "--jobs" in local.pop("provenance")["command"]
    assert dask == local


def test_each_executor_s_pool_runs_what_the_caller_picks_next():
    """The pool `margin --refine` chooses its runs from: submit, wait for the first done, read it."""
    import math

    from hrp_qp_control.experiments.report.runs import DaskExecutor, LocalExecutor

    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        for executor in (LocalExecutor(2), DaskExecutor(cluster.scheduler_address)):
            with executor.pool() as pool:
                assert pool.slots == 2
                futures = [pool.submit(math.sqrt, x) for x in (4.0, 9.0)]
                done = pool.wait_first(futures)
                assert done and done <= set(futures)
                assert sorted(f.result() for f in futures) == [2.0, 3.0]


def test_success_is_completed_without_fall_nor_torque_limit_violation():
    ok = {"completed": True, "fell": False, "torque_limit_violations": 0}
    assert success(ok)
    assert not success({**ok, "torque_limit_violations": 3})
    assert not success({**ok, "fell": True})
    assert not success({**ok, "completed": False})


def test_each_run_has_its_own_process_and_fixed_environment():
    assert isolated(os.getpid) != os.getpid()
    assert isolated(os.getenv, "PYTHONHASHSEED") == RUN_ENV["PYTHONHASHSEED"]
    assert isolated(os.getenv, "OPENBLAS_NUM_THREADS") == "1"
    with pytest.raises(RuntimeError, match="failed in its process"):
        isolated(int, "not a number")
