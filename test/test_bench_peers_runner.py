"""Benchmark peers without their venvs: the runner's missing/failed-peer paths and its subprocess
contract, and the common scenario (references, state conversion, fall detection).

The peer libraries themselves (TSID, PlaCo) are optional and never needed here.
"""

import json
import stat
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from hrp_qp_control.experiments.bench import suite
from hrp_qp_control.experiments.bench.peers import runner
from hrp_qp_control.experiments.bench.peers import scenario as sc
from hrp_qp_control.runtime.resources import model_path

MODEL = model_path()


# -- runner -------------------------------------------------------------------------------------------


def _run_series(repo_root, repeats, steps=10, torque_scale=1.0):
    series = runner.PeerSeries(repo_root, MODEL, steps, torque_scale)
    for _ in range(repeats):
        series.run_repeat()
    return series.results()


def test_missing_venvs_give_none_with_the_setup_hint(tmp_path):
    results = _run_series(tmp_path, repeats=1)
    assert results["tsid"] is None and results["placo"] is None
    for name in runner.PEERS:
        assert "make bench-peers" in results["reasons"][name]
        assert name in results["reasons"][name]


def _fake_peer_python(tmp_path, name, body):
    """A stand-in for a peer venv's python: a script that ignores its arguments."""
    bin_dir = tmp_path / runner.VENVS_DIR / name / "bin"
    bin_dir.mkdir(parents=True)
    exe = bin_dir / "python"
    exe.write_text(f"#!{sys.executable}\nimport json, os, sys\n{body}\n")
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    return exe


def test_report_is_parsed_and_the_peer_runs_single_threaded(tmp_path, monkeypatch):
    # The fake peer echoes its thread settings and argv inside a well-formed report.
    _fake_peer_python(
        tmp_path,
        "placo",
        "print('log line first')\n"
        "print(json.dumps({'name': 'placo', 'version': 'x', 'median_us': 1.0, 'p99_us': 2.0, 'repeats': [],"
        " 'steps': 5, 'com_rms_m': 0.0, 'hands_rms_m': 0.0, 'fell': False,"
        " 'env': [os.environ.get(k) for k in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'PYTHONPATH')],"
        " 'argv': sys.argv[1:]}))",
    )
    monkeypatch.setenv("PYTHONPATH", "/nonexistent-site")  # restored after the test (a sourced ROS 2 sets it)
    results = _run_series(tmp_path, repeats=1, steps=7, torque_scale=0.9)
    report = results["placo"]
    assert report is not None and "placo" not in results["reasons"]
    assert report["env"] == ["1", "1", None]  # single-threaded, and no foreign site-packages
    argv = report["argv"]
    assert argv[0].endswith("placo_peer.py")
    assert argv[argv.index("--steps") + 1] == "7" and argv[argv.index("--repeats") + 1] == "1"
    assert argv[argv.index("--model") + 1] == str(MODEL)
    assert argv[argv.index("--torque-scale") + 1] == "0.9"
    assert results["tsid"] is None and "make bench-peers" in results["reasons"]["tsid"]


def _counting_peer(tmp_path, name, log, body=""):
    """A fake peer that logs each run and reports median_us = 100 * (its run number), after `body`."""
    _fake_peer_python(
        tmp_path,
        name,
        f"log = {str(log)!r}\n"
        f"with open(log, 'a') as f: f.write({name!r} + '\\n')\n"
        f"n = open(log).read().split().count({name!r})\n"
        f"{body}\n"
        "rep = {'median_us': 100.0 * n, 'p99_us': 200.0 * n, 'steps': 5, 'com_rms_m': 0.01 * n, 'hands_rms_m': 0.0, 'fell': False}\n"
        f"print(json.dumps(dict(rep, name={name!r}, version='x', repeats=[rep])))",
    )


