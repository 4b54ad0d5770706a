"""Real-time factors of whole closed loops, and the sim -> command round trip.

- in-process: simulator + controller + task manager in one process, lockstep (ClosedLoop with the
  lifting_feet ScenarioHook), full disturbance model; RTF = simulated seconds / wall seconds.
- through the three nodes (sim_bridge, controller, task_manager as `hrpqp launch` starts them,
  lifting_feet) on each backend: lockstep, the simulator's account at exit (its real-time factor
  from the start of the run, the round trip from publishing a state to receiving the command
  stamped with it); realtime, also its stale-command episodes and the controller's skipped ticks.
- round trip over DDS between two processes without a controller: the ROS layer's latency
  benchmark (ros/latency.py: a 35-joint JointState + Odometry out, the command stamped with that
  state back), the middleware's share of the nodes' round trip.
"""

from __future__ import annotations

import re
import subprocess
import sys
import threading
import time

from ..closed_loop import ClosedLoop
from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.controller.config import ControllerConfig
from hrp_qp_control.robot.model import build_controller_model
from hrp_qp_control.robot.description import RobotDescription
from ..scenario_runner import ScenarioHook

SCENARIO = "lifting_feet"


def inprocess_rtf(
    duration: float | None = None,
    config: str = "controller.yaml",
    mass_error: float = 0.10,
    seed: int = 0,
    robot: str | None = None,
) -> dict:
    """The lifting_feet scenario in passivity mode; `duration` None runs the whole scenario."""
    from dataclasses import replace

    from sim_bridge.params import load_sim_params
    from sim_bridge.simulator import Simulator

    cfg = ControllerConfig.load(config)
    cfg.integral.mode = "passivity"
    robot = robot or cfg.robot
    desc = RobotDescription.load(robot)
    ctrl = WholeBodyController(desc, cfg, build_controller_model(desc, mass_error, seed))
    loop = ClosedLoop(Simulator(desc, replace(load_sim_params(), robot=robot)), ctrl)
    hook = ScenarioHook(loop, SCENARIO)
    run_for = hook.duration if duration is None else duration
    t0 = time.perf_counter()
    summary = loop.run(run_for, hook=hook)
    wall = time.perf_counter() - t0
    whole = duration is None
    if whole:
        summary = hook.finish(summary)
    return {
        "scenario": SCENARIO,
        "simulated_s": summary["duration_s"],
        "wall_s": wall,
        "rtf": summary["duration_s"] / wall,
        "fell": summary["fell"],
        "qp_failures": summary["qp_failures"],
        # the scenario's own verdict needs the whole scenario; a shorter run reports the loop's
        "completed": summary["completed"],
        "whole_scenario": whole,
        "step_median_us": summary["cycle_ms_median"] * 1e3,
    }


# sim_bridge's and the controller's summary lines at exit (SimBridge.summary, ControllerNode.summary)
_RTF = re.compile(r"real-time factor ([0-9.]+)")
_ROUND_TRIP = re.compile(r"round trip state -> command median ([0-9.]+) ms p99 ([0-9.]+) ms max ([0-9.]+) ms")
_FELL = re.compile(r"fell (True|False)")
_STALE = re.compile(r"stale episodes (\d+)")  # a command stream gone stale (not the wait for the first)
_FIRST = re.compile(r"first command at t = ([0-9.]+) s")
_SKIPPED = re.compile(r"skipped ticks (\d+)")
_LATE = re.compile(r"late references (\d+)")
BACKENDS = ("dds", "rclpy")


def rclpy_missing(python: str = sys.executable) -> str | None:
    """Why the nodes cannot run on rclpy here (None: `import rclpy` works in a node's interpreter)."""
    probe = subprocess.run([python, "-c", "import rclpy"], capture_output=True, text=True)
    return None if probe.returncode == 0 else (probe.stderr.strip().splitlines() or ["import rclpy failed"])[-1]


