"""The runs of the paper's comparison and of the robustness sweep, and where they execute.

A run is a `RunSpec` (scenario, integral mode, gain set, mass-error seed, torque scale): the
simulator and the controller in one process, lockstep, through the task manager's scenario,
exactly as `hrpqp simulate` builds them. `execute(spec)` returns a `RunResult` (picklable): the
summary of `hrpqp simulate --json` plus the series the figures plot, and optionally an MCAP of
the topics the nodes would publish.

Executors map a function over run specs and return the results in order: `LocalExecutor`
(local processes) or `DaskExecutor` (a dask.distributed scheduler address, the optional
`cluster` extra). Either way every run executes in a fresh interpreter (`isolated`) with a fixed
environment (RUN_ENV), so that its result does not depend on what a worker ran before, nor on
the string-hash seed. With the aligned heap of hrp_qp_control/runtime/determinism.py the same spec gives
bit-identical results in every process; the sweep still records its metrics to SWEEP_DIGITS
significant digits, so that its file reads well and compares across machines.
"""

from __future__ import annotations

import math
import os
import pickle
import subprocess
import sys
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, as_completed, wait
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path

import numpy as np

from hrp_qp_control.runtime.determinism import ALIGNED_HEAP_ENV

MODES = ("none", "decoupled", "passivity")
GAIN_SETS = ("a", "b")
TORQUE_SCALE = 0.9  # the paper's unknown torque scale
MASS_ERROR = 0.10  # +-10 % link masses in the controller's model
SEED = 0  # the mass-error seed of the paper's comparison
FIGURE_TASKS = ("com", "chest", "right_hand", "left_foot", "base")
# A run's process environment: one BLAS thread (the cores go to parallel runs, not to 41x41
# products), a fixed string-hash seed (it changes the allocation order), the aligned heap
# (determinism.py: without it the allocation history reaches proxsuite's rounding) and
# otherwise glibc's default malloc tuning (a Dask nanny changes it for its workers).
RUN_ENV = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "PYTHONHASHSEED": "0",
    **ALIGNED_HEAP_ENV,
}
RUN_ENV_UNSET = ("MALLOC_TRIM_THRESHOLD_",)


@dataclass(frozen=True)
class RunSpec:
    scenario: str
    mode: str
    gains: str | None = None  # bowing's chest gain set
    seed: int = SEED
    torque_scale: float = TORQUE_SCALE
    mass_error: float = MASS_ERROR
    duration: float | None = None  # simulated seconds; None: the scenario's length
    robot: str | None = None  # a packaged robot or a robot file; None: controller.yaml's
    setup: str = "current"  # hrp_qp_control/experiments/setups.py SETUPS
    integral_lambda: float | None = None  # the mode's lambda; None: controller.yaml's
    aware: bool | None = None  # the QP sees L s (integral.<mode>.aware); None: controller.yaml's
    anti_windup: str | None = None  # integral.anti_windup; None: controller.yaml's

    @property
    def name(self) -> str:
        parts = [self.scenario] + ([self.gains] if self.gains else []) + [self.mode]
        if self.aware is not None:
            parts.append("aware" if self.aware else "unaware")
        if self.setup != "current":
            parts.append(self.setup)
        if self.integral_lambda is not None:
            parts.append(f"lambda{self.integral_lambda:g}")
        if self.anti_windup is not None:
            parts.append(f"windup-{self.anti_windup}")
        if self.seed != SEED or self.torque_scale != TORQUE_SCALE:
            parts += [f"seed{self.seed}", f"ts{self.torque_scale:g}"]
        return "_".join(parts)


def paper_runs(
    quick: bool = False,
    duration: float | None = None,
    robot: str | None = None,
    setup: str = "current",
    anti_windup: str | None = None,
) -> list[RunSpec]:
    """Section IV: bowing x gain sets a, b x three controllers, then lifting_feet x three
    controllers; `quick`: lifting_feet only. `duration` caps every run's simulated seconds."""
    spec = partial(RunSpec, duration=duration, robot=robot, setup=setup, anti_windup=anti_windup)
    bowing = [] if quick else [spec("bowing", m, g) for g in GAIN_SETS for m in MODES]
    return bowing + [spec("lifting_feet", m) for m in MODES]


@dataclass
class RunResult:
    spec: RunSpec
    summary: dict
    wall_s: float
    trace: dict = field(default_factory=dict)  # figure series, see `_trace`
    mcap: str | None = None
    mcap_counts: dict | None = None


