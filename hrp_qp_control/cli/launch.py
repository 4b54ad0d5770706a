"""`hrpqp launch`: the three nodes of bringup.launch.py as processes, without ROS.

Starts sim_bridge, controller and task_manager with the packaged params files (sim time, lockstep
unless --realtime), streams their logs prefixed with the node name, and on Ctrl-C / SIGINT /
SIGTERM stops them all with SIGINT. When one node exits by itself (the simulator does after
--duration simulated seconds) the others are stopped too.
Exit code 0 only if every node exited 0.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading

from hrp_qp_control.ros.launch_support import node_commands
from .robot_option import add_robot_argument


def stop_with_parent() -> None:
    """In a child, before exec (Linux): SIGINT when the launching process dies, even by SIGKILL,
    so that node processes never outlive their launcher. Elsewhere a no-op."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    PR_SET_PDEATHSIG = 1
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGINT), 0, 0, 0)


def _set_when_done(proc: subprocess.Popen, stop: threading.Event) -> None:
    """Sets `stop` when `proc` exits: the first node to end ends the launch."""
    proc.wait()
    stop.set()


def add_arguments(parser):
    parser.add_argument(
        "--scenario", default="", help="scenario to run (bowing, lifting_feet); default: hold half-sitting"
    )
    parser.add_argument("--gains", default="", help="the scenario's gain set (bowing: a or b)")
    parser.add_argument(
        "--mode",
        choices=["none", "decoupled", "passivity"],
        default="passivity",
        help="integral-gain mode of the controller (default passivity)",
    )
    parser.add_argument("--realtime", action="store_true", help="wall-clock simulation instead of lockstep")
    parser.add_argument(
        "--duration", type=float, default=0.0, help="stop after this many simulated seconds (default: run until Ctrl-C)"
    )
    parser.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: the environment's)")
    add_robot_argument(parser)


def run(args) -> int:
    from hrp_qp_control.ros.launch_support import stop_process, stream_with_prefix

    env = dict(os.environ, PYTHONUNBUFFERED="1")
    if args.domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(args.domain_id)
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    procs: dict[str, subprocess.Popen] = {}
    pumps = []
    try:
        extra = {"sim_bridge": ["-p", f"max_sim_time:={float(args.duration)}"]} if args.duration else None
        for name, argv in node_commands(
            args.scenario, args.mode, args.realtime, args.gains, extra, robot=args.robot
        ).items():
            # own session: a terminal's Ctrl-C reaches only us, and we stop the nodes in order
            proc = subprocess.Popen(
                argv,
                env=env,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
                start_new_session=True,
                preexec_fn=stop_with_parent,
            )
            procs[name] = proc
            pumps.append(stream_with_prefix(proc.stdout, name))
            threading.Thread(target=_set_when_done, args=(proc, stop), daemon=True).start()
        stop.wait()
    finally:
        # all at once, as `ros2 launch` does: stopped one by one, a lockstep node left running waits
        # for the stopped ones and reports a lost stream at every exit
        for proc in procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for name in reversed(list(procs)):
            stop_process(procs[name])
        for thread in pumps:
            thread.join(timeout=5.0)
        for s, handler in previous.items():
            signal.signal(s, handler)
    codes = {name: p.returncode for name, p in procs.items()}
    failed = {n: c for n, c in codes.items() if c != 0}
    print(f"[launch] exit codes: {', '.join(f'{n} {c}' for n, c in codes.items())}", flush=True)
    return 1 if failed else 0
