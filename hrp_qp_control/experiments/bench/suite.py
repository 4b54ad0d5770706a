"""`hrpqp bench`: every measurement in one run, the JSON report and its table.

Statistics: each repeat runs the benchmark scenario for `steps` control steps from the initial
state; a repeat's figures are the median and p99 over its steps, the reported figure is the median
over repeats, and `spread_us` is [min, max] of the per-repeat medians (the machine's noise).

The machine's speed drifts over minutes, so the headline mode (both contact models) and the peers
are interleaved: repeat r of ours with each contact model, then repeat r of TSID, then of PlaCo,
for every r. `ours` is the headline contact model (HEADLINE_MODEL, the faster one), also reported
as `ours_<model>` beside the other. `ratios` divides the medians over repeats; `ratios_paired`
divides within each repeat (ours_r / peer_r, seconds apart rather than minutes) and gives the
median, min and max of those per-repeat ratios. `max_tick_us` is the worst step of runs with
pathological episodes (bench/worst_tick.py).
"""

from __future__ import annotations

import math
import os
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from hrp_qp_control.params.controller import CONTACT_MODELS
from hrp_qp_control.controller.controller import STEP_PHASES
from hrp_qp_control.controller.integral import MODES
from hrp_qp_control.robot.description import ConfigError
from .closed_loop_bench import inprocess_rtf, ros_path, two_process_roundtrip
from .floors import FloorProbe
from ..report.runs import robot_identity
from .goal_flood import goal_flood
from .ours import Bench, BenchSetup
from .peer_robot import write_peer_robot_spec
from .peers.runner import PEERS, PeerSeries
from .worst_tick import measure_worst_tick

HEADLINE_MODE = "passivity"
HEADLINE_MODEL = "wrench"  # contacts.model of `ours`: the faster of the two in our runs
OVERHEAD_PHASES = ("dynamics", "assembly", "torque")  # our own code around the solve


@dataclass
class BenchSettings:
    steps: int = 2000
    repeats: int = 3
    peers: bool = False
    closed_loop_s: float | None = None  # simulated seconds of lifting_feet (None: the whole scenario)
    nodes_s: float = 10.0  # simulated seconds of lifting_feet through the nodes, lockstep, each backend
    realtime_s: float = 24.0  # the same in realtime (24 s: the whole scenario and its last hold)
    roundtrip_samples: int = 2000
    flood_goals: int = 10_000  # CoM goals of the goal flood (realtime, over DDS)
    repo_root: str = "."
    robot: str | None = None  # a packaged robot or a robot file; None: controller.yaml's


def _stats(per_repeat_s: list[np.ndarray]) -> dict:
    """median/p99 (us) over each repeat's steps, then the median over repeats, and the spread."""
    medians = [float(np.median(x)) * 1e6 for x in per_repeat_s]
    p99s = [float(np.percentile(x, 99)) * 1e6 for x in per_repeat_s]
    return {
        "median_us": float(np.median(medians)),
        "p99_us": float(np.median(p99s)),
        "spread_us": [min(medians), max(medians)],
    }


def _mode_stats(runs: list[dict]) -> dict:
    out = _stats([r["step_s"] for r in runs])
    out["cpu_median_us"] = float(np.median([np.median(r["cpu_s"]) for r in runs])) * 1e6
    out["cpu_p99_us"] = float(np.median([np.percentile(r["cpu_s"], 99) for r in runs])) * 1e6
    out["breakdown"] = {name: _stats([r["phase_s"][:, i] for r in runs]) for i, name in enumerate(STEP_PHASES)}
    out["max_us"] = float(max(r["step_s"].max() for r in runs)) * 1e6
    out["steps"] = min(r["steps"] for r in runs)
    out["repeats"] = len(runs)
    out["fell"] = any(r["fell"] for r in runs)
    out["qp_failures"] = sum(r["qp_failures"] for r in runs)
    out["com_rms_m"] = max(r["com_rms_m"] for r in runs)
    out["hands_rms_m"] = max(r["hands_rms_m"] for r in runs)
    return out