class Progress:
    """Sim time and real-time factor of one run on stderr: a bar redrawn in place, or (with
    parallel workers sharing the stream) one line per `lines`-th of the run."""

    def __init__(self, name: str, period: float, inline: bool, stream=None, lines: int = 10):
        self.name, self.period, self.inline, self.lines = name, period, inline, lines
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()

    def __call__(self, done: int, total: int) -> None:
        step = max(1, total // (100 if self.inline else self.lines))
        if done % step and done != total:
            return
        sim = done * self.period
        wall = time.perf_counter() - self.t0
        rtf = sim / wall if wall > 0 else float("nan")
        text = f"{self.name:<28} t {sim:6.2f}/{total * self.period:.2f} s  RTF {rtf:4.2f}"
        if self.inline:
            width = 30
            fill = width * done // total
            self.stream.write(f"\r{text} [{'#' * fill}{'.' * (width - fill)}]")
            if done == total:
                self.stream.write("\n")
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def end(self, summary: dict) -> None:
        """Close the bar of a run that stopped early (a fall); one line when too many of its ticks
        failed (closed_loop.failed_ticks_note)."""
        from ..closed_loop import failed_ticks_note

        if self.inline and not summary["loop_completed"]:
            self.stream.write("\n")
        failed = failed_ticks_note(summary)
        if failed:
            self.stream.write(f"{self.name}: {failed}\n")
        self.stream.flush()


class _Recorder:
    """Closed-loop hook: the scenario's hook, then what the nodes would publish about it: every
    task's reference (sampled each tick, NaN while inactive; and each new reference object as
    the task manager would send it), the applied joint torques, the task manager's status."""

    def __init__(self, scenario_hook, ctrl, ticks: int):
        self.scenario = scenario_hook
        self.ticks = ticks
        self.k = 0
        self.tau_measured = np.zeros((ticks, ctrl.nj))
        self.ref_pos: dict[str, np.ndarray] = {}  # task -> (n, dim), allocated at its first sample
        self.ref_rot: dict[str, np.ndarray] = {}  # task -> (n, 3, 3), frame tasks only
        self.reference_changes: list[tuple[int, str, object]] = []
        self.statuses: list[tuple[int, dict]] = []
        self._refs: dict[str, object] = {}
        self._status = None

    def __call__(self, t, state, ctrl) -> None:
        self.scenario(t, state, ctrl)
        k = self.k
        self.tau_measured[k] = state.tau_measured
        status = self.scenario.manager.status()
        if status != self._status:
            self._status = status
            self.statuses.append(
                (
                    k,
                    {
                        "phase": status.phase,
                        "scenario": status.scenario or "",
                        "active_contacts": ",".join(status.active_contacts),
                        "pending_releases": ",".join(status.pending_releases),
                        "rejections": str(status.rejections),
                        "last_rejection": status.last_rejection or "",
                    },
                )
            )
        for name, task in ctrl.tasks.items():
            if task.reference is not None and task.reference is not self._refs.get(name):
                self._refs[name] = task.reference
                self.reference_changes.append((k, name, task.reference))
            if not task.active or task.reference is None:
                continue
            s = task.reference.sample(t)
            if s.pos is not None:
                if name not in self.ref_pos:
                    self.ref_pos[name] = np.full((self.ticks, len(s.pos)), np.nan)
                self.ref_pos[name][k] = s.pos
            if s.rot is not None:
                if name not in self.ref_rot:
                    self.ref_rot[name] = np.full((self.ticks, 3, 3), np.nan)
                self.ref_rot[name][k] = s.rot
        self.k += 1

    def trim(self, n: int) -> None:
        self.tau_measured = self.tau_measured[:n]
        self.ref_pos = {k: v[:n] for k, v in self.ref_pos.items()}
        self.ref_rot = {k: v[:n] for k, v in self.ref_rot.items()}

    def desired_pos(self, task: str, dim: int = 3) -> np.ndarray:
        return self.ref_pos[task].copy() if task in self.ref_pos else np.full((self.k, dim), np.nan)

    def desired_rot(self, task: str) -> np.ndarray:
        return self.ref_rot[task] if task in self.ref_rot else np.full((self.k, 3, 3), np.nan)


def _quaternions(R: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations, NaN rows kept -> (n, 4) quaternions [x, y, z, w]."""
    from hrp_qp_control.robot.state import rotation_to_quaternion

    out = np.full((len(R), 4), np.nan)
    for i, r in enumerate(R):
        if np.all(np.isfinite(r)):
            out[i] = rotation_to_quaternion(r)
    return out


def _trace(loop, recorder, desc) -> dict:
    """The series the figures plot: desired (the controller's references) and actual (the
    robot's true values, replayed through the exact model) task values, per tick."""
    from ..metrics import pitch_deg, replay
    from hrp_qp_control.tasking.task_manager import ConfigurationMeasure

    log = loop.log
    have = [t for t in FIGURE_TASKS if t == "com" or t in desc.frames]
    actual = replay(ConfigurationMeasure(desc), log.q, have)
    missing = (np.full((log.n, 3), np.nan), np.full((log.n, 3, 3), np.nan))  # a frame the robot lacks
    actual.update({t: missing for t in FIGURE_TASKS if t not in have})
    left = list(log.sole_names).index("left") if "left" in log.sole_names else 0

    def pitch(R):
        return np.array([pitch_deg(r) if np.all(np.isfinite(r)) else np.nan for r in R])

    out = {
        "t": log.t.copy(),
        "q": log.q.copy(),  # the true configurations, for the renders of Figs. 4-5
        "chest_pitch_desired_deg": pitch(recorder.desired_rot("chest")),
        "chest_pitch_deg": pitch(actual["chest"][1]),
        "com_desired": recorder.desired_pos("com"),
        "com": actual["com"][0],
        "base_height_desired": recorder.desired_pos("base")[:, 2],
        "base_height": log.q[:, 2].copy(),
        "right_hand_desired": recorder.desired_pos("right_hand"),
        "right_hand": actual["right_hand"][0],
        "left_foot_desired": recorder.desired_pos("left_foot"),
        "left_foot": actual["left_foot"][0],
        "left_normal_force_expected": log.wrench_expected[:, left, 2].copy(),
        "left_normal_force_measured": log.wrench_measured[:, left, 2].copy(),
    }
    return out


def _finite_or_none(value):
    """JSON-safe metrics: NaN and inf (a metric with nothing to measure) become null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite_or_none(v) for v in value]
    return value


def execute(spec: RunSpec, out_dir: str | None = None, record: bool = True, progress: str = "lines") -> RunResult:
    """One run. record: keep the figure series and, with out_dir, write `<out_dir>/<name>.mcap`.
    progress: 'bar' (redrawn in place), 'lines' (one line per tenth of the run) or 'off'."""
    from sim_bridge.params import load_sim_params
    from sim_bridge.simulator import Simulator

    from ..closed_loop import ClosedLoop
    from hrp_qp_control.controller.controller import WholeBodyController
    from hrp_qp_control.controller.config import ControllerConfig
    from hrp_qp_control.robot.model import build_controller_model
    from hrp_qp_control.robot.description import RobotDescription
    from ..scenario_runner import ScenarioHook
    from ..setups import SETUPS

    wall0 = time.perf_counter()
    setup = SETUPS[spec.setup]
    cfg = ControllerConfig.load("controller.yaml")
    cfg.integral.mode = spec.mode
    if spec.integral_lambda is not None and spec.mode != "none":
        setattr(cfg.integral, f"lambda_{spec.mode}", float(spec.integral_lambda))
    if spec.aware is not None and spec.mode != "none":
        setattr(cfg.integral, f"aware_{spec.mode}", bool(spec.aware))
    if spec.anti_windup is not None:
        cfg.integral.anti_windup = spec.anti_windup
    robot = spec.robot or cfg.robot
    desc = RobotDescription.load(robot)
    ctrl = WholeBodyController(desc, cfg, build_controller_model(desc, spec.mass_error, spec.seed))
    params = setup.sim_params(load_sim_params())  # the packaged sim_bridge.yaml, as the nodes read it
    sim = Simulator(
        desc, replace(params, robot=robot, actuator=replace(params.actuator, torque_scale=spec.torque_scale))
    )
    loop = ClosedLoop(sim, ctrl, velocity=setup.velocity, state_source=setup.state_source)
    scenario = ScenarioHook(loop, spec.scenario, spec.gains)
    duration = spec.duration if spec.duration is not None else scenario.duration
    ticks = int(round(duration / ctrl.period))
    hook = _Recorder(scenario, ctrl, ticks) if record else scenario
    bar = None if progress == "off" else Progress(spec.name, ctrl.period, inline=progress == "bar")
    summary = loop.run(duration, hook=hook, progress=bar)
    summary = scenario.finish(summary)
    if bar is not None:
        bar.end(summary)
    summary.update(
        scenario=spec.scenario,
        name=spec.name,
        seed=spec.seed,
        torque_scale=spec.torque_scale,
        mass_error=spec.mass_error,
        robot=desc.identity(),
        setup=spec.setup,
        integral_lambda=None if spec.mode == "none" else getattr(cfg.integral, f"lambda_{spec.mode}"),
        aware=ctrl.integral.aware,
        anti_windup=cfg.integral.anti_windup,
    )
    result = RunResult(spec, _finite_or_none(summary), 0.0)
    if record:
        assert isinstance(hook, _Recorder) and loop.log is not None  # the recorder, after its run
        hook.trim(loop.log.n)
        result.trace = _trace(loop, hook, desc)
        result.trace["phases"] = summary["phases"]  # Fig. 9 shades the CoM transfer onto the left foot
        if out_dir is not None:
            from hrp_qp_control.ros.mcap_log import write_closed_loop

            path = Path(out_dir) / f"{spec.name}.mcap"
            desired = {
                name: (pos, _quaternions(hook.ref_rot[name]) if name in hook.ref_rot else None)
                for name, pos in hook.ref_pos.items()
            }
            result.mcap_counts = write_closed_loop(
                path,
                loop.log,
                joint_names=desc.joint_names,
                sole_frames={s: desc.soles[s].center_site for s in loop.log.sole_names},
                tau_measured=hook.tau_measured,
                mode=spec.mode,
                period=ctrl.period,
                reference_changes=hook.reference_changes,
                statuses=hook.statuses,
                desired=desired,
                robot=desc,
            )
            result.mcap = str(path)
    result.wall_s = time.perf_counter() - wall0
    return result


def isolated(fn, *args, **kwargs):
    """fn(*args, **kwargs) in a fresh interpreter with RUN_ENV (fn and its arguments and result
    picklable; the child's stderr is the caller's, its stdout goes there too)."""
    env = {k: v for k, v in os.environ.items() if k not in RUN_ENV_UNSET}
    env.update(RUN_ENV)
    code = "from hrp_qp_control.experiments.report.runs import _child_main; _child_main()"
    proc = subprocess.run(
        [sys.executable, "-c", code],
        input=pickle.dumps((fn, args, kwargs)),
        stdout=subprocess.PIPE,
        env=env,
        check=False,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"run {args!r} failed in its process (exit status {proc.returncode}, see stderr)")
    return pickle.loads(proc.stdout)


def _child_main() -> None:
    result_stream = sys.stdout.buffer
    sys.stdout = sys.stderr  # the pickled result owns stdout
    fn, args, kwargs = pickle.load(sys.stdin.buffer)
    pickle.dump(fn(*args, **kwargs), result_stream)
    result_stream.flush()


class LocalExecutor:
    """`jobs` runs at a time on this machine, each in its own process. `map` runs a list; `pool`
    lets a caller choose each next run from the results so far (`margin --refine`)."""

    def __init__(self, jobs: int | None = None):
        self.jobs = max(1, jobs if jobs is not None else min(2, os.cpu_count() or 1))

    @contextmanager
    def pool(self):
        with ThreadPoolExecutor(max_workers=self.jobs) as threads:  # threads only wait on processes
            yield _Pool(lambda fn, item: threads.submit(isolated, fn, item), self.jobs, _wait_first)

    def map(self, fn, items, on_result=None) -> list:
        items = list(items)
        out = [None] * len(items)
        with ThreadPoolExecutor(max_workers=self.jobs) as pool:  # threads only wait on processes
            futures = {pool.submit(isolated, fn, item): i for i, item in enumerate(items)}
            for f in as_completed(futures):
                out[futures[f]] = f.result()
                if on_result:
                    on_result(out[futures[f]])
        return out


class DaskExecutor:
    """The same runs on a dask.distributed cluster (`pip install .[cluster]`): `address` of its
    scheduler (e.g. tcp://host:8786). Each task starts the run's own process on its worker."""

    def __init__(self, address: str):
        try:
            from dask.distributed import Client
        except ImportError as e:
            raise RuntimeError("--scheduler needs dask.distributed: pip install 'hrp_qp_control[cluster]'") from e
        self.address = address
        self._client_cls = Client

    def map(self, fn, items, on_result=None) -> list:
        from dask.distributed import as_completed as dask_completed

        items = list(items)
        out = [None] * len(items)
        with self._client_cls(self.address) as client:
            futures = client.map(partial(isolated, fn), items, pure=False)
            index = {f.key: i for i, f in enumerate(futures)}
            for f in dask_completed(futures):
                out[index[f.key]] = f.result()
                if on_result:
                    on_result(out[index[f.key]])
        return out

    @contextmanager
    def pool(self):
        from dask.distributed import wait

        with self._client_cls(self.address) as client:
            slots = max(1, sum(client.nthreads().values()))
            yield _Pool(
                lambda fn, item: client.submit(partial(isolated, fn), item, pure=False),
                slots,
                lambda futures: wait(futures, return_when="FIRST_COMPLETED").done,
            )


def _wait_first(futures) -> set:
    return wait(futures, return_when=FIRST_COMPLETED).done


@dataclass
class _Pool:
    """submit(fn, item) -> a future (its `result()`), `slots` runs at a time worth keeping in
    flight, wait_first(futures) -> the set of those done (at least one)."""

    submit: Callable
    slots: int
    wait_first: Callable


def make_executor(jobs: int | None = None, scheduler: str | None = None):
    return DaskExecutor(scheduler) if scheduler else LocalExecutor(jobs)


# -- robustness sweep -----------------------------------------------------------------------------
SWEEP_SCENARIO = "lifting_feet"
# What a sweep records per run: deterministic results only (no timings), so that the same seeds
# give the same sweep.json on any executor.
SWEEP_DIGITS = 6
SWEEP_KEYS = (
    "completed",
    "fell",
    "duration_s",
    "torque_limit_violations",
    "qp_failures",
    "qp_failed_share",
    "scenario_phase",
    "com_xy_rms_m",
    "normal_force_discrepancy_max_N",
    "windup_ticks",
    "windup_fraction",
    "over_bound_ticks",
    "integral_torque_slow_rms_Nm",
)


def sweep_runs(
    modes, seeds: int, torque_scales, duration: float | None = None, robot: str | None = None
) -> list[RunSpec]:
    """The sweep's matrix: each mode x torque scale x mass-error seeds 0..seeds-1."""
    return [
        RunSpec(SWEEP_SCENARIO, m, seed=s, torque_scale=float(ts), duration=duration, robot=robot)
        for m in modes
        for ts in torque_scales
        for s in range(seeds)
    ]


def robot_identity(robot: str | None = None) -> dict:
    """name, file, model, joints, mass of `robot` (None: controller.yaml's), for the outputs."""
    from hrp_qp_control.controller.config import ControllerConfig
    from hrp_qp_control.robot.description import RobotDescription

    return RobotDescription.load(robot or ControllerConfig.load("controller.yaml").robot).identity()


def _rounded(value):
    return float(f"{value:.{SWEEP_DIGITS}g}") if isinstance(value, float) else value


def sweep_outcome(spec: RunSpec, keys=SWEEP_KEYS) -> dict:
    """One sweep run (no figure series, no MCAP), its summary's `keys` and whether it is a `success`."""
    return outcome(spec, execute(spec, record=False, progress="lines").summary, keys)


def outcome(spec: RunSpec, summary: dict, keys) -> dict:
    """A run's summary cut to `keys` (numbers to SWEEP_DIGITS), its spec's mode, seed, torque
    scale, and whether it is a `success`."""
    out = {"mode": spec.mode, "seed": spec.seed, "torque_scale": spec.torque_scale}
    out.update({k: rounded(summary.get(k)) for k in keys})
    out["success"] = success(summary)
    return out


def rounded(value):
    """A metric (a number, or a dict of them, nested) to SWEEP_DIGITS significant digits, JSON-safe."""
    if isinstance(value, dict):
        return {k: rounded(v) for k, v in value.items()}
    return _finite_or_none(_rounded(value))


def success(summary: dict) -> bool:
    """The sweep's criterion: the scenario completed, no fall, no torque-limit violation."""
    return bool(summary["completed"] and not summary["fell"] and summary["torque_limit_violations"] == 0)


def sweep_result(specs: list[RunSpec], outcomes: list[dict]) -> dict:
    """sweep.json: the settings, every run's outcome (sorted) and success rates per mode and scale."""
    modes = list(dict.fromkeys(s.mode for s in specs))
    scales = list(dict.fromkeys(s.torque_scale for s in specs))
    seeds = sorted({s.seed for s in specs})
    runs = sorted(outcomes, key=lambda r: (modes.index(r["mode"]), r["torque_scale"], r["seed"]))
    rate = {}
    for m in modes:
        sel = [r for r in runs if r["mode"] == m]
        rate[m] = {f"{ts:g}": float(np.mean([r["success"] for r in sel if r["torque_scale"] == ts])) for ts in scales}
        rate[m]["all"] = float(np.mean([r["success"] for r in sel]))
    return {
        "scenario": SWEEP_SCENARIO,
        "robot": robot_identity(specs[0].robot),
        "modes": modes,
        "seeds": seeds,
        "torque_scales": scales,
        "mass_error": specs[0].mass_error,
        "duration": specs[0].duration,
        "runs": runs,
        "success_rate": rate,
    }
