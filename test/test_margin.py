"""`hrpqp margin`: outcomes (success, saturated, failed), limit intervals, the refining search and
its sharing of runs that never reached the anti-windup's bound, the tables and the verdict."""

import json
from concurrent.futures import Future

import pytest

from hrp_qp_control.cli import build_parser
from hrp_qp_control.cli import main as hrpqp
from hrp_qp_control.experiments.report.margin import (
    REFINE_TOLERANCE,
    SATURATED_FRACTION,
    Search,
    classify,
    combine,
    comparison_table,
    crossed_table,
    interval,
    margin_result,
    margin_spec,
    margin_table,
    margin_verdict,
    rate_table,
    search,
    variant,
)

# A fake plant of margins: the lambda each (mode, anti-windup) stops succeeding at, per seed (seed 1
# earlier), and what it does beyond: falls, or (with a clamp) saturates. Below THRESHOLD_BOUND the
# bound is never reached, so every anti-windup gives the same run.
LIMITS = {"decoupled": 57.0, "passivity": 430.0, "decoupled_aware": 57.0, "passivity_unaware": 7.0}
THRESHOLD_BOUND = 0.8


def fake_run(spec):
    mode = variant(spec)
    lam, seed, w = spec.integral_lambda, spec.seed, spec.anti_windup
    limit = LIMITS[mode] * (0.9 if seed == 1 else 1.0)
    over = lam >= THRESHOLD_BOUND * limit
    beyond = lam >= limit
    clamped = over and w != "none"
    ok = not (beyond and w == "none")
    out = {
        "setup": spec.setup,
        "mode": mode,
        "integral_mode": spec.mode,
        "anti_windup": w,
        "integral_lambda": lam,
        "seed": seed,
        "torque_scale": 0.9,
        "success": ok,
        "completed": ok,
        "fell": not ok,
        "duration_s": 24.0,
        "torque_limit_violations": 0,
        "qp_failures": 0,
        "scenario_phase": "completed" if ok else "6/9 com_over_left",
        "com_xy_rms_m": 0.002,
        "right_hand_final_error_m": 0.001 if not clamped else 0.04,
        "left_foot_rms_m": 0.003,
        "normal_force_gap_mean_N": {"left": 50.0 + seed},
        "normal_force_discrepancy_max_N": 900.0,
        "transfer_gap": {"mean_N": 200.0, "p99_N": 400.0, "peak_avg_N": 300.0 + seed},
        "windup_ticks": 2000 if beyond and clamped else (10 if clamped else 0),
        "windup_fraction": 0.5 if beyond and clamped else (10 / 4800 * 0.5 if clamped else 0.0),
        "over_bound_ticks": 2000 if over else 0,
        "integral_torque_slow_rms_Nm": 20.0,
        "integral_torque_rms_Nm": 25.0,
    }
    out["outcome"] = classify(out)
    out["success"] = out["outcome"] == "success"
    return out


class InlinePool:
    """Runs each submitted spec at once in this process; the first future of a wait is 'done'."""

    slots = 2

    def __init__(self):
        self.ran = []

    def submit(self, fn, spec):
        self.ran.append(spec)
        f = Future()
        f.set_result(fn(spec))
        return f

    def wait_first(self, futures):
        return {futures[0]}


def run_search(setups, modes, windups, grid, seeds, refine):
    pool = InlinePool()
    searches = [Search(u, m, w, grid, list(range(seeds)), refine) for u in setups for m in modes for w in windups]

    def spec_of(s, lam, seed):
        return margin_spec(s.setup, s.mode, lam, seed, s.anti_windup)

    runs = search(searches, pool, spec_of, run=fake_run)
    meta = {
        "setups": setups,
        "modes": modes,
        "anti_windups": windups,
        "grid": grid,
        "seeds": list(range(seeds)),
        "refine": refine,
        "torque_scale": 0.9,
        "mass_error": 0.1,
        "duration": None,
        "robot": {"name": "fake"},
    }
    return margin_result(meta, runs), pool


def test_a_clamped_run_is_saturated_not_a_success():
    base = {"success": True, "windup_fraction": 0.0}
    assert classify(base) == "success"
    assert classify({**base, "windup_fraction": SATURATED_FRACTION}) == "success"  # at most 1 %
    assert classify({**base, "windup_fraction": 0.011}) == "saturated"
    assert classify({**base, "success": False, "windup_fraction": 0.5}) == "failed"  # a fall stays a fall
    assert classify({**base, "windup_fraction": None}) == "success"  # mode none: no anti-windup


def test_interval_is_a_margin_from_the_smallest_lambda():
    def runs(*oks):
        return [{"success": ok, "seed": i} for i, ok in enumerate(oks)]

    by = {10.0: runs(True, True), 30.0: runs(True, True), 200.0: runs(True, False), 400.0: runs(True, True)}
    assert interval(by, 2) == (30.0, 200.0)  # 400 does not extend it
    assert interval({10.0: runs(False), 30.0: runs(True, True)}, 2) == (None, 10.0)
    assert interval({100.0: runs(True, True), 20.0: runs(True, True)}, 2) == (100.0, None)  # by value
    assert interval({30.0: runs(True)}, 2) == (None, None)  # a seed short: not decided