def _setup(model: str, settings: BenchSettings) -> BenchSetup:
    return BenchSetup(robot=settings.robot, contact_model=model)


def measure_mode(mode: str, settings: BenchSettings, model: str = HEADLINE_MODEL) -> dict:
    bench = Bench(mode, _setup(model, settings))
    return _mode_stats([bench.run(settings.steps) for _ in range(settings.repeats)])


def _paired(ours_us: list[float], peer_us: list[float]) -> dict:
    per_repeat = [o / p for o, p in zip(ours_us, peer_us)]
    return {
        "median": float(np.median(per_repeat)),
        "min": min(per_repeat),
        "max": max(per_repeat),
        "per_repeat": per_repeat,
    }


def measure_headline_and_peers(settings: BenchSettings, progress=print) -> tuple[dict, dict, dict]:
    """({contact model: headline mode's figures}, peers' results, paired ratios): for each repeat,
    ours with each contact model, then every peer, one after another on the same core, so that
    each repeat's ours/peer ratio sees one machine speed."""
    benches = {model: Bench(HEADLINE_MODE, _setup(model, settings)) for model in CONTACT_MODELS}
    desc = benches[HEADLINE_MODEL].desc
    series, refused = None, None
    if settings.peers:
        try:  # the peers run on the same robot: its model, joint order, frames and soles
            series = PeerSeries(
                settings.repo_root, desc.model_path, settings.steps, robot_spec=write_peer_robot_spec(desc)
            )
        except ConfigError as e:
            refused = str(e)
    runs: dict[str, list[dict]] = {model: [] for model in CONTACT_MODELS}  # Bench.run's result of each repeat
    peer_us: dict[str, list[float]] = {name: [] for name in PEERS}  # each repeat's median step
    for r in range(settings.repeats):
        progress(
            f"ours, {HEADLINE_MODE} mode, contact models {', '.join(CONTACT_MODELS)}"
            + (", then the peers" if series else "")
            + f": repeat {r + 1}/{settings.repeats}, {settings.steps} steps"
        )
        for model, bench in benches.items():
            runs[model].append(bench.run(settings.steps))
        if series is not None:
            for name, report in series.run_repeat().items():
                peer_us[name].append(report["median_us"])
    if series is None:
        peers: dict[str, dict | None] = {name: None for name in PEERS}
        peers["reasons"] = {name: refused or "not run (no --peers)" for name in PEERS}
    else:
        peers = series.results()
    paired = {}
    for model in (HEADLINE_MODEL, *(m for m in CONTACT_MODELS if m != HEADLINE_MODEL)):
        ours_us = [float(np.median(run["step_s"])) * 1e6 for run in runs[model]]
        tag = "ours" if model == HEADLINE_MODEL else f"ours_{model}"
        paired.update(
            {f"{tag}_over_{name}": None if peers[name] is None else _paired(ours_us, peer_us[name]) for name in PEERS}
        )
    return {model: _mode_stats(r) for model, r in runs.items()}, peers, paired


