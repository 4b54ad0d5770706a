"""The docs pages' tables of measured numbers, each generated from committed JSON that records the
command and the commit that produced it (the `provenance` every hrpqp JSON starts with), so that no
table can silently go stale: a table sits in its page between

    <!-- measured:NAME -->  ...  <!-- /measured:NAME -->

and `make docs` rewrites what is between from TABLES[NAME]'s files; the line above each table says
which command, at which commit, produced it. A JSON without a provenance (commit and command) is
refused rather than shown.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from hrp_qp_control.experiments.report import margin as mg
from hrp_qp_control.experiments.report import report_md
from hrp_qp_control.experiments.report.estimation_table import estimation_section

REPO = Path(__file__).resolve().parents[3]
DOCS = REPO / "docs"
BLOCK = re.compile(r"(<!-- measured:([\w-]+) -->\n)(.*?)(<!-- /measured:\2 -->)", re.S)


class ProvenanceError(ValueError):
    """A measured JSON that does not say what produced it."""


@dataclass(frozen=True)
class Table:
    files: tuple[str, ...]  # repository-relative JSON files, read in this order
    render: Callable[[list[dict]], str]  # their contents -> Markdown (without the provenance)


def provenance_line(path: str, data: dict) -> str:
    """Which command, at which commit, produced `data` (ProvenanceError when it does not say)."""
    p = data.get("provenance") or {}
    if not p.get("commit") or not p.get("command"):
        raise ProvenanceError(f"{path}: no provenance (commit and command): re-run the command that writes it")
    changed = f", with local changes to {', '.join(p['modified'])}" if p.get("modified") else ""
    load, cores = p.get("load_average"), p.get("cores")
    context = (f"; load average {load[0]:g}" + (f" on {cores} cores" if cores else "")) if load else ""
    late = f"; provenance recorded {p['recorded']}" if p.get("recorded") else ""  # not by the command itself
    return f"`{p['command']}` at commit {p['commit'][:7]}{changed} ({p.get('date', '?')[:10]}{context}; `{path}`{late})"


def render_block(table: Table) -> str:
    datas = [json.loads((REPO / f).read_text()) for f in table.files]
    sources = [provenance_line(f, d) for f, d in zip(table.files, datas, strict=True)]
    head = (
        "Measured by " + "; ".join(sources) + "."
        if len(sources) == 1
        else "Measured by:\n\n" + "\n".join(f"- {s}" for s in sources)
    )
    return f"{head}\n\n{table.render(datas).rstrip()}\n"


def update_page(text: str, tables: dict[str, Table] | None = None) -> str:
    """`text` with each measured block regenerated (KeyError naming an unknown block)."""
    tables = TABLES if tables is None else tables

    def fill(m: re.Match) -> str:
        name = m.group(2)
        if name not in tables:
            raise KeyError(f"measured block {name!r}: no such table (known: {sorted(tables)})")
        return m.group(1) + render_block(tables[name]) + m.group(4)

    return BLOCK.sub(fill, text)


def pages() -> list[Path]:
    return sorted(DOCS.glob("*.md"))


# -- renderers --------------------------------------------------------------------------------------


def _us(s: dict | None, key: str = "median_us") -> str:
    return "-" if not s or s.get(key) is None else f"{s[key]:.0f}"


def _step(s: dict) -> str:
    return f"{_us(s)} / {_us(s, 'p99_us')} / {_us(s, 'max_us')} us (thread CPU median {_us(s, 'cpu_median_us')} us)"


def _phases(s: dict) -> str:
    return ", ".join(_us(s["breakdown"][p]) for p in ("dynamics", "assembly", "solve", "torque")) + " us"


def _paired(v: dict | None) -> str:
    return "not run" if v is None else f"{v['median']:.2f} [{v['min']:.2f}..{v['max']:.2f}]"


def bench_table(datas: list[dict]) -> str:
    """`hrpqp bench --json`: the step of each contact model with its phases, the floors, the peers,
    the worst tick, the closed loops and the goal flood."""
    (r,) = datas
    st = r["settings"]
    rows = [
        ("ours, passivity, wrench (headline): median / p99 / max", _step(r["ours_wrench"])),
        ("  dynamics, assembly, solve, torque (medians)", _phases(r["ours_wrench"])),
        ("ours, passivity, pyramid: median / p99 / max", _step(r["ours_pyramid"])),
        ("  dynamics, assembly, solve, torque (medians)", _phases(r["ours_pyramid"])),
        ("ours, none / decoupled (wrench): median", f"{_us(r['modes']['none'])} / {_us(r['modes']['decoupled'])} us"),
    ]
    for key in ("ours_wrench", "ours_pyramid"):
        s = r[key]
        q = s["qp_size"]
        rows.append(
            (
                f"QP n / n_eq / n_in, QP failures ({s['contact_model']})",
                f"{q['n']} / {q['n_eq']} / {q['n_in']}, {s['qp_failures']} in {s['repeats']} x {s['steps']} ticks"
                + (f", {q['solver']}" if "solver" in q else ""),
            )
        )
    for key in ("floor", "floor_pyramid"):
        f = r[key]
        rows.append(
            (
                f"floor, {f['contact_model']}: pinocchio (same quantities) + one cold QP solve",
                f"{_us(f['pinocchio'])} + {_us(f['qp_cold'])} us",
            )
        )
    rows.append(
        (
            "own code / pinocchio floor, same ticks: wrench, pyramid",
            f"{r['floor']['own_over_pinocchio_same_ticks']['median']:.2f}, "
            f"{r['floor_pyramid']['own_over_pinocchio_same_ticks']['median']:.2f}",
        )
    )
    rows.append(
        (
            "of our own code (wrench): its pinocchio calls + the rest",
            f"{_us(r['floor']['own_pinocchio_calls'])} + {_us(r['floor']['own_python_numpy'])} us",
        )
    )
    for peer, name in (("tsid", "TSID"), ("placo", "PlaCo")):
        p, paired = r[peer], r["ratios_paired"]
        if p is None:
            rows.append((f"{name}", r["peers_reasons"].get(peer, "not run")))
            continue
        rows += [
            (f"{name} {p['version']}: median / p99", f"{_us(p)} / {_us(p, 'p99_us')} us"),
            (
                f"ours / {name}, paired by repeat, wrench; pyramid: median [min..max]",
                f"{_paired(paired[f'ours_over_{peer}'])}; {_paired(paired[f'ours_pyramid_over_{peer}'])}",
            ),
        ]
    for model, w in r["worst_tick"].items():
        rows.append(
            (
                f"worst tick with pathological episodes, {model}: wall / thread CPU",
                f"{w['max_tick_us'] / 1e3:.1f} / {w['cpu_max_tick_us'] / 1e3:.1f} ms",
            )
        )
    cl = r["closed_loop"]
    ip, nodes, rt, fl = cl["inprocess"], cl["nodes"], cl["middleware_roundtrip"], cl["goal_flood"]
    rows += [
        (
            f"in-process closed loop ({ip['scenario']}, {ip['simulated_s']:g} s simulated)",
            f"{ip['rtf']:.2f} x real time",
        ),
        (f"three nodes over DDS, lockstep ({nodes['simulated_s']:g} s simulated)", f"{nodes['rtf']:.2f} x real time"),
        (
            "sim -> command round trip through the nodes: median / p99",
            f"{nodes['roundtrip_median_us'] / 1e3:.2f} / {nodes['roundtrip_p99_us'] / 1e3:.2f} ms",
        ),
        (
            f"middleware round trip ({rt['backend']}, two processes): median / p99",
            f"{rt['median_us'] / 1e3:.2f} / {rt['p99_us'] / 1e3:.2f} ms",
        ),
        _flood_row(fl),
    ]
    robot = r["robot"]
    lines = [
        f"Robot {robot['name']} ({robot['joints']} joints); {st['repeats']} repeats x {st['steps']} steps; wall time "
        "unless said.",
        "",
        "| | measured |",
        "|---|---|",
    ]
    return "\n".join(lines + [f"| {a} | {b} |" for a, b in rows])


def _flood_row(fl: dict) -> tuple[str, str]:
    if fl.get("goals_per_s") is None:
        return "goal flood (realtime)", f"not measured ({fl.get('reason', 'no reason recorded')})"
    return (
        f"goal flood ({fl['goals']} CoM goals, realtime): goals/s; 200 Hz ticks skipped, max cycle",
        f"{fl['goals_per_s']:.0f}; {fl['during']['skipped_ticks']}, {fl['during']['max_cycle_ms']:.2f} ms "
        f"(before the flood: {fl['before']['skipped_ticks']}, {fl['before']['max_cycle_ms']:.2f} ms)",
    )


def reproduce_tables(datas: list[dict]) -> str:
    """`hrpqp reproduce`'s summary.json: its runs and the paper's claims, as report.md has them."""
    (s,) = datas
    settings = s["settings"]
    return "\n".join(
        [
            f"Set-up `{settings['setup']}` ({settings['setup_summary']}); {report_md.robot_line(settings['robot'])}",
            "",
            report_md.runs_table(s["runs"]),
            "",
            report_md.claims_table(s["runs"], s.get("margin"), settings["setup"]),
            "",
            *estimation_section(s["runs"])[2:],  # its rows without the heading: the page has its own
        ]
    )


EXTRA_COLUMNS = [
    ("phase at the end", lambda s: s.get("scenario_phase") or "-"),
    ("L foot rise [mm]", lambda s: "-" if s.get("left_foot_rise_m") is None else f"{1e3 * s['left_foot_rise_m']:.0f}"),
    ("windup ticks", lambda s: "-" if s.get("windup_ticks") is None else f"{s['windup_ticks']} of {s['ticks']}"),
]


def runs_table(datas: list[dict]) -> str:
    """Several JSON files of runs (a reproduce summary's runs, `hrpqp simulate --json` summaries) as
    one table of runs: report.md's columns, the phase reached, the left foot's rise and the ticks with
    the anti-windup active."""
    runs = [r for d in datas for r in (d["runs"] if "runs" in d else [dict(d, name=_simulate_name(d))])]
    columns = [*report_md.COLUMNS, *EXTRA_COLUMNS]
    rows = ["| " + " | ".join(c for c, _ in columns) + " |", "|" + "---|" * len(columns)]
    return "\n".join(rows + ["| " + " | ".join(f(s) for _, f in columns) + " |" for s in runs])


def _simulate_name(summary: dict) -> str:
    """scenario_mode, and the robot file when it is not the robot's own (another start, say)."""
    name = f"{summary['scenario']}_{summary['mode']}"
    robot = summary.get("robot") or {}
    file = Path(robot.get("file") or "")
    return name if not robot.get("file") or file.stem == robot.get("name") else f"{name} ({file.name})"


def sweep_table(datas: list[dict]) -> str:
    (sweep,) = datas
    failures = report_md.sweep_failures(sweep)
    return "\n".join(
        [report_md.sweep_table(sweep), *(["", "Runs that did not succeed:", "", *failures] if failures else [])]
    )


def _runs_measured_by(m: dict) -> str:
    """The runs' own provenance in a combined margin (`--from`): each input's command, commit and
    compute (the combined file's provenance is the combination's)."""
    lines = []
    for i in m.get("inputs") or []:
        p = i.get("provenance") or {}
        c = i.get("compute") or (p if "wall_s" in p else {})  # a margin written before `compute` had its own key
        what = f"`{p.get('command', '?')}` at commit {str(p.get('commit'))[:7]}"
        if c:
            what += (
                f": {c['wall_s'] / 3600:.2f} h wall, {c['cpu_s_local_children'] / 3600:.2f} h CPU of its run "
                f"processes, {c['runs_executed']} runs executed, {c['runs_shared']} shared"
            )
        lines.append(f"- {what}")
    return "Runs by:\n\n" + "\n".join(lines) if lines else ""


def margin_summary(datas: list[dict]) -> str:
    """`hrpqp margin --json`: the limit interval of each set-up, mode and anti-windup beside the
    prediction, then the runs' own provenance."""
    (m,) = datas
    return "\n\n".join(x for x in (mg.margin_table(m), _runs_measured_by(m)) if x)


def margin_rates(datas: list[dict]) -> str:
    return mg.rate_table(datas[0])


def margin_comparison(datas: list[dict]) -> str:
    return mg.comparison_table(datas[0])


def margin_crossed(datas: list[dict], setup: str = "table2_fd") -> str:
    return mg.crossed_table(datas[0], setup) or f"(no crossed mode on {setup} in this margin)"


def margin_verdicts(datas: list[dict]) -> str:
    """The paper's margin claim read on each set-up and anti-windup the margin has."""
    (m,) = datas
    lines = []
    for u in m["setups"]:
        for w in m["anti_windups"]:
            ours, verdict = mg.margin_verdict(m, u, w)
            if not verdict.startswith("not run"):
                lines.append(f"- {ours}: **{verdict}**")
    return "\n".join(lines)


def margin_predictions(datas: list[dict]) -> str:
    """predicted_lambda_limit per set-up and mode: the smallest over the seeds, each seed's, the
    joints of the limiting mode (and how many modes share the limit)."""
    (m,) = datas
    rows = [
        "| set-up | mode | velocity | predicted limit (smallest over the seeds) | per seed | limiting mode's joints |",
        "|---|---|---|---|---|---|",
    ]
    for u, by_mode in m["predicted_lambda_limit"].items():
        for mode, p in by_mode.items():
            seeds = ", ".join("stable" if x is None else f"{x:g}" for x in p["by_seed"])
            d = p["dominant_joints"]
            joints = ", ".join(d["joints"])
            if d["modes_at_the_limit"] > 1:
                joints += f" (one of {d['modes_at_the_limit']} modes at the same limit)"
            rows.append(f"| {u} | {mode} | {p['velocity']} | {mg.show_prediction(p)} | {seeds} | {joints} |")
    return "\n".join(rows)


def transfer_gap(datas: list[dict]) -> str:
    """A reproduce summary's lifting-feet runs: the left sole's normal-force gap while the CoM moves
    over the left foot (the paper's Fig. 9), beside the whole run's mean."""
    (s,) = datas
    rows = [
        "| mode | fell | gap in com_over_left: mean | p99 | 0.5 s peak (window's end) | QP / measured mean force | "
        "whole-run mean gap |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in s["runs"]:
        if r["scenario"] != "lifting_feet":
            continue
        g = report_md._transfer(r)
        whole = (r.get("normal_force_gap_mean_N") or {}).get("left")
        cells = (
            ["-"] * 4
            if not g
            else [
                f"{g['mean_N']:.0f} N",
                f"{g['p99_N']:.0f} N",
                f"{g['peak_avg_N']:.0f} N ({g['peak_avg_end_s']:.1f} s)",
                f"{g['expected_mean_N']:.0f} / {g['measured_mean_N']:.0f} N",
            ]
        )
        rows.append(f"| {r['mode']} | {'yes' if r['fell'] else 'no'} | " + " | ".join(cells) + f" | {whole:.0f} N |")
    return "\n".join(rows)


def _table(head: tuple, rows: list[tuple]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    return "\n".join([*lines, *("| " + " | ".join(map(str, r)) + " |" for r in rows)])


def _e(v: float | None) -> str:
    return "-" if v is None else f"{v:.1e}"


def solver_tables(datas: list[dict]) -> str:
    """`hrpqp bench --solvers --json`: every backend and formulation on the recorded QPs (feasible
    ones, infeasible ones), and the reduced QP against the full one."""
    (r,) = datas
    qs, bar, st = r["qp_set"], r["bar"], r["settings"]
    before = r.get("load_average_before")
    intro = (
        f"{qs['qps']} QPs in {qs['segments']} segments ({qs['timed']} timed, {qs['infeasible']} infeasible), "
        f"recorded by `{qs['recorded_by']}` at commit {str(qs['recorded_at_commit'])[:7]}; "
        f"{r['repeats']} repeats, backends interleaved QP by QP, pinned to core {st.get('pinned_core')}"
        + (f", load average {before[0]:g} before" if before else "")
        + f". Bar: residuals <= {bar['residual']:g}, torques within {bar['torque_nm']:g} N m of the reference."
    )
    feasible, infeasible = [], []
    for name, s in r["solvers"].items():
        f, i = s["feasible"], s["infeasible"]
        feasible.append(
            (
                f"`{name}`",
                _us(f),
                _us(f, "p99_us"),
                _us(f, "max_us"),
                f"{_us(f.get('cpu'))} / {_us(f.get('cpu'), 'p99_us')}",
                f"{f['iterations_median']:.0f} / {f['iterations_max']}",
                _e(f["primal_max"]),
                _e(f["dual_max"]),
                _e(f["torque_err_max_nm"]),
                f"{f['solved']} / {f['qps']}",
                f"{f['within_bar']} / {f['qps']}",
                "**pass**" if s["passes_bar"] else "fail",
            )
        )
        infeasible.append(
            (
                f"`{name}`",
                f"{i['detected']} / {i['qps']}",
                i["reported_solved"],
                ", ".join(i["other_statuses"]) or "-",
                _us(i),
                _us(i, "max_us"),
                i["iterations_max"],
            )
        )
    reduced = [
        (
            f"`{name}`",
            _e(c["torque_diff_max_nm"]),
            c["both_solved"],
            f"{c['time_ratio_median']:.2f}",
            f"{c['time_ratio_p99']:.2f}",
        )
        for name, c in r["reduced_vs_full"].items()
    ]
    head: tuple[str, ...] = (
        "backend",
        "median us",
        "p99 us",
        "max us",
        "thread CPU median / p99 us",
        "iterations median / max",
    )
    head += ("primal max", "dual max", "torque error max [N m]", "solved", "within bar", "bar")
    return "\n\n".join(
        [
            intro,
            "Feasible QPs:",
            _table(head, feasible),
            "Infeasible QPs:",
            _table(
                ("backend", "reported infeasible", "reported solved", "else", "median us", "max us", "iterations max"),
                infeasible,
            ),
            "The reduced QP against the full one, same backend, QP for QP:",
            _table(
                ("backend", "torque difference max [N m]", "both solved", "time reduced / full, median", "p99"), reduced
            ),
            f"Within the bar on every QP: {', '.join(f'`{n}`' for n in r['passing']) or 'none'}; the fastest of them "
            f"(median, feasible QPs): `{r['fastest_passing']}`.",
        ]
    )


TABLES = {
    "bench": Table(("docs/data/bench.json",), bench_table),
    "reproduce-table2_fd": Table(("docs/data/reproduce_table2_fd.json",), reproduce_tables),
    "reproduce-table2": Table(("docs/data/reproduce_table2.json",), reproduce_tables),
    "reproduce-current": Table(("docs/data/reproduce_current.json",), reproduce_tables),
    # the controller on the truth and on the estimate, the same commit and settings (docs/estimation.md)
    "reproduce-table2_fd-paired": Table(("docs/data/reproduce_table2_fd_paired.json",), reproduce_tables),
    "reproduce-table2_fd_estimated": Table(("docs/data/reproduce_table2_fd_estimated.json",), reproduce_tables),
    "talos": Table(
        (
            "docs/data/talos_reproduce_current.json",
            "docs/data/talos_stand_none.json",
            "docs/data/talos_stand_decoupled.json",
            "docs/data/talos_stand_passivity.json",
        ),
        runs_table,
    ),
    "h1": Table(
        (
            "docs/data/h1_stand_none.json",
            "docs/data/h1_stand_decoupled.json",
            "docs/data/h1_stand_passivity.json",
            "docs/data/h1_stand_bent_knees_passivity.json",
            "docs/data/h1_lifting_feet_none.json",
            "docs/data/h1_lifting_feet_decoupled.json",
            "docs/data/h1_lifting_feet_passivity.json",
        ),
        runs_table,
    ),
    "sweep": Table(("docs/data/sweep.json",), sweep_table),
    "margin": Table(("docs/margin.json",), margin_summary),
    "margin-rates": Table(("docs/margin.json",), margin_rates),
    "margin-daqp": Table(("docs/data/margin_daqp.json",), margin_summary),
    "margin-daqp-rates": Table(("docs/data/margin_daqp.json",), margin_rates),
    "margin-comparison": Table(("docs/margin.json",), margin_comparison),
    "margin-crossed": Table(("docs/margin.json",), margin_crossed),
    "margin-verdicts": Table(("docs/margin.json",), margin_verdicts),
    "margin-predictions": Table(("docs/margin.json",), margin_predictions),
    "transfer-gap": Table(("docs/data/reproduce_table2_fd.json",), transfer_gap),
    "margin-estimated": Table(("docs/data/margin_estimated.json",), margin_summary),
    "solvers": Table(("docs/data/solvers.json",), solver_tables),
}
