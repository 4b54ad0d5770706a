"""Runs the peer controllers (TSID, PlaCo), each in its own venv, and collects their JSON reports.

Standard library only: the peers live in venvs with their own pinocchio builds, so the only link
to them is a subprocess and the JSON object it prints. Peers run one after another, never in
parallel, pinned to one core with single-threaded BLAS/OpenMP. A peer's start-up (imports, model
and sim loading, building its controller) is outside its timed region (scenario.run_repeat).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

from .aggregate import over_repeats

PEERS = ("tsid", "placo")
VENVS_DIR = ".venv-peers"
SETUP_HINT = "run `make bench-peers`"
SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
BENCH_CORE = 1  # the core peers are pinned to, when the machine has it
REQUIRED_KEYS = ("name", "version", "median_us", "p99_us", "repeats", "steps", "com_rms_m", "hands_rms_m", "fell")


def peer_python(repo_root: str | os.PathLike, name: str) -> Path:
    return Path(repo_root) / VENVS_DIR / name / "bin" / "python"


def peer_script(name: str) -> Path:
    return Path(__file__).resolve().parent / f"{name}_peer.py"


def pinning_prefix() -> list[str]:
    """`taskset -c CORE` when taskset exists (CORE = BENCH_CORE if allowed, else the first allowed core)."""
    taskset = shutil.which("taskset")
    if taskset is None:
        return []
    allowed = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else [BENCH_CORE]
    core = BENCH_CORE if BENCH_CORE in allowed else allowed[0]
    return [taskset, "-c", str(core)]


def peer_environment() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env.update(SINGLE_THREAD_ENV)
    return env


def default_repo_root() -> Path:
    """The source checkout this package runs from (where `make bench-peers` puts .venv-peers/)."""
    return Path(__file__).resolve().parents[4]


def run_peer(
    repo_root, name: str, model_path, steps: int, repeats: int, torque_scale: float = 1.0, robot_spec=None
) -> tuple[dict | None, str | None]:
    """(report, None) on success, (None, reason) when the peer is not set up or its run failed.
    `robot_spec`: a RobotSpec JSON file (bench/peer_robot.py); None: the HRP-5P-like model's names."""
    python = peer_python(repo_root, name)
    if not python.exists():
        return None, f"{name}: no venv at {python.parent.parent} ({SETUP_HINT})"
    command = pinning_prefix() + [
        str(python),
        str(peer_script(name)),
        "--model",
        str(model_path),
        "--steps",
        str(steps),
        "--repeats",
        str(repeats),
    ]
    if torque_scale != 1.0:
        command += ["--torque-scale", str(torque_scale)]
    if robot_spec is not None:
        command += ["--robot-spec", str(robot_spec)]
    timeout_s = 300 + 0.05 * steps * repeats  # far above a working peer's time (~2 ms per tick with the sim)
    try:
        done = subprocess.run(command, env=peer_environment(), capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return None, f"{name}: no result within {timeout_s:.0f} s"
    if done.returncode != 0:
        tail = "\n".join(done.stderr.strip().splitlines()[-5:])
        return None, f"{name}: exited with {done.returncode} ({SETUP_HINT} if its venv is incomplete): {tail}"
    try:
        report = json.loads(done.stdout.strip().splitlines()[-1])
    except (IndexError, json.JSONDecodeError):
        return None, f"{name}: printed no JSON report"
    missing = [k for k in REQUIRED_KEYS if k not in report]
    if missing:
        return None, f"{name}: report lacks {missing}"
    return report, None


def combine_repeats(reports: list[dict]) -> dict:
    """One report from a peer's runs of one repeat each, aggregated as the peer aggregates its own
    repeats (each run's figures are its repeat's)."""
    return {**reports[0], **over_repeats(reports), "repeats": [rep for r in reports for rep in r["repeats"]]}


class PeerSeries:
    """The peers' repeats one at a time (one process of `--repeats 1` per peer and repeat), so that
    the caller can time its own repeat between them: each peer's repeat r then sees the machine of
    the caller's repeat r. A peer that fails is not run again; its result is None.

    The sim's actuator is ideal and the peers' model exact unless torque_scale != 1 (motors then
    deliver torque_scale times the command).
    """

    def __init__(self, repo_root, model_path, steps: int, torque_scale: float = 1.0, robot_spec=None):
        self.repo_root, self.model_path, self.steps, self.torque_scale = repo_root, model_path, steps, torque_scale
        self.robot_spec = robot_spec
        self.runs: dict[str, list[dict]] = {name: [] for name in PEERS}
        self.reasons: dict[str, str] = {}

    def run_repeat(self) -> dict[str, dict]:
        """One repeat of every peer still running, one after another: {peer: its report of this repeat}."""
        done = {}
        for name in PEERS:
            if name in self.reasons:
                continue
            report, reason = run_peer(
                self.repo_root, name, self.model_path, self.steps, 1, self.torque_scale, self.robot_spec
            )
            if reason is None:
                assert report is not None  # run_peer returns a report or a reason
                self.runs[name].append(report)
                done[name] = report
            else:
                ran = len(self.runs[name])
                self.reasons[name] = f"repeat {ran + 1}: {reason}" if ran else reason
        return done

    def results(self) -> dict:
        """{"tsid": report | None, "placo": report | None, "reasons": {peer: why it is None}}.

        A report is the peer's JSON object over all repeats: name, version, median_us, p99_us,
        cpu_median_us, repeats (per repeat: median_us, p99_us, steps, com_rms_m, hands_rms_m, fell),
        steps, com_rms_m, hands_rms_m, fell, scenario.
        """
        results: dict = {"reasons": dict(self.reasons)}
        for name in PEERS:
            results[name] = None if name in self.reasons else combine_repeats(self.runs[name])
        return results