def test_refine_brackets_each_limit_within_the_tolerance_on_the_same_seeds():
    grid = [10.0, 30.0, 50.0, 100.0, 200.0, 300.0, 400.0, 500.0]
    m, pool = run_search(["table2_fd"], ["decoupled", "passivity"], ["none", "vector"], grid, 3, refine=True)
    for mode, w in [("decoupled", "none"), ("decoupled", "vector"), ("passivity", "none"), ("passivity", "vector")]:
        lo, hi = m["limit_interval"]["table2_fd"][mode][w]
        # seed 1 stops at 0.9 x LIMITS: a fall with none, a clamp beyond its 1 % share with vector
        true = LIMITS[mode] * 0.9
        assert lo < true <= hi and hi - lo <= REFINE_TOLERANCE * lo, (mode, w, lo, hi)
    # the walk stopped at the first failing grid lambda: nothing above it was run
    assert max(s.integral_lambda for s in pool.ran if s.mode == "decoupled") <= 100.0
    # at a failing lambda the seeds not started before the first failure are not run (2 slots)
    at_100 = [
        r
        for r in m["runs"]
        if r["mode"] == "decoupled" and r["anti_windup"] == "none" and r["integral_lambda"] == 100.0
    ]
    assert len(at_100) == 2 and all(r["outcome"] == "failed" for r in at_100)
    # below 0.8 x the limit the bound is never reached: the run of one anti-windup is the other's
    shared = [r for r in m["runs"] if r.get("same_as")]
    assert shared and all(r["over_bound_ticks"] == 0 and r["same_as"] != r["anti_windup"] for r in shared)
    ran = {(s.mode, s.integral_lambda, s.seed, s.anti_windup) for s in pool.ran}
    assert len(ran) == len(pool.ran)  # no spec twice
    assert not any((r["integral_mode"], r["integral_lambda"], r["seed"], r["anti_windup"]) in ran for r in shared)
    assert len(pool.ran) + len(shared) == len(m["runs"])


def test_refine_walks_down_when_the_smallest_lambda_fails():
    m, _ = run_search(["table2_fd"], ["passivity_unaware"], ["none"], [10.0, 30.0], 2, refine=True)
    lo, hi = m["limit_interval"]["table2_fd"]["passivity_unaware"]["none"]
    assert lo is not None and lo < 7.0 * 0.9 <= hi and hi - lo <= REFINE_TOLERANCE * lo


def test_whole_grid_tables_and_verdict():
    grid = [30.0, 50.0, 100.0, 300.0, 500.0]
    modes = ["decoupled", "passivity", "decoupled_aware", "passivity_unaware"]
    m, pool = run_search(["table2_fd", "current"], modes, ["none", "vector"], grid, 2, refine=False)
    assert len(m["runs"]) == 2 * 4 * 2 * len(grid) * 2  # every spec, run or shared
    assert len(pool.ran) < len(m["runs"])
    lim = m["limit_interval"]["table2_fd"]
    assert lim["decoupled"]["none"] == [50.0, 100.0] and lim["passivity"]["none"] == [300.0, 500.0]
    # the clamp acts from 0.8 x the limit, beyond its 1 % share from the limit on: saturated, not fallen
    assert lim["decoupled"]["vector"] == [50.0, 100.0]
    assert lim["passivity_unaware"]["none"] == [None, 30.0]
    c = m["outcomes"]["table2_fd"]["decoupled"]["vector"]
    assert c["100"] == {"success": 0, "saturated": 2, "failed": 0}
    assert "| table2_fd | decoupled | vector | [50, 100) | - | 2 | 10 | 6 | 0 |" in margin_table(m)
    assert (
        "| table2_fd | decoupled | vector | 2/2 | 2/2 | 0/2 (2 sat.) | 0/2 (2 sat.) | 0/2 (2 sat.) | - |"
        in rate_table(m)
    )
    row = next(r for r in comparison_table(m).splitlines() if r.startswith("| table2_fd | decoupled | none |"))
    assert "| 50 | 2.0 mm | 1.0 mm | 3.0 mm | 300 N | 50 N | 0.00 % | 20.0 N m |" in row
    assert "| table2_fd | passivity_unaware | none | none stable |" in comparison_table(m)
    ours, verdict = margin_verdict(m, "table2_fd")
    assert verdict == "holds" and "decoupled [50, 100), passivity [300, 500)" in ours and "ratio 3.0 to 10.0" in ours
    assert margin_verdict(m, "table2_fd", "per_joint")[1].startswith("not run")
    crossed = crossed_table(m, "table2_fd")
    assert "| lambda diag(M) (decoupled) | none | [50, 100), predicted - | [50, 100), predicted - |" in crossed
    assert "| C + lambda M (passivity) | none | < 30 (none stable), predicted - | [300, 500), predicted - |" in crossed
    m["predicted_lambda_limit"] = {"table2_fd": {"decoupled": {"lambda": 51.9}, "passivity_unaware": {"lambda": 0.0}}}
    assert "| table2_fd | decoupled | none | [50, 100) | 52 |" in margin_table(m)
    assert "< 30 (none stable), predicted unstable at every lambda" in crossed_table(m, "table2_fd")


