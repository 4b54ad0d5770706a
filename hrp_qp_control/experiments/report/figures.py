"""PNG figures in the spirit of the paper's (matplotlib, Agg backend: no display needed).

Inputs are the figure series of `runs.execute` (a dict of per-tick arrays: t, the desired and
actual chest pitch, CoM, base height, right hand and left foot positions, and the left sole's
QP-expected and measured normal force), keyed by controller mode (and gain set for bowing).
Each figure overlays the three controllers against the desired trajectory.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after the backend choice)
import numpy as np  # noqa: E402

LABELS = {
    "none": "inverse dynamics",
    "decoupled": "decoupled integral",
    "passivity": "passivity-based",
    "decoupled_aware": "decoupled, L s in the QP",
    "passivity_unaware": "passivity, L s outside the QP",
}
COLORS = {
    "none": "tab:red",
    "decoupled": "tab:orange",
    "passivity": "tab:blue",
    "decoupled_aware": "tab:brown",
    "passivity_unaware": "tab:purple",
}
DESIRED = dict(color="black", linestyle="--", linewidth=1.0, label="desired")


def _save(fig, path) -> Path:
    path = Path(path)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _overlay(ax, traces: dict, actual, desired=None, column=None):
    """Each controller's `actual` series, then the desired one of the longest run (the
    controllers' desired trajectories are the same up to when their contact switches happened)."""
    longest = max(traces.values(), key=lambda tr: len(tr["t"]))
    for mode, tr in traces.items():
        y = tr[actual] if column is None else tr[actual][:, column]
        ax.plot(tr["t"], y, color=COLORS.get(mode), label=LABELS.get(mode, mode), linewidth=1.2)
    if desired is not None:
        y = longest[desired] if column is None else longest[desired][:, column]
        ax.plot(longest["t"], y, **DESIRED)
    ax.grid(True, alpha=0.3)


def chest_pitch(bowing: dict, path) -> Path:
    """Fig. 3: chest pitch in bowing, one panel per gain set; `bowing` is {gain set: {mode: trace}}."""
    sets = sorted(bowing)
    fig, axes = plt.subplots(1, len(sets), figsize=(6 * len(sets), 4), squeeze=False, sharey=True)
    for ax, g in zip(axes[0], sets):
        _overlay(ax, bowing[g], "chest_pitch_deg", "chest_pitch_desired_deg")
        ax.set_title(f"Chest pitch (bowing), gain set {g}")
        ax.set_xlabel("t [s]")
    axes[0][0].set_ylabel("pitch [deg]")
    axes[0][0].legend(loc="best", fontsize=8)
    return _save(fig, path)


def _xyz_figure(traces, rows, title, path) -> Path:
    fig, axes = plt.subplots(len(rows), 1, figsize=(8, 2.6 * len(rows)), sharex=True, squeeze=False)
    for ax, (label, actual, desired, column) in zip(axes[:, 0], rows):
        _overlay(ax, traces, actual, desired, column)
        ax.set_ylabel(label)
    axes[0, 0].set_title(title)
    axes[0, 0].legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("t [s]")
    return _save(fig, path)


def com_and_base(lifting: dict, path) -> Path:
    """Fig. 6: CoM x, y and floating-base height in lifting_feet; `lifting` is {mode: trace}."""
    rows = [
        ("CoM x [m]", "com", "com_desired", 0),
        ("CoM y [m]", "com", "com_desired", 1),
        ("base z [m]", "base_height", "base_height_desired", None),
    ]
    return _xyz_figure(lifting, rows, "CoM and base height (lifting feet)", path)


def right_hand(lifting: dict, path) -> Path:
    """Fig. 7: right-hand position in lifting_feet."""
    rows = [(f"hand {a} [m]", "right_hand", "right_hand_desired", i) for i, a in enumerate("xyz")]
    return _xyz_figure(lifting, rows, "Right hand position (lifting feet)", path)


