"""`hrpqp bench --tiny`: every measurement of the benchmark runs and reports a finite, positive
figure (never a time assertion: timing lives in the benchmark, not in tests)."""

import json
import math
import subprocess
import sys

import pytest

from hrp_qp_control.bench.suite import figures

pytestmark = pytest.mark.slow

ENTRY = "import sys; from hrp_qp_control.cli import main; sys.exit(main(sys.argv[1:]))"


@pytest.fixture(scope="module")
def bench_run(tmp_path_factory):
    """(the JSON report, the bytes of the --plot figure) of one tiny run."""
    d = tmp_path_factory.mktemp("bench")
    out, plot = d / "bench.json", d / "bench.png"
    done = subprocess.run([sys.executable, "-c", ENTRY, "bench", "--tiny", "--json", str(out), "--plot", str(plot)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "ours passivity" in done.stdout  # the table
    return json.loads(out.read_text()), plot.read_bytes()


@pytest.fixture(scope="module")
def report(bench_run):
    return bench_run[0]


def test_the_plot_is_a_png_with_every_controller(bench_run):
    from hrp_qp_control.bench.plot import _rows

    report, png = bench_run
    assert png.startswith(b"\x89PNG") and len(png) > 10_000
    labels = [label for label, _, _ in _rows(report)]
    assert labels == ["ours, none", "ours, decoupled", "ours, passivity", "floor: pinocchio + cold QP"]


def test_report_has_the_issue_shape(report):
    assert {"median_us", "p99_us"} <= set(report["ours"])
    assert report["tsid"] is None and report["placo"] is None  # no --peers
    assert {"median_us", "p99_us"} <= set(report["floor"])
    assert set(report["ratios"]) == {"ours_over_tsid", "ours_over_placo", "ours_over_floor"}
    assert report["ratios_paired"] == {"ours_over_tsid": None, "ours_over_placo": None}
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
    assert missing == {f"{key}.ours_over_{peer}" for key in ("ratios", "ratios_cpu", "ratios_paired") for peer in ("tsid", "placo")}


def test_the_tiny_runs_control_the_robot(report):
    for mode in report["modes"].values():
        assert mode["steps"] == 200 and not mode["fell"] and mode["qp_failures"] == 0
    assert report["floor"]["qp_cold"]["unsolved"] == 0
    assert not report["closed_loop"]["inprocess"]["fell"]
    nodes = report["closed_loop"]["nodes"]
    assert not nodes["fell"] and nodes["exit_codes"] == {"task_manager": 0, "controller": 0, "sim_bridge": 0}


def test_the_goal_flood_loses_nothing_and_stops_cleanly(report):
    flood = report["closed_loop"]["goal_flood"]
    assert flood["goals"] == 500 and flood["alive"]
    assert flood["exit_codes"] == {"task_manager": 0, "controller": 0, "sim_bridge": 0}
    assert flood["during"]["diagnostics"] > 0 and flood["before"]["diagnostics"] > 0