def measure_floors(settings: BenchSettings, model: str = HEADLINE_MODEL) -> dict:
    """Both floors at the states and QPs of the headline mode's run (untimed controller)."""
    bench = Bench(HEADLINE_MODE, _setup(model, settings))
    pin_runs, qp_runs, total_runs, unsolved, same_ticks, calls_runs, glue = [], [], [], 0, [], [], []
    overhead = [STEP_PHASES.index(p) for p in OVERHEAD_PHASES]
    for _ in range(settings.repeats):
        probe = FloorProbe(bench.ctrl, settings.steps)
        run = bench.run(settings.steps, on_tick=probe)
        n = probe.n
        pin_runs.append(probe.pin_s[:n])
        qp_runs.append(probe.qp_s[:n])
        total_runs.append(probe.pin_s[:n] + probe.qp_s[:n])
        unsolved += probe.unsolved
        # our own code (the controller's step in this run) over the pinocchio floor, each timed on
        # the same tick microseconds apart: the ratio the machine's drift over minutes leaves alone
        own = run["phase_s"][:n, overhead].sum(axis=1)
        same_ticks.append(float(np.median(own) / np.median(probe.pin_s[:n])))
        calls_runs.append(probe.calls_s[:n])
        glue.append(own - probe.calls_s[:n])
    out = _stats(total_runs)
    out["pinocchio"] = _stats(pin_runs)
    out["own_over_pinocchio_same_ticks"] = {"median": float(np.median(same_ticks)), "per_repeat": same_ticks}
    # our own code split: the pinocchio calls our tick makes (timed as it makes them), the rest
    out["own_pinocchio_calls"] = _stats(calls_runs)
    out["own_python_numpy"] = _stats(glue)
    out["qp_cold"] = _stats(qp_runs)
    out["qp_cold"]["unsolved"] = unsolved
    out["frames"] = len(probe.pinocchio.frame_ids)
    out["contact_model"] = model
    out["qp_size"] = _qp_size(bench.ctrl)
    return out


def _qp_size(ctrl) -> dict:
    """Variables, equalities (two soles in contact), inequality rows (box bounds not counted), the backend."""
    qp = ctrl.config.qp
    return {
        "n": int(ctrl.nx),
        "n_eq": int(ctrl.qp.problem[2].shape[0]),
        "n_in": int(ctrl.qp.n_in),
        "solver": qp.solver + (" (reduced QP)" if qp.eliminate_equalities else ""),  # qp.solver
    }


@contextmanager
def _affinity(cores: set[int] | None):
    if cores is None or not hasattr(os, "sched_setaffinity"):
        yield
        return
    before = os.sched_getaffinity(0)
    os.sched_setaffinity(0, cores)
    try:
        yield
    finally:
        os.sched_setaffinity(0, before)


def _ratio(a, b):
    return None if a is None or b is None else a / b