def test_repeats_are_one_process_each_and_combine_like_the_peers_own(tmp_path):
    log = tmp_path / "runs.log"
    for name in runner.PEERS:
        _counting_peer(tmp_path, name, log)
    results = _run_series(tmp_path, repeats=3)
    assert log.read_text().split() == list(runner.PEERS) * 3  # repeat by repeat, one peer after the other
    for name in runner.PEERS:
        report = results[name]
        assert [r["median_us"] for r in report["repeats"]] == [100.0, 200.0, 300.0]
        assert report["median_us"] == 200.0 and report["p99_us"] == 400.0
        assert report["com_rms_m"] == pytest.approx(0.03)  # the worst repeat's
    assert results["reasons"] == {}


def test_a_peer_failing_in_a_later_repeat_is_dropped_and_not_run_again(tmp_path):
    log = tmp_path / "runs.log"
    _counting_peer(tmp_path, "tsid", log, "if n == 2: sys.exit(5)")
    _counting_peer(tmp_path, "placo", log)
    results = _run_series(tmp_path, repeats=3)
    assert log.read_text().split() == ["tsid", "placo", "tsid", "placo", "placo"]
    assert results["tsid"] is None and results["reasons"]["tsid"].startswith("repeat 2: tsid: exited with 5")
    assert results["placo"]["median_us"] == 200.0


class _FakeBench:
    """Our side of the interleaving, with step times of 1000 us * (its repeat number)."""

    def __init__(self, log):
        from hrp_qp_control.robot.description import RobotDescription

        self.log, self.n = log, 0
        self.desc = RobotDescription.load()  # the peers are given its model, names and soles

    def run(self, steps):
        with open(self.log, "a") as f:
            f.write("ours\n")
        self.n += 1
        return {
            "step_s": np.full(steps, 1e-3 * self.n),
            "cpu_s": np.full(steps, 1e-3),
            "phase_s": np.zeros((steps, len(suite.STEP_PHASES))),
            "steps": steps,
            "fell": False,
            "qp_failures": 0,
            "com_rms_m": 0.0,
            "hands_rms_m": 0.0,
        }


def test_ours_and_the_peers_are_interleaved_and_their_ratios_paired_by_repeat(tmp_path, monkeypatch):
    log = tmp_path / "runs.log"
    _counting_peer(tmp_path, "tsid", log)  # placo has no venv here
    monkeypatch.setattr(suite, "Bench", lambda mode, setup: _FakeBench(log))
    settings = suite.BenchSettings(steps=5, repeats=3, peers=True, repo_root=str(tmp_path))
    by_model, peers, paired = suite.measure_headline_and_peers(settings, progress=lambda msg: None)
    assert log.read_text().split() == ["ours", "ours", "tsid"] * 3  # both contact models, then the peer
    assert set(by_model) == {"pyramid", "wrench"}
    assert by_model["wrench"]["median_us"] == pytest.approx(2000.0) and peers["tsid"]["median_us"] == 200.0
    for tag in ("ours", "ours_pyramid"):
        assert paired[f"{tag}_over_tsid"]["per_repeat"] == pytest.approx([10.0, 10.0, 10.0])  # 1000/100, 2000/200, ...
        assert paired[f"{tag}_over_tsid"]["median"] == pytest.approx(10.0)
        assert paired[f"{tag}_over_placo"] is None
    assert "make bench-peers" in peers["reasons"]["placo"]


def test_a_failing_peer_gives_none_with_its_error(tmp_path):
    _fake_peer_python(tmp_path, "tsid", "sys.stderr.write('ImportError: no module tsid\\n'); sys.exit(3)")
    report, reason = runner.run_peer(tmp_path, "tsid", MODEL, steps=1, repeats=1)
    assert report is None
    assert "exited with 3" in reason and "no module tsid" in reason


def test_an_incomplete_report_is_rejected(tmp_path):
    _fake_peer_python(tmp_path, "tsid", "print(json.dumps({'name': 'tsid', 'median_us': 1.0}))")
    report, reason = runner.run_peer(tmp_path, "tsid", MODEL, steps=1, repeats=1)
    assert report is None and "p99_us" in reason


