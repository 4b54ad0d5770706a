"""Real-time factors of whole closed loops, and the sim -> command round trip.

- in-process: simulator + controller + task manager in one process, lockstep (ClosedLoop with the
  lifting_feet ScenarioHook), full disturbance model; RTF = simulated seconds / wall seconds.
- through the three nodes over DDS (sim_bridge, controller, task_manager as `hrpqp launch` starts
  them, lockstep, lifting_feet): the simulator's own account at exit, its real-time factor from the
  start of the run and the round trip from publishing a state to receiving the command stamped
  with it.
- round trip over DDS between two processes without a controller: the ROS layer's latency
  benchmark (ros/latency.py: a 35-joint JointState + Odometry out, the command stamped with that
  state back), the middleware's share of the nodes' round trip.
"""

from __future__ import annotations

import re
import subprocess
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


# sim_bridge's summary line at exit (sim_bridge/bridge_node.py SimBridge.summary)
_RTF = re.compile(r"real-time factor ([0-9.]+)")
_ROUND_TRIP = re.compile(r"round trip state -> command median ([0-9.]+) ms p99 ([0-9.]+) ms")
_FELL = re.compile(r"fell (True|False)")


def nodes_lockstep(duration: float, timeout_s: float | None = None, robot: str | None = None) -> dict:
    """The three nodes on lifting_feet in lockstep for `duration` simulated seconds.

    {"rtf", "roundtrip_median_us", "roundtrip_p99_us", "fell", ...}, or {"rtf": None, "reason"}
    when the run or its account failed."""
    from hrp_qp_control.ros.launch_support import child_env, node_commands, stop_process

    commands = node_commands(
        scenario=SCENARIO,
        integral_mode="passivity",
        extra={"sim_bridge": ["-p", f"max_sim_time:={float(duration)}"]},
        robot=robot,
    )
    env = child_env()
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
    summary = next((line for line in reversed(logs.get("sim_bridge", [])) if "real-time factor" in line), None)
    if sim_code is None or summary is None:
        why = (
            f"no result within {timeout_s:.0f} s"
            if sim_code is None
            else f"sim_bridge exited {sim_code} without its summary"
        )
        return {"rtf": None, "reason": why, "exit_codes": codes, "log_tail": logs.get("sim_bridge", [])[-5:]}
    rtf, trip, fell = _RTF.search(summary), _ROUND_TRIP.search(summary), _FELL.search(summary)
    if rtf is None or trip is None:
        return {"rtf": None, "reason": f"unreadable sim_bridge summary: {summary}", "exit_codes": codes}
    return {
        "source": "the three nodes over DDS, lockstep (sim_bridge's account)",
        "scenario": SCENARIO,
        "simulated_s": float(duration),
        "rtf": float(rtf.group(1)),
        "roundtrip_median_us": float(trip.group(1)) * 1e3,
        "roundtrip_p99_us": float(trip.group(2)) * 1e3,
        "fell": fell is not None and fell.group(1) == "True",
        "exit_codes": codes,
    }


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