def run_bench(settings: BenchSettings, progress=print, all_cores: set[int] | None = None) -> dict:
    """Everything, one after another (the headline mode and the peers interleaved by repeat).
    `all_cores`: the affinity to give back for the measurements that run several processes (the
    DDS round trip), when the caller pinned this one."""
    by_model, peers, paired = measure_headline_and_peers(settings, progress)
    modes = {}
    for mode in MODES:
        if mode == HEADLINE_MODE:
            modes[mode] = by_model[HEADLINE_MODEL]
            continue
        progress(f"ours, {mode} mode ({HEADLINE_MODEL}): {settings.repeats} x {settings.steps} steps")
        modes[mode] = measure_mode(mode, settings)
    progress("floors, each contact model")
    floors = {model: measure_floors(settings, model) for model in CONTACT_MODELS}
    floor = floors[HEADLINE_MODEL]
    progress(f"worst tick: pathological episodes ({HEADLINE_MODE}, each contact model)")
    worst = {model: measure_worst_tick(HEADLINE_MODE, model, settings.steps) for model in CONTACT_MODELS}
    progress("in-process closed loop (lifting_feet)")
    inprocess = inprocess_rtf(settings.closed_loop_s, robot=settings.robot)
    with _affinity(all_cores):
        ros = ros_path(settings.nodes_s, settings.realtime_s, robot=settings.robot, progress=progress)
        nodes = ros["dds"]["lockstep"]
        progress("middleware round trip (two processes)")
        roundtrip = two_process_roundtrip(settings.roundtrip_samples)
        progress(f"goal flood ({settings.flood_goals} CoM goals, realtime)")
        flood = goal_flood(settings.flood_goals)

    per_model = {
        model: dict(by_model[model], mode=HEADLINE_MODE, contact_model=model, qp_size=floors[model]["qp_size"])
        for model in CONTACT_MODELS
    }
    ours = per_model[HEADLINE_MODEL]
    tsid, placo = peers["tsid"], peers["placo"]
    ratios = {}
    for model in (HEADLINE_MODEL, *(m for m in CONTACT_MODELS if m != HEADLINE_MODEL)):
        tag, s = ("ours" if model == HEADLINE_MODEL else f"ours_{model}"), per_model[model]
        ratios.update(
            {
                f"{tag}_over_tsid": _ratio(s["median_us"], tsid and tsid["median_us"]),
                f"{tag}_over_placo": _ratio(s["median_us"], placo and placo["median_us"]),
                f"{tag}_over_floor": _ratio(s["median_us"], floors[model]["median_us"]),
                # dynamics + assembly + torque over the pinocchio floor of the same quantities (target <= 1.5)
                f"{tag}_overhead_over_pinocchio": _ratio(
                    sum(s["breakdown"][p]["median_us"] for p in OVERHEAD_PHASES),
                    floors[model]["pinocchio"]["median_us"],
                ),
            }
        )
    return {
        "ours": ours,
        **{f"ours_{model}": s for model, s in per_model.items()},
        "modes": modes,
        "tsid": tsid,
        "placo": placo,
        "peers_reasons": peers.get("reasons", {}),
        "floor": floor,
        **{f"floor_{model}": f for model, f in floors.items() if model != HEADLINE_MODEL},
        "max_tick_us": worst[HEADLINE_MODEL]["max_tick_us"],  # the headline model's; both in worst_tick
        "worst_tick": worst,
        # ours' median over repeats / the other's
        "ratios": ratios,
        # the same on thread CPU time (leaves out preemption by the machine's other processes)
        "ratios_cpu": {
            "ours_over_tsid": _ratio(ours["cpu_median_us"], tsid and tsid.get("cpu_median_us")),
            "ours_over_placo": _ratio(ours["cpu_median_us"], placo and placo.get("cpu_median_us")),
        },
        # ours_r / peer_r, both timed in repeat r, seconds apart (None: peer not run)
        "ratios_paired": paired,
        "closed_loop": {
            "inprocess_rtf": inprocess["rtf"],
            "nodes_rtf": nodes["rtf"],
            "roundtrip_median_us": nodes.get("roundtrip_median_us"),
            "inprocess": inprocess,
            "nodes": nodes,
            # per backend: nodes_lockstep_rtf, realtime_skipped_ticks, realtime_stale_episodes, the
            # realtime round trip's p50/p99/max (rclpy: a reason instead where it does not import)
            "ros_path": ros,
            "middleware_roundtrip": roundtrip,
            "goal_flood": flood,
        },
        "settings": {"steps": settings.steps, "repeats": settings.repeats},
        "robot": robot_identity(settings.robot),
    }


MEASURED_SUFFIXES = ("_us", "_s", "_m", "rtf")  # times, durations, tracking errors, real-time factors


def figures(report, path="", measured=False) -> list[tuple[str, float | None]]:
    """Every measured figure of the report with its path: times, durations, tracking errors,
    real-time factors and ratios (counts and settings are not figures). None where not measured."""
    out = []
    if isinstance(report, dict):
        for k, v in report.items():
            m = measured or k.startswith("ratios") or k.endswith(MEASURED_SUFFIXES)
            out += figures(v, f"{path}.{k}" if path else k, m)
    elif isinstance(report, (list, tuple)):
        for i, v in enumerate(report):
            out += figures(v, f"{path}[{i}]", measured)
    elif measured and not isinstance(report, bool):
        out.append((path, report))
    return out


def _fmt(x, unit=""):
    if x is None:
        return "-"
    return f"{x:.1f}{unit}" if isinstance(x, float) and not math.isnan(x) else str(x)