def test_setup_script_rejects_an_unknown_peer_before_touching_anything():
    script = Path(runner.__file__).parent / "setup_peers.sh"
    done = subprocess.run(["bash", str(script), "no-such-peer"], capture_output=True, text=True, timeout=60)
    assert done.returncode != 0
    assert "unknown peer 'no-such-peer'" in done.stderr


# -- scenario references --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def scenario():
    return sc.Scenario(MODEL)


def _signals(refs, t):
    """Every reference signal at t as (position, velocity, acceleration) triples."""
    return [refs.com(t)] + [refs.hand(side, t) for side in sc.RobotSpec().hand_sites]


def test_references_start_at_rest_at_the_initial_pose(scenario):
    refs = scenario.references
    com, dcom, ddcom = refs.com(0.0)
    np.testing.assert_allclose(com, scenario.com(), atol=1e-12)
    for side, site in sc.RobotSpec().hand_sites.items():
        p, dp, ddp = refs.hand(side, 0.0)
        np.testing.assert_allclose(p, scenario.site_pos(site), atol=1e-12)
        np.testing.assert_allclose(dp, 0.0, atol=1e-12)
        np.testing.assert_allclose(ddp, 0.0, atol=1e-12)
    np.testing.assert_allclose(dcom, 0.0, atol=1e-12)
    np.testing.assert_allclose(ddcom, 0.0, atol=1e-12)


@pytest.mark.parametrize("t", [0.013, 0.4, sc.ONSET - 1e-3, sc.ONSET + 1e-3, sc.ONSET + 0.37, 3.21])
def test_reference_derivatives_match_central_differences(scenario, t):
    h = 1e-5
    for (_p, v, a), (pp, vp, _), (pm, vm, _) in zip(
        _signals(scenario.references, t), _signals(scenario.references, t + h), _signals(scenario.references, t - h)
    ):
        np.testing.assert_allclose(v, (pp - pm) / (2 * h), atol=1e-7)
        np.testing.assert_allclose(a, (vp - vm) / (2 * h), atol=1e-5)


def test_references_are_c2_continuous_across_the_onset(scenario):
    eps = 1e-9
    for before, after in zip(
        _signals(scenario.references, sc.ONSET - eps), _signals(scenario.references, sc.ONSET + eps)
    ):
        for x, y in zip(before, after):
            np.testing.assert_allclose(x, y, atol=1e-6)


def test_full_motions_have_the_specified_amplitude_and_radius(scenario):
    refs = scenario.references
    ts = sc.ONSET + np.linspace(0.0, 1.0 / sc.COM_SWAY_FREQUENCY, 401)
    sway = np.array([refs.com(t)[0] - refs.com0 for t in ts])
    assert np.max(np.abs(sway[:, 1])) == pytest.approx(sc.COM_SWAY_AMPLITUDE, rel=1e-4)
    np.testing.assert_allclose(sway[:, [0, 2]], 0.0, atol=1e-15)
    for side in sc.RobotSpec().hand_sites:
        centre = refs.hands0[side] + np.array([-sc.HAND_CIRCLE_RADIUS, 0.0, 0.0])
        radii = [np.linalg.norm(refs.hand(side, t)[0] - centre) for t in ts]
        np.testing.assert_allclose(radii, sc.HAND_CIRCLE_RADIUS, rtol=1e-12)


# -- scenario sim ---------------------------------------------------------------------------------------


def test_initial_state_has_both_soles_flat_on_the_floor(scenario):
    scenario.reset()
    for sites in sc.RobotSpec().sole_vertex_sites.values():
        heights = [scenario.site_pos(s)[2] for s in sites]
        np.testing.assert_allclose(heights, 0.0, atol=1e-4)


