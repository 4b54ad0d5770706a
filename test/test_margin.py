"""`hrpqp margin`: the largest stable lambda per set-up and mode, from the sweep's runs."""

import json

import pytest

from hrp_qp_control.cli import build_parser
from hrp_qp_control.cli import main as hrpqp
from hrp_qp_control.experiments.report.margin import (
    combine,
    comparison_table,
    largest_stable,
    margin_result,
    margin_runs,
    margin_table,
    margin_verdict,
    rate_table,
)


def _outcome(setup, mode, lam, seed, ok, gap=50.0):
    return {
        "setup": setup,
        "mode": mode,
        "integral_lambda": lam,
        "seed": seed,
        "torque_scale": 0.9,
        "success": ok,
        "completed": ok,
        "fell": not ok,
        "duration_s": 25.0,
        "torque_limit_violations": 0,
        "qp_failures": 0,
        "scenario_phase": "completed" if ok else "7/9 lift_right",
        "com_xy_rms_m": 0.002 * lam / 10,
        "right_hand_final_error_m": 0.001,
        "left_foot_rms_m": 0.003,
        "normal_force_gap_mean_N": {"left": gap},
        "normal_force_discrepancy_max_N": 900.0,
        "windup_ticks": 0,
    }


def test_largest_stable_is_a_margin_from_the_smallest_lambda():
    assert largest_stable({"10": 1.0, "30": 1.0, "200": 0.5, "400": 1.0}) == 30.0  # 400 does not extend it
    assert largest_stable({"10": 0.67, "30": 1.0}) is None
    assert largest_stable({"100": 1.0, "20": 1.0}) == 100.0  # by value, not by key order


def test_margin_result_rates_largest_and_comparison():
    specs = margin_runs(["current", "table2"], ["decoupled", "passivity"], [10.0, 30.0, 200.0], 2)
    assert len(specs) == 2 * 2 * 3 * 2 and {s.setup for s in specs} == {"current", "table2"}
    fails = {("table2", "decoupled", 200.0, 1), ("table2", "decoupled", 30.0, 0), ("table2", "passivity", 10.0, 0)}
    outcomes = [
        _outcome(
            s.setup,
            s.mode,
            s.integral_lambda,
            s.seed,
            (s.setup, s.mode, s.integral_lambda, s.seed) not in fails,
            gap=40.0 + s.seed,
        )
        for s in reversed(specs)
    ]
    m = margin_result(specs, outcomes)
    assert m["largest_stable_lambda"] == {
        "current": {"decoupled": 200.0, "passivity": 200.0},
        "table2": {"decoupled": 10.0, "passivity": None},
    }
    assert m["success_rate"]["table2"]["decoupled"] == {"10": 1.0, "30": 0.5, "200": 0.5}
    a = m["at_largest_stable_lambda"]["table2"]["decoupled"]
    assert a["lambda"] == 10.0 and a["runs"] == 2
    assert a["com_xy_rms_m"] == pytest.approx(0.002) and a["normal_force_gap_mean_left_N"] == pytest.approx(40.5)
    assert m["at_largest_stable_lambda"]["table2"]["passivity"] is None
    assert [r["integral_lambda"] for r in m["runs"][:6]] == [10.0, 10.0, 30.0, 30.0, 200.0, 200.0]  # sorted
    assert "| table2 | 10 | < 10 (none stable) | 2 | 12 |" in margin_table(m)
    assert "| table2 | decoupled | 100% | 50% | 50% |" in rate_table(m)
    assert "| table2 | decoupled | 10 | 2.0 mm | 1.0 mm | 3.0 mm | 40 N / 900 N |" in comparison_table(m)
    assert "| table2 | passivity | none stable |" in comparison_table(m)
    # the paper's claim on each set-up: decoupled well below passivity
    assert margin_verdict(m, "current")[1] == "not shown: both stable over the whole grid"
    assert margin_verdict(m, "table2")[1] == "not shown: passivity has no stable lambda on the grid"
    m["largest_stable_lambda"]["table2"] = {"decoupled": 30.0, "passivity": 200.0}
    assert margin_verdict(m, "table2") == ("decoupled 30, passivity >= 200 (table2, 2 seeds)", "holds")
    m["largest_stable_lambda"]["table2"] = {"decoupled": 200.0, "passivity": 30.0}
    assert margin_verdict(m, "table2")[1] == "does not hold"


