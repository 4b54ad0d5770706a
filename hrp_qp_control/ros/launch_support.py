"""Helpers for starting node processes: per-test domains, loopback-only discovery, waiting for matches.

No rclpy or cyclonedds import here: launchers and tests use it before any middleware exists.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Mapping

from hrp_qp_control.runtime.resources import config_path

# Domain ids usable with the default port mapping (7400 + 250 * id must stay below 65536).
_DOMAIN_RANGE = (100, 232)


def domain_id(env: Mapping[str, str] | None = None) -> int:
    if env is None:
        env = os.environ
    return int(env.get("ROS_DOMAIN_ID", "0") or 0)


_held_domains: list = []  # open lock files: a domain id stays reserved while this process lives


def unique_domain_id() -> int:
    """A ROS_DOMAIN_ID no other live process on this host has reserved through this function.

    Reservation is an exclusive lock on a file per id in the temp directory, released when the
    process exits, so concurrent test runs (and the tests of one run) never share a domain.
    """
    import fcntl
    import tempfile

    lo, hi = _DOMAIN_RANGE
    start = os.getpid() % (hi - lo)
    for i in range(hi - lo):
        candidate = lo + (start + i) % (hi - lo)
        fd = os.open(
            os.path.join(tempfile.gettempdir(), f"hrp_qp_control_domain_{candidate}.lock"),
            os.O_CREAT | os.O_RDWR,
            0o600,
        )
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        _held_domains.append(fd)
        return candidate
    raise RuntimeError(f"all ROS domain ids {lo}..{hi - 1} are reserved by other processes")


def child_env(domain: int | None = None, base: dict | None = None, **extra: str) -> dict:
    """Environment for a node process: its own ROS_DOMAIN_ID, loopback-only discovery, unbuffered output."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(unique_domain_id() if domain is None else domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    env.update(extra)
    return env


def wait_for(condition, timeout: float, interval: float = 0.01, what: str = "condition"):
    """Poll `condition()` until it is truthy (returned) or `timeout` seconds pass (TimeoutError)."""
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(interval)


def stream_with_prefix(stream, prefix: str, sink=None):
    """Copy the lines of a child's text stream to `sink` (default stdout) as `[prefix] line`, in a thread."""
    import sys
    import threading

    def pump():
        out = sink or sys.stdout
        for line in stream:
            out.write(f"[{prefix}] {line}" if line.endswith("\n") else f"[{prefix}] {line}\n")
            out.flush()

    thread = threading.Thread(target=pump, name=f"log-{prefix}", daemon=True)
    thread.start()
    return thread


def stop_process(proc, timeout: float = 10.0) -> int:
    """SIGINT a node process and wait for it (killed if it outlives `timeout`); its exit code."""
    import signal
    import subprocess

    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


MODULES = {
    "sim_bridge": "sim_bridge.bridge_node",
    "controller": "hrp_qp_control.nodes.controller_node",
    "task_manager": "hrp_qp_control.nodes.task_manager_node",
}


def node_commands(
    scenario: str = "",
    integral_mode: str = "passivity",
    realtime: bool = False,
    gain_set: str = "",
    extra: dict[str, list[str]] | None = None,
    python: str = sys.executable,
    robot: str | None = None,
) -> dict[str, list[str]]:
    """Command line of each node (name -> argv), as bringup.launch.py configures them.

    `extra`: more `--ros-args` items per node name, e.g. {"sim_bridge": ["-p", "max_sim_time:=5.0"]}.
    `robot`: the three nodes' `robot` parameter (default: the params files', hrp5p_like).
    """
    mode = "realtime" if realtime else "lockstep"
    params = {
        "sim_bridge": ["-p", f"mode:={mode}", "-p", "wait_for_subscribers:=2"],
        "controller": ["-p", f"mode:={mode}", "-p", f"integral.mode:={integral_mode}"],
        # an empty value is the params file's default; rcl refuses an empty `-p name:=`
        "task_manager": [
            item
            for name, value in (("scenario", scenario), ("gain_set", gain_set))
            if value
            for item in ("-p", f"{name}:={value}")
        ],
    }
    files = {"sim_bridge": "sim_bridge.yaml", "controller": "controller.yaml", "task_manager": "task_manager.yaml"}
    out = {}
    same_robot = ["-p", f"robot:={robot}"] if robot else []
    for name, module in MODULES.items():
        out[name] = [
            python,
            "-m",
            module,
            "--ros-args",
            "--params-file",
            str(config_path(files[name])),
            "-p",
            "use_sim_time:=true",
            *params[name],
            *same_robot,
            *(extra or {}).get(name, []),
        ]
    return out
