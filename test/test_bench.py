"""`hrpqp bench --tiny`: every measurement of the benchmark runs and reports a finite, positive
figure (never a time assertion: timing lives in the benchmark, not in tests)."""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from hrp_qp_control.experiments.bench.suite import figures

pytestmark = pytest.mark.slow

ENTRY = "import sys; from hrp_qp_control.cli import main; sys.exit(main(sys.argv[1:]))"


@pytest.fixture(scope="module")
def bench_run(tmp_path_factory):
    """(the JSON report, the bytes of the --plot figure) of one tiny run."""
    d = tmp_path_factory.mktemp("bench")
    out, plot = d / "bench.json", d / "bench.png"
    done = subprocess.run(
        [sys.executable, "-c", ENTRY, "bench", "--tiny", "--json", str(out), "--plot", str(plot)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "ours passivity, wrench (headline)" in done.stdout  # the table
    return json.loads(out.read_text()), plot.read_bytes()


@pytest.fixture(scope="module")
def report(bench_run):
    return bench_run[0]


def test_the_plot_is_a_png_with_every_controller(bench_run):
    from hrp_qp_control.experiments.bench.plot import _rows

    report, png = bench_run
    assert png.startswith(b"\x89PNG") and len(png) > 10_000
    labels = [label for label, _, _ in _rows(report)]
    assert labels == [
        "ours, none, wrench",
        "ours, decoupled, wrench",
        "ours, passivity, wrench",
        "ours, passivity, pyramid",
        "floor, wrench: pinocchio + cold QP",
        "floor, pyramid: pinocchio + cold QP",
    ]


def test_report_has_the_issue_shape(report):
    assert {"median_us", "p99_us", "max_us"} <= set(report["ours"])
    assert report["ours"]["contact_model"] == "wrench" and report["ours"] == report["ours_wrench"]
    assert report["ours_pyramid"]["contact_model"] == "pyramid"
    assert report["ours_wrench"]["qp_size"]["n"] == report["ours_pyramid"]["qp_size"]["n"] - 20  # 6 vs 16 per sole
    assert report["tsid"] is None and report["placo"] is None  # no --peers
    assert {"median_us", "p99_us", "pinocchio", "qp_cold", "own_over_pinocchio_same_ticks"} <= set(report["floor"])
    assert report["floor_pyramid"]["own_over_pinocchio_same_ticks"]["median"] > 0
    for key in ("own_pinocchio_calls", "own_python_numpy"):
        assert report["floor"][key]["median_us"] > 0
    assert report["floor"]["contact_model"] == "wrench" and report["floor_pyramid"]["contact_model"] == "pyramid"
    peer_ratios = {f"{tag}_over_{p}" for tag in ("ours", "ours_pyramid") for p in ("tsid", "placo")}
    assert set(report["ratios"]) == peer_ratios | {
        f"{tag}_{what}" for tag in ("ours", "ours_pyramid") for what in ("over_floor", "overhead_over_pinocchio")
    }
    assert report["ratios_paired"] == dict.fromkeys(peer_ratios)
    assert report["max_tick_us"] == report["worst_tick"]["wrench"]["max_tick_us"]
    for worst in report["worst_tick"].values():
        assert set(worst) >= {"com_1000km", "gains_1e12", "infeasible", "max_tick_us", "cpu_max_tick_us"}
    assert set(report["peers_reasons"]) == {"tsid", "placo"}
    assert {"inprocess_rtf", "nodes_rtf", "roundtrip_median_us"} <= set(report["closed_loop"])
    assert set(report["modes"]) == {"none", "decoupled", "passivity"}
    for mode in report["modes"].values():
        assert set(mode["breakdown"]) == {"dynamics", "assembly", "solve", "torque"}


def test_every_reported_figure_is_finite_and_positive(report):
    found = figures(report)
    assert len(found) > 50
    reported = [(path, x) for path, x in found if x is not None]
    bad = [(path, x) for path, x in reported if not (math.isfinite(x) and x > 0)]
    assert not bad
    # not measured without --peers, and only those
    missing = {path for path, x in found if x is None}
    assert missing == (
        {
            f"{key}.{tag}_over_{peer}"
            for key in ("ratios", "ratios_paired")
            for tag in ("ours", "ours_pyramid")
            for peer in ("tsid", "placo")
        }
        | {f"ratios_cpu.ours_over_{peer}" for peer in ("tsid", "placo")}
    )


def test_the_tiny_runs_control_the_robot(report):
    for mode in report["modes"].values():
        assert mode["steps"] == 200 and not mode["fell"] and mode["qp_failures"] == 0
    assert report["floor"]["qp_cold"]["unsolved"] == 0 and report["floor_pyramid"]["qp_cold"]["unsolved"] == 0
    for model in ("wrench", "pyramid"):
        assert report[f"ours_{model}"]["qp_failures"] == 0 and not report[f"ours_{model}"]["fell"]
        # every pathological episode took the failure path, within the iteration caps
        for name in ("com_1000km", "gains_1e12", "infeasible"):
            episode = report["worst_tick"][model][name]
            assert episode["qp_failures"] >= 20 and episode["max_qp_outer_iterations"] <= 12
    assert not report["closed_loop"]["inprocess"]["fell"]
    nodes = report["closed_loop"]["nodes"]
    assert not nodes["fell"] and nodes["exit_codes"] == {"task_manager": 0, "controller": 0, "sim_bridge": 0}


def test_the_nodes_run_on_each_backend_lockstep_and_realtime(report):
    from hrp_qp_control.experiments.bench.closed_loop_bench import rclpy_missing

    ros = report["closed_loop"]["ros_path"]
    measured = ["dds"] + (["rclpy"] if rclpy_missing() is None else [])
    if "rclpy" not in measured:
        assert "does not import" in ros["rclpy"]["reason"]
    else:
        assert ros["rclpy_over_dds_lockstep_rtf"] > 0
    for backend in measured:
        b = ros[backend]
        assert b["nodes_lockstep_rtf"] == b["lockstep"]["rtf"] > 0
        for run, mode in ((b["lockstep"], "lockstep"), (b["realtime"], "realtime")):
            assert run["backend"] == backend and run["mode"] == mode and not run["fell"]
            assert run["exit_codes"] == {"task_manager": 0, "controller": 0, "sim_bridge": 0}
            assert run["roundtrip_median_us"] <= run["roundtrip_p99_us"] <= run["roundtrip_max_us"]
        assert b["realtime_skipped_ticks"] == b["realtime"]["skipped_ticks"] >= 0
        assert b["realtime_stale_episodes"] == b["realtime"]["stale_episodes"] >= 0
        # the simulator's wait for the controller's first command: held, timed, not an episode
        assert 0 <= b["realtime_first_command_at"] == b["realtime"]["first_command_at"] < b["realtime"]["simulated_s"]
        assert b["realtime_roundtrip_max_us"] == b["realtime"]["roundtrip_max_us"]
    assert report["closed_loop"]["nodes"] == ros["dds"]["lockstep"]


def test_the_goal_flood_loses_nothing_and_stops_cleanly(report):
    flood = report["closed_loop"]["goal_flood"]
    assert flood["goals"] == 500 and flood["alive"]
    assert flood["exit_codes"] == {"task_manager": 0, "controller": 0, "sim_bridge": 0}
    assert flood["during"]["diagnostics"] > 0 and flood["before"]["diagnostics"] > 0


def test_the_floods_diagnostics_run_through_the_first_one_after_it():
    from hrp_qp_control.experiments.bench.goal_flood import _through_first_after

    diags = [(t, {"i": t}) for t in (1.0, 2.0, 3.0, 4.0, 5.0)]
    assert [d["i"] for d in _through_first_after(diags, 2.0, 3.5)] == [2.0, 3.0, 4.0]
    assert [d["i"] for d in _through_first_after(diags, 2.5, 2.6)] == [3.0]  # a flood shorter than a period
    assert _through_first_after(diags, 6.0, 7.0) == []


def test_nodes_ab_alternates_the_trees_and_names_their_commits(tmp_path, monkeypatch):
    """The paired harness: A B B A over two trees, each run's commit and the command without paths."""
    from hrp_qp_control.experiments.bench import nodes_ab

    calls = []

    def fake_run(tree, backend, realtime, seconds):  # a node run is minutes: the order is what is tested
        calls.append(tree)
        return {"rtf": 1.0}

    monkeypatch.setattr(nodes_ab, "run_in", fake_run)
    repo = str(Path(__file__).resolve().parents[1])
    out = tmp_path / "ab.json"
    assert nodes_ab.main([repo, str(tmp_path), "--pairs", "2", "--mode", "lockstep", "--json", str(out)]) == 0
    assert calls == [repo, str(tmp_path), str(tmp_path), repo]
    report = json.loads(out.read_text())
    assert [r["label"] for r in report["runs"]] == ["A", "B", "B", "A"]
    assert len(report["commits"]["A"]) == 40 and report["commits"]["B"] == "unknown"  # tmp_path: no git
    assert "--seconds 10 " in report["command"] and str(tmp_path) not in report["command"]