def nodes_run(
    duration: float,
    backend: str | None = None,
    realtime: bool = False,
    timeout_s: float | None = None,
    robot: str | None = None,
) -> dict:
    """The three nodes on lifting_feet for `duration` simulated seconds, lockstep or realtime, on
    `backend` (HRP_ROS_BACKEND; None: the default choice).

    {"rtf", "roundtrip_median_us", "roundtrip_p99_us", "roundtrip_max_us", "stale_episodes",
    "skipped_ticks", "fell", ...}, or {"rtf": None, "reason"} when the run or its account failed."""
    from hrp_qp_control.ros.launch_support import child_env, node_commands, stop_process

    commands = node_commands(
        scenario=SCENARIO,
        integral_mode="passivity",
        realtime=realtime,
        extra={"sim_bridge": ["-p", f"max_sim_time:={float(duration)}"]},
        robot=robot,
    )
    env = child_env(HRP_ROS_BACKEND=backend) if backend else child_env()
    timeout_s = timeout_s if timeout_s is not None else 120.0 + 20.0 * duration
    procs: dict[str, subprocess.Popen] = {}
    logs: dict[str, list[str]] = {}  # node -> its output lines
    pumps: list[threading.Thread] = []
    try:
        for name, argv in commands.items():
            procs[name] = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            logs[name] = []
            pump = threading.Thread(
                target=lambda p=procs[name], sink=logs[name]: sink.extend(line.rstrip("\n") for line in p.stdout),
                daemon=True,
            )
            pump.start()
            pumps.append(pump)
        try:
            sim_code = procs["sim_bridge"].wait(timeout=timeout_s)  # exits by itself at max_sim_time
        except subprocess.TimeoutExpired:
            sim_code = None
    finally:
        codes = {name: stop_process(p) for name, p in reversed(list(procs.items()))}
        for pump in pumps:
            pump.join(timeout=5.0)
    summary = _last(logs.get("sim_bridge", []), "real-time factor")
    controller = _last(logs.get("controller", []), "stopped after") or ""
    if sim_code is None or summary is None:
        why = (
            f"no result within {timeout_s:.0f} s"
            if sim_code is None
            else f"sim_bridge exited {sim_code} without its summary"
        )
        return {"rtf": None, "reason": why, "exit_codes": codes, "log_tail": logs.get("sim_bridge", [])[-5:]}
    rtf, trip, fell, stale = (r.search(summary) for r in (_RTF, _ROUND_TRIP, _FELL, _STALE))
    skipped, late = _SKIPPED.search(controller), _LATE.search(controller)
    if rtf is None or trip is None or stale is None or skipped is None or late is None:
        return {"rtf": None, "reason": f"unreadable summaries: {summary} / {controller}", "exit_codes": codes}
    mode = "realtime" if realtime else "lockstep"
    return {
        "source": f"the three nodes, {mode} (sim_bridge's and the controller's accounts at exit)",
        "backend": backend or "default",
        "mode": mode,
        "scenario": SCENARIO,
        "simulated_s": float(duration),
        "rtf": float(rtf.group(1)),
        "roundtrip_median_us": float(trip.group(1)) * 1e3,
        "roundtrip_p99_us": float(trip.group(2)) * 1e3,
        "roundtrip_max_us": float(trip.group(3)) * 1e3,
        "stale_episodes": int(stale.group(1)),
        # the sim time (s) of the first command: an instant, not a duration (hence not `_s`)
        "first_command_at": float(first.group(1)) if (first := _FIRST.search(summary)) else None,
        "skipped_ticks": int(skipped.group(1)),
        "late_references": int(late.group(1)),
        "fell": fell is not None and fell.group(1) == "True",
        "exit_codes": codes,
    }


def _last(lines: list[str], marker: str) -> str | None:
    return next((line for line in reversed(lines) if marker in line), None)


def ros_path(lockstep_s: float, realtime_s: float, robot: str | None = None, progress=print) -> dict:
    """Per backend (rclpy only where it imports): the nodes' lockstep RTF and, in realtime, the
    controller's skipped ticks, the simulator's stale-command episodes and the round trip.

    The backends alternate (lockstep: DDS then rclpy; realtime: rclpy then DDS), each run seconds
    from its pair, so the machine's drift over minutes falls on both alike."""
    missing = rclpy_missing()
    backends = [b for b in BACKENDS if b != "rclpy" or missing is None]
    runs: dict[str, dict] = {b: {} for b in backends}
    for mode, seconds, order in (("lockstep", lockstep_s, backends), ("realtime", realtime_s, backends[::-1])):
        for backend in order:
            progress(f"the three nodes on {backend} ({SCENARIO}, {seconds:g} s simulated, {mode})")
            runs[backend][mode] = nodes_run(seconds, backend, realtime=mode == "realtime", robot=robot)
    out: dict[str, dict] = {}
    for backend, r in runs.items():
        lock, real = r["lockstep"], r["realtime"]
        measured = real["rtf"] is not None
        out[backend] = {
            "nodes_lockstep_rtf": lock["rtf"],
            "realtime_skipped_ticks": real.get("skipped_ticks"),
            "realtime_stale_episodes": real.get("stale_episodes"),
            "realtime_first_command_at": real.get("first_command_at"),
            "realtime_late_references": real.get("late_references"),
            **{f"realtime_roundtrip_{q}_us": real[f"roundtrip_{k}_us"] if measured else None for q, k in _QUANTILES},
            "lockstep": lock,
            "realtime": real,
        }
    if missing is not None:
        out["rclpy"] = {"reason": f"rclpy does not import: {missing}"}
    elif out["dds"]["nodes_lockstep_rtf"] and out["rclpy"]["nodes_lockstep_rtf"]:
        out["rclpy_over_dds_lockstep_rtf"] = out["rclpy"]["nodes_lockstep_rtf"] / out["dds"]["nodes_lockstep_rtf"]
    return out


_QUANTILES = (("p50", "median"), ("p99", "p99"), ("max", "max"))


def two_process_roundtrip(samples: int) -> dict:
    """State published -> command received, through an echo process (no controller in it)."""
    from hrp_qp_control.ros.latency import measure

    result = measure(samples)
    rt = result["round_trip"]
    return {
        "source": "ros/latency.py two-process echo (middleware only, no controller)",
        "backend": result["backend"],
        "median_us": rt["median_us"],
        "p99_us": rt["p99_us"],
        "samples": rt["n"],
        "lost": result["lost"],
    }