def left_foot(lifting: dict, path) -> Path:
    """Fig. 8: left-foot (sole centre) position in lifting_feet; desired only while it is a task."""
    rows = [(f"foot {a} [m]", "left_foot", "left_foot_desired", i) for i, a in enumerate("xyz")]
    return _xyz_figure(lifting, rows, "Left foot position (lifting feet)", path)


TRANSFER_PHASE = "com_over_left"  # where the paper reads Fig. 9's ~500 N: the CoM moving onto the left foot


def left_normal_force(lifting: dict, path) -> Path:
    """Fig. 9: left sole normal force, what the QP expects vs what the simulator measures, one
    panel per controller, each run's CoM transfer onto the left foot shaded."""
    modes = list(lifting)
    fig, axes = plt.subplots(len(modes), 1, figsize=(8, 2.6 * len(modes)), sharex=True, squeeze=False)
    for ax, mode in zip(axes[:, 0], modes):
        tr = lifting[mode]
        for p in tr.get("phases", []):
            if p["name"] == TRANSFER_PHASE:
                end = p["end_s"] if p["end_s"] is not None else tr["t"][-1]
                ax.axvspan(p["start_s"], end, color="0.85", zorder=0, label="CoM over the left foot")
        ax.plot(tr["t"], tr["left_normal_force_measured"], color=COLORS.get(mode), label="measured")
        ax.plot(
            tr["t"], tr["left_normal_force_expected"], color="black", linestyle="--", linewidth=1.0, label="QP expected"
        )
        ax.set_ylabel("F_z [N]")
        ax.set_title(f"Left sole normal force, {LABELS.get(mode, mode)}", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("t [s]")
    return _save(fig, path)


def paper_figures(results, out_dir) -> list[Path]:
    """Every figure whose runs are in `results` (RunResults with traces) into out_dir."""
    out_dir = Path(out_dir)
    bowing: dict[str, dict[str, dict]] = {}  # gain set -> mode -> trace
    lifting: dict[str, dict] = {}  # mode -> trace
    for r in results:
        if not r.trace:
            continue
        if r.spec.scenario == "bowing":
            bowing.setdefault(r.spec.gains, {})[r.spec.mode] = r.trace
        elif r.spec.scenario == "lifting_feet":
            lifting[r.spec.mode] = r.trace
    paths = []
    if bowing:
        paths.append(chest_pitch(bowing, out_dir / "fig3_chest_pitch.png"))
    if lifting:
        paths.append(com_and_base(lifting, out_dir / "fig6_com_base_height.png"))
        paths.append(right_hand(lifting, out_dir / "fig7_right_hand.png"))
        paths.append(left_foot(lifting, out_dir / "fig8_left_foot.png"))
        paths.append(left_normal_force(lifting, out_dir / "fig9_left_normal_force.png"))
    return paths


def sweep_success(sweep: dict, out_dir) -> list[Path]:
    """One bar chart per mode: success rate over the seeds at each torque scale."""
    out_dir = Path(out_dir)
    paths = []
    scales = sweep["torque_scales"]
    for mode in sweep["modes"]:
        rates = [sweep["success_rate"][mode][f"{s:g}"] for s in scales]
        fig, ax = plt.subplots(figsize=(5, 3.5))
        x = np.arange(len(scales))
        ax.bar(x, [100 * r for r in rates], color=COLORS.get(mode))
        for xi, r in enumerate(rates):
            ax.text(xi, 100 * r + 2, f"{100 * r:.0f}%", ha="center", fontsize=9)
        ax.set_xticks(x, [f"{s:g}" for s in scales])
        ax.set_ylim(0, 110)
        ax.set_xlabel("simulated torque scale")
        ax.set_ylabel("success [%]")
        ax.set_title(f"{LABELS.get(mode, mode)}: {sweep['scenario']}, {len(sweep['seeds'])} mass seeds", fontsize=10)
        ax.grid(True, axis="y", alpha=0.3)
        paths.append(_save(fig, out_dir / f"sweep_success_{mode}.png"))
    return paths