def test_state_conversion_matches_pinocchio_kinematics(scenario):
    # Move the robot off its keyframe, with velocities, so every conversion term matters.
    scenario.reset()
    d = scenario.data
    rng = np.random.default_rng(3)
    d.qpos[3:7] = np.array([0.9, 0.1, -0.2, 0.3]) / np.linalg.norm([0.9, 0.1, -0.2, 0.3])
    d.qpos[7:] += rng.uniform(-0.2, 0.2, scenario.model.nq - 7)
    d.qvel[:] = rng.normal(size=scenario.model.nv)
    mujoco.mj_forward(scenario.model, d)
    q, v = scenario.state()
    model = pin.buildModelFromMJCF(str(MODEL))
    data = model.createData()
    pin.forwardKinematics(model, data, q, v)
    pin.updateFramePlacements(model, data)
    np.testing.assert_allclose(pin.centerOfMass(model, data, q), scenario.com(), atol=1e-10)
    hand = model.getFrameId(sc.RobotSpec().hand_sites["left"])
    np.testing.assert_allclose(
        data.oMf[hand].translation, scenario.site_pos(sc.RobotSpec().hand_sites["left"]), atol=1e-10
    )
    # Hand linear velocity in the world: pinocchio from v, MuJoCo from qvel.
    vel = np.zeros(6)
    mujoco.mj_objectVelocity(
        scenario.model, d, mujoco.mjtObj.mjOBJ_SITE, scenario.site_ids[sc.RobotSpec().hand_sites["left"]], vel, 0
    )
    pin_vel = pin.getFrameVelocity(model, data, hand, pin.LOCAL_WORLD_ALIGNED)
    np.testing.assert_allclose(pin_vel.linear, vel[3:], atol=1e-9)


def test_torque_limits_come_from_the_motors(scenario):
    m = scenario.model
    knee = scenario.joint_names.index("RKP")
    assert scenario.torque_limit[knee] == pytest.approx(m.actuator_ctrlrange[knee, 1])
    assert len(scenario.joint_names) == m.nu == m.nv - 6


def test_torque_scale_and_saturation_reach_the_motors():
    s = sc.Scenario(MODEL, torque_scale=0.9)
    tau = np.linspace(-2.0, 2.0, s.model.nu) * s.torque_limit  # half of them beyond the limits
    s.apply(tau)
    np.testing.assert_allclose(s.data.ctrl * s.gear, 0.9 * np.clip(tau, -s.torque_limit, s.torque_limit))
    assert s.description()["torque_scale"] == 0.9


def test_an_unpowered_robot_is_detected_as_fallen():
    s = sc.Scenario(MODEL)
    for _ in range(400):  # 2 s with zero torque: the robot collapses
        s.apply(np.zeros(s.model.nu))
        if s.fell:
            break
    assert s.fell
    assert s.metrics()["com_rms_m"] > 0.05


def test_a_held_robot_is_not_fallen_and_report_aggregates_repeats():
    class Frozen:
        """Holds the keyframe with stiff joint PD (a stand-in controller for the loop plumbing)."""

        def __init__(self, scenario):
            self.q0 = scenario.q_halfsit[7:].copy()

        def step(self, q, v, t, targets):
            return 3000.0 * (self.q0 - q[7:]) - 100.0 * v[6:]

    s = sc.Scenario(MODEL)
    repeats = []
    for _ in range(2):
        s.reset()
        repeats.append(sc.run_repeat(s, Frozen(s), 40))
    result = sc.report("frozen", "0", repeats, s.description())
    json.dumps(result)
    assert result["fell"] is False and result["steps"] == 40
    assert all(r["median_us"] > 0 and r["p99_us"] >= r["median_us"] and r["cpu_median_us"] > 0 for r in repeats)
    # References move in this time but the frozen robot does not: tracking errors are positive.
    assert result["com_rms_m"] > 0 and result["hands_rms_m"] > 0
    assert result["scenario"]["actuator"] == "ideal"