def format_table(r: dict) -> str:
    rows = [("what", "median us", "p99 us", "repeat medians us", "notes")]

    def cpu_note(s):
        if "cpu_median_us" not in s:
            return ""
        return f"cpu median {s['cpu_median_us']:.1f} us" + (
            f" p99 {s['cpu_p99_us']:.1f} us, " if "cpu_p99_us" in s else ", "
        )

    def row(name, s, notes=""):
        spread = s.get("spread_us")
        rows.append(
            (
                name,
                _fmt(s["median_us"]),
                _fmt(s["p99_us"]),
                f"{spread[0]:.1f}..{spread[1]:.1f}" if spread else "-",
                notes,
            )
        )

    def ours_row(name, s):
        size = s.get("qp_size")
        row(
            name,
            s,
            cpu_note(s) + f"max {s['max_us']:.0f} us, com rms {s['com_rms_m'] * 1e3:.2f} mm, "
            f"hands rms {s['hands_rms_m'] * 1e3:.2f} mm"
            + (", FELL" if s["fell"] else "")
            + (f", {s['qp_failures']} QP failures" if s["qp_failures"] else "")
            + (f", QP n {size['n']} n_eq {size['n_eq']} n_in {size['n_in']}" if size else ""),
        )
        for phase, p in s["breakdown"].items():
            row(f"  {phase}", p)

    model = r["ours"]["contact_model"]
    for mode, s in r["modes"].items():
        ours_row(
            f"ours {mode}, {model}" + (" (headline)" if mode == r["ours"]["mode"] else ""),
            dict(s, qp_size=r["ours"]["qp_size"]) if mode == r["ours"]["mode"] else s,
        )
    others = [k for k in r if k.startswith("ours_") and r[k]["contact_model"] != model]
    for key in others:
        ours_row(f"ours {r[key]['mode']}, {r[key]['contact_model']}", r[key])
    for key in ("floor", *(k for k in r if k.startswith("floor_"))):
        f = r[key]
        row(f"floor, {f['contact_model']} (pinocchio + cold QP)", f)
        same = f["own_over_pinocchio_same_ticks"]
        row(
            f"  pinocchio ({f['frames']} frames)",
            f["pinocchio"],
            f"own code / pinocchio on the same ticks {same['median']:.2f} "
            f"(per repeat {' '.join(f'{x:.2f}' for x in same['per_repeat'])})",
        )
        row("  our tick's own pinocchio calls", f["own_pinocchio_calls"], "the same calls, same ticks")
        row("  our own code less those calls", f["own_python_numpy"], "Python and numpy")
        row(
            "  cold QP solve",
            f["qp_cold"],
            f"{f['qp_cold']['unsolved']} unsolved" if f["qp_cold"]["unsolved"] else "",
        )
    for peer in ("tsid", "placo"):
        p = r[peer]
        if p is None:
            rows.append((peer, "-", "-", "-", r["peers_reasons"].get(peer, "")))
        else:
            meds = [x["median_us"] for x in p["repeats"]]
            rows.append(
                (
                    f"{peer} {p['version']}",
                    _fmt(p["median_us"]),
                    _fmt(p["p99_us"]),
                    f"{min(meds):.1f}..{max(meds):.1f}",
                    cpu_note(p)
                    + f"com rms {p['com_rms_m'] * 1e3:.2f} mm, hands rms {p['hands_rms_m'] * 1e3:.2f} mm"
                    + (", FELL" if p["fell"] else ""),
                )
            )
    widths = [max(len(str(row_[i])) for row_ in rows) for i in range(5)]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(row_, widths)).rstrip() for row_ in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    robot = r.get("robot")
    if robot:
        lines.insert(0, f"robot {robot['name']} ({robot['joints']} joints, {robot['mass_kg']:g} kg, {robot['file']})")
    lines.append("")
    for key, label in (("ratios", "ratios (wall medians)"), ("ratios_cpu", "ratios (cpu medians)")):
        lines.append(f"{label}: " + ", ".join(f"{k} {_fmt(v) if v is None else f'{v:.2f}'}" for k, v in r[key].items()))
    lines.append("ratios (paired: ours_r / peer_r, both timed in repeat r):")
    for k, v in r["ratios_paired"].items():
        lines.append(
            f"  {k}: "
            + (
                "-"
                if v is None
                else f"median {v['median']:.2f} [{v['min']:.2f}..{v['max']:.2f}], "
                "per repeat " + " ".join(f"{x:.2f}" for x in v["per_repeat"])
            )
        )
    for model_, w in r["worst_tick"].items():
        lines.append(
            f"worst tick, {model_}: max {w['max_tick_us']:.0f} us (cpu {w['cpu_max_tick_us']:.0f} us); "
            + "; ".join(
                f"{name}: episode max {e['episode_max_us']:.0f} us, {e['qp_failures']} QP failures, "
                f"max QP iterations {e['max_qp_iterations']} ({e['max_qp_outer_iterations']} outer)"
                + (", FELL" if e["fell"] else "")
                for name, e in w.items()
                if isinstance(e, dict)
            )
        )
    cl = r["closed_loop"]
    ip = cl["inprocess"]
    lines.append(
        f"in-process closed loop ({ip['scenario']}, {ip['simulated_s']:.2f} s simulated): "
        f"RTF {ip['rtf']:.2f}" + ("" if ip["completed"] else " (NOT completed)")
    )
    nodes = cl["nodes"]
    if nodes["rtf"] is None:
        lines.append(f"three nodes over DDS: not measured ({nodes['reason']})")
    else:
        lines.append(
            f"three nodes over DDS (lockstep, {nodes['scenario']}, {nodes['simulated_s']:g} s simulated): "
            f"RTF {nodes['rtf']:.2f}, sim -> command round trip median {nodes['roundtrip_median_us']:.1f} us, "
            f"p99 {nodes['roundtrip_p99_us']:.1f} us" + (", FELL" if nodes["fell"] else "")
        )
    lines += ros_path_lines(cl["ros_path"])
    rt = cl["middleware_roundtrip"]
    lines.append(
        f"middleware round trip: median {rt['median_us']:.1f} us, p99 {rt['p99_us']:.1f} us "
        f"[{rt['source']}, {rt['backend']}]"
    )
    fl = cl["goal_flood"]
    if fl["goals_per_s"] is None:
        lines.append(f"goal flood: not measured ({fl['reason']})")
    else:
        lines.append(
            f"goal flood (realtime, {fl['goals']} CoM goals, none lost): {fl['goals_per_s']:.0f} goals/s; "
            f"200 Hz loop skipped {fl['during']['skipped_ticks']} ticks, max cycle "
            f"{fl['during']['max_cycle_ms']:.2f} ms (before: {fl['before']['skipped_ticks']}, "
            f"{fl['before']['max_cycle_ms']:.2f} ms)"
        )
    return "\n".join(lines)


