"""Paired runs of the three nodes from two source trees: the bench's `nodes_run` (lifting_feet,
lockstep or realtime, one backend) with the nodes of tree A and of tree B, alternating A B B A ...,
so that the machine's drift over minutes falls on both alike. What `hrpqp bench` cannot do alone:
compare a change with the commit before it in one sitting.

    git worktree add ../before <commit>
    python -m hrp_qp_control.experiments.bench.nodes_ab ../before . --backend rclpy --mode realtime \\
        --pairs 2 --json ab.json

Each run's record is nodes_run's, with the tree's commit, its label and the load average before it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

_RUN = (
    "import json; from hrp_qp_control.experiments.bench.closed_loop_bench import nodes_run; "
    "r = nodes_run({seconds}, {backend!r}, realtime={realtime}); r.pop('exit_codes', None); "
    "print('NODES_RUN ' + json.dumps(r))"
)
SHOWN = ("rtf", "skipped_ticks", "stale_episodes", "first_command_at", "late_references", "roundtrip_p99_us")


def _commit(tree: str) -> str:
    done = subprocess.run(["git", "-C", tree, "rev-parse", "HEAD"], capture_output=True, text=True)
    return done.stdout.strip() or "unknown"


def run_in(tree: str, backend: str, realtime: bool, seconds: float) -> dict:
    """nodes_run with the package imported from `tree` (its nodes run from there too)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.path.abspath(tree), os.environ.get("PYTHONPATH", "")]))
    code = _RUN.format(seconds=float(seconds), backend=backend, realtime=realtime)
    done = subprocess.run([sys.executable, "-c", code], cwd=tree, env=env, capture_output=True, text=True)
    line = next((x for x in done.stdout.splitlines() if x.startswith("NODES_RUN ")), None)
    if line is None:
        return {"rtf": None, "reason": (done.stderr.strip().splitlines() or ["no result"])[-1]}
    return json.loads(line[len("NODES_RUN ") :])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="nodes_ab", description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("a", help="source tree A (e.g. a git worktree of the commit before)")
    p.add_argument("b", help="source tree B")
    p.add_argument("--backend", choices=("dds", "rclpy"), default="rclpy")
    p.add_argument("--mode", choices=("lockstep", "realtime"), default="realtime")
    p.add_argument("--seconds", type=float, help="simulated s (default: 24 realtime, 10 lockstep, as hrpqp bench)")
    p.add_argument("--pairs", type=int, default=2, help="A B pairs, the order swapped every pair (default 2)")
    p.add_argument("--json", help="write the runs there")
    args = p.parse_args(argv)
    realtime = args.mode == "realtime"
    seconds = args.seconds or (24.0 if realtime else 10.0)
    trees = {"A": args.a, "B": args.b}
    commits = {label: _commit(tree) for label, tree in trees.items()}
    runs = []
    for i in range(args.pairs):
        for label in ("A", "B") if i % 2 == 0 else ("B", "A"):
            load = os.getloadavg()[0]
            r = run_in(trees[label], args.backend, realtime, seconds)
            r.update(label=label, commit=commits[label], load_average_before=load, backend=args.backend)
            runs.append(r)
            print(label, r["commit"][:8], {k: r.get(k) for k in SHOWN}, f"load {load:.1f}", flush=True)
    if args.json:
        command = (
            f"python -m hrp_qp_control.experiments.bench.nodes_ab A B --backend {args.backend} --mode {args.mode} "
            f"--seconds {seconds:g} --pairs {args.pairs}"
        )
        with open(args.json, "w") as f:
            json.dump({"command": command, "commits": commits, "runs": runs}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