def test_verdict_reads_the_intervals():
    def m(dec, pas):
        return {
            "limit_interval": {"u": {"decoupled": {"none": dec}, "passivity": {"none": pas}}},
            "grid": [30.0, 500.0],
            "seeds": [0],
        }

    assert margin_verdict(m([30.0, 50.0], [300.0, 400.0]), "u")[1] == "holds"
    assert margin_verdict(m([30.0, 50.0], [60.0, 80.0]), "u")[1] == "not decided by these intervals"
    assert margin_verdict(m([300.0, 400.0], [30.0, 50.0]), "u")[1] == "does not hold"
    assert margin_verdict(m([500.0, None], [500.0, None]), "u")[1] == "not shown: both stable over the whole grid"
    assert margin_verdict(m([30.0, 50.0], [None, 30.0]), "u")[1] == "not shown: passivity has no stable lambda"


def test_margins_combine_into_the_whole(tmp_path, capsys):
    grid = [30.0, 100.0]
    whole, _ = run_search(["table2_fd", "current"], ["decoupled", "passivity"], ["none"], grid, 2, refine=False)
    parts = [
        run_search([u], ["decoupled", "passivity"], ["none"], grid, 2, refine=False)[0]
        for u in ("table2_fd", "current")
    ]
    combined = combine(parts)
    assert combined["limit_interval"] == whole["limit_interval"] and combined["runs"] == whole["runs"]
    files = []
    for i, part in enumerate(parts):
        files.append(tmp_path / f"{i}.json")
        files[-1].write_text(json.dumps(part))
    out = tmp_path / "all.json"
    assert hrpqp(["margin", "--from", *map(str, files), "--json", str(out)]) == 0
    got = json.loads(out.read_text())
    assert got.pop("provenance")["command"] == "hrpqp " + " ".join(["margin", "--from", *map(str, files)]) + (
        f" --json {out}"
    )
    assert got.pop("inputs") == [{"file": str(f), "provenance": None, "compute": None} for f in files]
    assert got == json.loads(json.dumps(whole))
    assert "| current | decoupled | none | [30, 100) |" in capsys.readouterr().out
    parts[1]["torque_scale"] = 1.0
    with pytest.raises(ValueError, match="different settings"):
        combine(parts)
    # parts with different anti-windups: a combination no part ran is left out, not 'unstable'
    a = run_search(["table2_fd"], ["decoupled", "passivity"], ["none"], grid, 2, refine=False)[0]
    b = run_search(["current"], ["decoupled", "passivity"], ["vector"], grid, 2, refine=False)[0]
    both = combine([a, b])
    assert set(both["limit_interval"]["table2_fd"]["decoupled"]) == {"none"}
    assert margin_verdict(both, "current", "none")[1].startswith("not run")
    assert "| current | decoupled | none |" not in margin_table(both) + rate_table(both) + comparison_table(both)


def test_help_states_the_rule_and_the_options():
    text = build_parser()._subparsers._group_actions[0].choices["margin"].format_help()
    for name in ("table2_fd", "current", "--anti-windup", "--refine", "saturated", "1 %", "passivity_unaware"):
        assert name in text
    assert text.index("table2_fd") < text.index("table2:")  # the paper's set-up first


@pytest.mark.slow  # hrpqp processes simulating
def test_tiny_grid_writes_json_and_plot(tmp_path):
    """One set-up x two modes x two anti-windups x one lambda x one seed, 0.5 s each: cut short, no
    run completes lifting_feet, so none is stable; the files have every key and every run."""
    js, png = tmp_path / "m.json", tmp_path / "m.png"
    args = ["margin", "--setups", "table2_fd", "--lambdas", "50", "--seeds", "1", "--duration", "0.5"]
    args += ["--anti-windup", "none", "vector", "--jobs", "2", "--json", str(js), "--plot", str(png)]
    assert hrpqp(args) == 0
    m = json.loads(js.read_text())
    assert m["limit_interval"] == {
        "table2_fd": {mode: {"none": [None, 50.0], "vector": [None, 50.0]} for mode in ("decoupled", "passivity")}
    }
    assert len(m["runs"]) == 4 and m["compute"]["runs_executed"] + m["compute"]["runs_shared"] == 4
    for r in m["runs"]:
        assert r["duration_s"] == pytest.approx(0.5) and not r["fell"] and r["integral_lambda"] == 50.0
        assert r["outcome"] == "failed" and r["windup_fraction"] is not None
    pred = m["predicted_lambda_limit"]["table2_fd"]
    assert 40 < pred["decoupled"]["lambda"] < 70 and pred["passivity"]["lambda"] == pytest.approx(400, rel=0.01)
    assert png.stat().st_size > 0


def test_bad_arguments_are_one_line(capsys):
    assert hrpqp(["margin", "--lambdas", "0", "--seeds", "1"]) == 2
    assert "every lambda > 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        hrpqp(["margin", "--setups", "simscape"])