def ros_path_lines(ros: dict) -> list[str]:
    """The nodes per backend: lockstep RTF; realtime skipped ticks, stale episodes, round trip."""
    lines = []
    for backend in ("dds", "rclpy"):
        b = ros.get(backend)
        if b is None:
            continue
        if "reason" in b:
            lines.append(f"the nodes on {backend}: not measured ({b['reason']})")
            continue
        lock, real = b["lockstep"], b["realtime"]
        lock_text = (
            f"lockstep RTF {lock['rtf']:.2f}"
            if lock["rtf"] is not None
            else f"lockstep not measured ({lock['reason']})"
        )
        if real["rtf"] is None:
            real_text = f"realtime not measured ({real['reason']})"
        else:
            real_text = (
                f"realtime ({real['simulated_s']:g} s): {real['skipped_ticks']} skipped ticks, "
                f"{real['stale_episodes']} stale-command episodes (first command at t = "
                f"{real.get('first_command_at')} s), {real['late_references']} late references, "
                f"round trip p50 / p99 / max {real['roundtrip_median_us'] / 1e3:.2f} / "
                f"{real['roundtrip_p99_us'] / 1e3:.2f} / {real['roundtrip_max_us'] / 1e3:.2f} ms"
                + (", FELL" if real["fell"] else "")
            )
        lines.append(f"the nodes on {backend} (lifting_feet): {lock_text}; {real_text}")
    if ros.get("rclpy_over_dds_lockstep_rtf"):
        lines.append(f"lockstep RTF rclpy / DDS (paired): {ros['rclpy_over_dds_lockstep_rtf']:.2f}")
    return lines