def test_help_lists_the_set_ups():
    text = build_parser()._subparsers._group_actions[0].choices["margin"].format_help()
    for name in (
        "current",
        "table2",
        "table2_fd",
        "--modes",
        "--lambdas",
        "--seeds",
        "--scheduler",
        "--json",
        "--plot",
    ):
        assert name in text


@pytest.mark.slow  # hrpqp processes simulating
def test_tiny_grid_writes_json_and_plot(tmp_path):
    """Two set-ups x two modes x one lambda x one seed, 0.5 s each: cut short, no run completes
    lifting_feet, so none is stable; the files have every key and every run."""
    js, png = tmp_path / "m.json", tmp_path / "m.png"
    assert (
        hrpqp(
            [
                "margin",
                "--setups",
                "current",
                "table2_fd",
                "--lambdas",
                "50",
                "--seeds",
                "1",
                "--duration",
                "0.5",
                "--jobs",
                "2",
                "--json",
                str(js),
                "--plot",
                str(png),
            ]
        )
        == 0
    )
    m = json.loads(js.read_text())
    assert m["largest_stable_lambda"] == {u: {"decoupled": None, "passivity": None} for u in ("current", "table2_fd")}
    assert m["success_rate"] == {
        u: {"decoupled": {"50": 0.0}, "passivity": {"50": 0.0}} for u in ("current", "table2_fd")
    }
    assert len(m["runs"]) == 4
    for r in m["runs"]:
        assert r["duration_s"] == pytest.approx(0.5) and not r["fell"] and r["integral_lambda"] == 50.0
        assert r["normal_force_gap_mean_N"]["left"] is not None
    assert png.stat().st_size > 0


def test_bad_arguments_are_one_line(capsys):
    assert hrpqp(["margin", "--lambdas", "0", "--seeds", "1"]) == 2
    assert "every lambda > 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        hrpqp(["margin", "--setups", "simscape"])


def test_margins_per_set_up_combine_into_the_whole(tmp_path, capsys):
    specs = margin_runs(["current", "table2"], ["decoupled", "passivity"], [10.0, 200.0], 2)
    outcomes = [
        _outcome(s.setup, s.mode, s.integral_lambda, s.seed, s.integral_lambda < 100 or s.setup == "current")
        for s in specs
    ]
    whole = margin_result(specs, outcomes)
    parts = []
    for u in ("current", "table2"):
        sel = [i for i, s in enumerate(specs) if s.setup == u]
        parts.append(margin_result([specs[i] for i in sel], [outcomes[i] for i in sel]))
    assert combine(parts) == whole
    files = []
    for i, part in enumerate(parts):
        files.append(tmp_path / f"{i}.json")
        files[-1].write_text(json.dumps(part))
    out = tmp_path / "all.json"
    assert hrpqp(["margin", "--from", *map(str, files), "--json", str(out)]) == 0
    written = json.loads(out.read_text())
    assert written.pop("provenance")["command"] == "hrpqp " + " ".join(["margin", "--from", *map(str, files)]) + (
        f" --json {out}"
    )
    assert written.pop("inputs") == [{"file": str(f), "provenance": None} for f in files]  # the parts named none
    assert written == json.loads(json.dumps(whole))
    assert "| table2 | 10 | 10 | 2 | 8 |" in capsys.readouterr().out
    parts[1]["torque_scale"] = 1.0
    with pytest.raises(ValueError, match="different settings"):
        combine(parts)
