"""Figure code on synthetic logs (Agg backend): every figure is written and is a real image."""

import matplotlib.image as mpimg
import numpy as np
import pytest

from hrp_qp_control.experiments.report import figures
from hrp_qp_control.experiments.report.runs import RunResult, RunSpec, sweep_result


def synthetic_trace(n=300, phase=0.0, fall_at=None):
    t = np.arange(n) * 0.005
    ramp = np.clip(t - 0.5, 0.0, None)
    com = np.stack([0.01 * np.sin(t + phase), -0.1 * np.tanh(ramp), np.full(n, 0.85)], axis=1)
    foot = np.stack([np.zeros(n), np.full(n, 0.1), 0.07 * np.clip(ramp, 0, 1)], axis=1)
    foot_des = foot.copy()
    foot_des[: n // 3] = np.nan  # the foot task is inactive while its sole is in contact
    tr = {
        "t": t,
        "chest_pitch_desired_deg": np.where(t > 0.2, 60.0, 0.0),
        "chest_pitch_deg": 60.0 * (1 - np.exp(-np.clip(t - 0.2, 0, None) * 3)) - phase,
        "com_desired": com + 0.002,
        "com": com,
        "base_height_desired": np.full(n, 0.79),
        "base_height": 0.79 + 0.001 * np.cos(t),
        "right_hand_desired": com + [0.3, -0.2, 0.4],
        "right_hand": com + [0.3, -0.2, 0.38],
        "left_foot_desired": foot_des,
        "left_foot": foot,
        "left_normal_force_expected": 500 * np.exp(-ramp),
        "left_normal_force_measured": 500 * np.exp(-ramp) + 20 * np.sin(40 * t),
    }
    if fall_at is not None:  # a run that stopped early has shorter series
        tr = {k: v[:fall_at] for k, v in tr.items()}
    return tr


def assert_image(path):
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    # not a blank canvas: plenty of pixels differ from the background
    background = img[0, 0]
    assert np.mean(np.any(np.abs(img - background) > 0.05, axis=-1)) > 0.01


def test_paper_figures_from_synthetic_runs(tmp_path):
    results = []
    for i, mode in enumerate(("none", "decoupled", "passivity")):
        fall = 150 if mode == "decoupled" else None
        results.append(RunResult(RunSpec("lifting_feet", mode), {}, 0.0, synthetic_trace(phase=i, fall_at=fall)))
        for g in ("a", "b"):
            results.append(RunResult(RunSpec("bowing", mode, g), {}, 0.0, synthetic_trace(phase=i + (g == "b"))))
    paths = figures.paper_figures(results, tmp_path)
    assert sorted(p.name for p in paths) == [
        "fig3_chest_pitch.png",
        "fig6_com_base_height.png",
        "fig7_right_hand.png",
        "fig8_left_foot.png",
        "fig9_left_normal_force.png",
    ]
    for p in paths:
        assert_image(p)


def test_only_the_figures_of_the_scenarios_that_ran(tmp_path):
    results = [RunResult(RunSpec("lifting_feet", m), {}, 0.0, synthetic_trace()) for m in ("none", "passivity")]
    names = sorted(p.name for p in figures.paper_figures(results, tmp_path))
    assert "fig3_chest_pitch.png" not in names and len(names) == 4


def test_sweep_success_plot_per_mode(tmp_path):
    specs = [
        RunSpec("lifting_feet", m, seed=s, torque_scale=ts)
        for m in ("decoupled", "passivity")
        for ts in (0.8, 1.0)
        for s in range(4)
    ]
    outcomes = [
        {"mode": s.mode, "seed": s.seed, "torque_scale": s.torque_scale, "success": s.mode == "passivity" or s.seed < 1}
        for s in specs
    ]
    sweep = sweep_result(specs, outcomes)
    assert sweep["success_rate"]["decoupled"] == {"0.8": 0.25, "1": 0.25, "all": 0.25}
    assert sweep["success_rate"]["passivity"]["all"] == 1.0
    paths = figures.sweep_success(sweep, tmp_path)
    assert [p.name for p in paths] == ["sweep_success_decoupled.png", "sweep_success_passivity.png"]
    for p in paths:
        assert_image(p)


def test_agg_backend():
    import matplotlib

    assert matplotlib.get_backend().lower() == "agg"


@pytest.mark.parametrize("fn", [figures.com_and_base, figures.right_hand, figures.left_foot, figures.left_normal_force])
def test_each_lifting_figure_alone(tmp_path, fn):
    p = fn({"passivity": synthetic_trace()}, tmp_path / "f.png")
    assert_image(p)


def test_fig9_shades_the_transfer_onto_the_left_foot(tmp_path):
    def gray_share(traces):
        img = mpimg.imread(figures.left_normal_force(traces, tmp_path / "fig9.png"))[..., :3]
        return np.mean(np.all(np.abs(img - 0.85) < 0.02, axis=-1))

    plain = {"decoupled": synthetic_trace()}
    shaded = {"decoupled": {**synthetic_trace(), "phases": [{"name": "com_over_left", "start_s": 0.3, "end_s": 1.2}]}}
    assert gray_share(shaded) > gray_share(plain) + 0.1  # 0.9 s of the 1.5 s panel
