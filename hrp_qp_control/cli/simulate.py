"""`hrpqp simulate SCENARIO`: simulator core and controller core in one process, lockstep, headless.

Full disturbance model of the paper by default: simulated torque scale 0.9 and Table I friction,
controller model with +-10% link masses (seed 0).
"""

from __future__ import annotations

import sys

from .json_output import write_json
from .robot_option import add_robot_argument


def _task_manager_scenario(name):
    def make(loop, args):
        from hrp_qp_control.experiments.scenario_runner import ScenarioHook

        return ScenarioHook(loop, name, args.gains)

    return make


# Scenario name -> callable(loop, args) returning a per-tick hook (or None). A hook with `duration`
# sets the default run length; one with `finish(summary)` adds its results to the summary.
SCENARIOS = {
    "stand": lambda loop, args: None,
    "bowing": _task_manager_scenario("bowing"),
    "lifting_feet": _task_manager_scenario("lifting_feet"),
}


EPILOG = "The controller's model has the paper's +-10 % link-mass errors by default (--mass-error 0: exact)."


def add_arguments(parser):
    parser.add_argument("scenario", choices=sorted(SCENARIOS), help="what the robot does")
    parser.add_argument(
        "--mode",
        choices=["none", "decoupled", "passivity"],
        default="passivity",
        help="integral-gain mode (default passivity)",
    )
    parser.add_argument(
        "--duration", type=float, default=None, help="simulated seconds (default: the scenario's length, 10 for stand)"
    )
    parser.add_argument(
        "--gains",
        choices=["a", "b"],
        default=None,
        help="bowing: the paper's chest gain set, a (kp 50, kv 15) or b (kp 100, kv 20)",
    )
    parser.add_argument(
        "--setup",
        choices=_setup_names(),
        default=None,
        help="a named simulation set-up (contact model, physics step, velocity, state source: "
        "docs/reproducing.md); default sim_bridge.yaml's with the simulator's velocity",
    )
    parser.add_argument(
        "--state-source",
        choices=["ground_truth", "estimated"],
        default=None,
        help="the floating base the controller reads: the simulator's, or estimated from its IMU and the legs "
        "(default: the set-up's, else the config's state_source; docs/estimation.md)",
    )
    parser.add_argument("--json", metavar="FILE", help="write the summary there ('-' for stdout)")
    add_robot_argument(parser)
    parser.add_argument("--config", default="controller.yaml", help="controller params file")
    parser.add_argument("--mass-error", type=float, default=0.10, help="controller link-mass error (default 0.10)")
    parser.add_argument("--seed", type=int, default=0, help="mass-error seed (default 0)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def _setup_names() -> list[str]:
    from hrp_qp_control.experiments.setups import SETUPS

    return list(SETUPS)


def progress_bar(stream=sys.stderr, width=40):
    last = [-1]

    def show(done, total):
        pct = int(100 * done / total)
        if pct == last[0] and done != total:
            return
        last[0] = pct
        fill = width * done // total
        stream.write(f"\r[{'#' * fill}{'.' * (width - fill)}] {pct:3d}%")
        if done == total:
            stream.write("\n")
        stream.flush()

    return show


def run(args) -> int:
    from dataclasses import replace

    from sim_bridge.params import load_sim_params
    from sim_bridge.simulator import Simulator

    from hrp_qp_control.experiments.closed_loop import ClosedLoop, failed_ticks_note
    from hrp_qp_control.experiments.setups import SETUPS
    from hrp_qp_control.controller.controller import WholeBodyController
    from hrp_qp_control.controller.config import ControllerConfig
    from hrp_qp_control.robot.model import build_controller_model
    from hrp_qp_control.robot.description import ConfigError, RobotDescription

    try:
        cfg = ControllerConfig.load(args.config)
        cfg.integral.mode = args.mode
        setup = SETUPS[args.setup] if args.setup else None
        if setup is not None:
            cfg.state_source = setup.state_source
        if args.state_source is not None:
            cfg.state_source = args.state_source
        robot = args.robot or cfg.robot
        desc = RobotDescription.load(robot)
        ctrl = WholeBodyController(desc, cfg, build_controller_model(desc, args.mass_error, args.seed))
        params = load_sim_params() if setup is None else setup.sim_params(load_sim_params())
        sim = Simulator(desc, replace(params, robot=robot))
    except ConfigError as e:
        print(f"hrpqp simulate: {e}", file=sys.stderr)
        return 2
    loop = ClosedLoop(sim, ctrl, velocity=setup.velocity if setup is not None else "measured")
    try:
        hook = SCENARIOS[args.scenario](loop, args)
    except ConfigError as e:
        print(f"hrpqp simulate: {e}", file=sys.stderr)
        return 2
    for task, why in ctrl.skipped_tasks.items():
        print(f"hrpqp simulate: note: task {task} left out ({why})", file=sys.stderr)
    if ctrl.contact_note:
        print(f"hrpqp simulate: note: robot {desc.name}: {ctrl.contact_note}", file=sys.stderr)
    duration = args.duration if args.duration is not None else getattr(hook, "duration", 10.0)
    bar = None if args.no_progress else progress_bar()
    summary = loop.run(duration, hook=hook, progress=bar)
    if hasattr(hook, "finish"):
        summary = hook.finish(summary)
    if bar is not None and not summary["completed"]:
        sys.stderr.write("\n")
    summary["scenario"] = args.scenario
    summary["setup"] = args.setup
    summary["robot"] = desc.identity()
    write_json(summary, args.json)
    failed = failed_ticks_note(summary)
    if "estimation_error" in summary:
        err = summary["estimation_error"]
        tilt, height, vel = err["tilt_rad"], err["height_m"], err["linear_velocity_m_s"]
        print(
            f"estimated base: tilt RMS {tilt['rms'] * 1e3:.2f} mrad (max {tilt['max'] * 1e3:.2f}), "
            f"height RMS {height['rms'] * 1e3:.2f} mm (max {height['max'] * 1e3:.2f}), linear velocity "
            f"RMS {vel['rms'] * 1e3:.1f} mm/s (max {vel['max'] * 1e3:.1f})",
            file=sys.stderr,
        )
    print(
        f"{args.scenario} [{args.mode}, {desc.name}]: {'FELL' if summary['fell'] else 'stood'} "
        f"{summary['duration_s']:.2f} s, {failed + ', ' if failed else ''}"
        f"torque-limit violations {summary['torque_limit_violations']}, "
        f"QP failures {summary['qp_failures']}, step median {summary['cycle_ms_median']:.3f} ms "
        f"p99 {summary['cycle_ms_p99']:.3f} ms",
        file=sys.stderr,
    )
    if summary.get("every_qp_failed"):
        status = summary["qp_status_last"]
        keys = "qp.max_iter" if "max_iter" in status else "its constraints.* and contacts.* keys"
        print(
            f"hrpqp simulate: every QP failed ({summary['qp_failures']} of {summary['ticks']} ticks, last status "
            f"'{status}'): controller config {cfg.source}, check {keys} (robot {desc.name}, {desc.source})",
            file=sys.stderr,
        )
        return 2
    return 0 if summary["completed"] else 1
