"""The bench report as one figure: each controller's step time (median bar, p99 whisker, the spread
of repeat medians as a band), ours split into its phases and the floor into its two parts, with the
issue's target (0.8 x the faster peer's median) and the 1 ms p99 line."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after the backend choice)

PHASE_COLORS = {"dynamics": "tab:blue", "assembly": "tab:cyan", "solve": "tab:purple", "torque": "tab:gray"}
TARGET_FRACTION = 0.8  # of the faster peer's median


def _rows(report: dict) -> list[tuple[str, dict, list[tuple[str, float, str]]]]:
    """(label, figure, stacked parts (name, us, color)) from the slowest-to-read to the fastest."""

    def phases(s):
        return [(p, s["breakdown"][p]["median_us"], PHASE_COLORS.get(p, "tab:gray")) for p in s["breakdown"]]

    model = report["ours"]["contact_model"]
    rows = [(f"ours, {mode}, {model}", s, phases(s)) for mode, s in report["modes"].items()]
    for key in (k for k in report if k.startswith("ours_") and report[k]["contact_model"] != model):
        s = report[key]
        rows.append((f"ours, {s['mode']}, {s['contact_model']}", s, phases(s)))
    for key in ("floor", *(k for k in report if k.startswith("floor_"))):
        f = report[key]
        rows.append(
            (
                f"floor, {f['contact_model']}: pinocchio + cold QP",
                f,
                [
                    ("pinocchio", f["pinocchio"]["median_us"], "tab:green"),
                    ("cold QP solve", f["qp_cold"]["median_us"], "tab:olive"),
                ],
            )
        )
    for peer, color in (("tsid", "tab:red"), ("placo", "tab:orange")):
        p = report.get(peer)
        if p is not None:
            rows.append(
                (f"{peer.upper() if peer == 'tsid' else 'PlaCo'} {p['version']}", p, [(None, p["median_us"], color)])
            )
    return rows


def plot_bench(report: dict, path) -> Path:
    rows = _rows(report)
    fig, ax = plt.subplots(figsize=(8.5, 0.55 * len(rows) + 1.6))
    seen = set()
    for y, (_label, s, parts) in enumerate(rows):
        left = 0.0
        for name, us, color in parts:
            ax.barh(y, us, left=left, color=color, height=0.6, label=None if name in seen else name)
            seen.add(name)
            left += us
        ax.plot([s["median_us"], s["p99_us"]], [y, y], color="black", linewidth=1.0)
        ax.plot(s["p99_us"], y, marker="|", color="black", markersize=10)
        spread = s.get("spread_us") or [r["median_us"] for r in s.get("repeats", [])]
        if spread:
            ax.plot([min(spread), max(spread)], [y + 0.38, y + 0.38], color="black", linewidth=2.5)
    peers = [report[p]["median_us"] for p in ("tsid", "placo") if report.get(p) is not None]
    if peers:
        ax.axvline(
            TARGET_FRACTION * min(peers),
            color="tab:red",
            linestyle="--",
            linewidth=1.0,
            label=f"target: {TARGET_FRACTION:g} x the faster peer",
        )
    ax.axvline(1000.0, color="black", linestyle=":", linewidth=1.0, label="1 ms (p99 target)")
    ax.set_yticks(range(len(rows)), [r[0] for r in rows])
    ax.invert_yaxis()
    ax.set_xlabel("control step, us (bar: median; whisker to p99; thick line below: spread of repeat medians)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=4, fontsize=8, frameon=False)
    ax.set_title("hrpqp bench: one control step, state in -> torque out")
    ax.grid(axis="x", alpha=0.3)
    path = Path(path)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_solvers(report: dict, path: str | Path) -> None:
    """`hrpqp bench --solvers`' report as one figure: per backend and formulation, the solve time
    on the feasible recorded QPs (median bar, p99 whisker, max dot) and on the infeasible ones."""
    names = list(report["solvers"])
    fig, axes = plt.subplots(1, 2, figsize=(11, 0.45 * len(names) + 1.6), sharey=True)
    for ax, key, title in zip(axes, ("feasible", "infeasible"), ("feasible QPs", "infeasible QPs")):
        for i, name in enumerate(names):
            s = report["solvers"][name][key]
            if "median_us" not in s:
                continue
            ok = report["solvers"][name]["passes_bar"]
            ax.barh(i, s["median_us"], color="tab:blue" if ok else "tab:gray")
            ax.plot([s["median_us"], s["p99_us"]], [i, i], color="black", lw=1)
            ax.plot(s["max_us"], i, "o", color="tab:red", ms=3)
        ax.set_xscale("log")
        ax.set_xlabel("solve time [us] (bar median, line to p99, dot max)")
        ax.set_title(f"{title} ({report['solvers'][names[0]][key]['qps']})")
        ax.grid(axis="x", which="both", alpha=0.3)
    axes[0].set_yticks(range(len(names)), names)
    axes[0].invert_yaxis()
    fig.suptitle("QP backends on the recorded QP set (blue: within the accuracy bar on every QP)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
