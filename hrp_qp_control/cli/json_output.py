"""`--json FILE` for the hrpqp commands: `-` is standard output. Every JSON an hrpqp command writes
starts with its `provenance` (the command line and the package's commit), so that a table made
from it (`make docs`) can say what produced its numbers."""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

# The files whose state a measurement depends on (the package's code, its robots and parameters).
MEASURED_PATHS = ("hrp_qp_control", "sim_bridge", "config", "models", "setup.py")
_command_line: list[str] | None = None  # the arguments hrpqp's main parsed (None: this process's)


def set_command_line(argv: list[str]) -> None:
    """The hrpqp arguments the provenance names (main sets them: a caller may pass its own argv)."""
    global _command_line
    _command_line = list(argv)


def provenance() -> dict:
    """What produced an output: `command` (the hrpqp command line), `commit` (the source tree's git
    commit, null outside a git checkout), `modified` (tracked files of MEASURED_PATHS differing from
    that commit), `version`, `date` (UTC), `load_average` (1, 5, 15 min) and `cores`: the timings' context."""
    from hrp_qp_control import __version__

    root = Path(__file__).resolve().parents[2]
    commit, modified = None, None
    top = _git(root, "rev-parse", "--show-toplevel")
    if top and Path(top).resolve() == root:  # a source checkout, not a git tree the install sits in
        commit = _git(root, "rev-parse", "HEAD")
        status = _git(root, "status", "--porcelain", "--untracked-files=no", "--", *MEASURED_PATHS)
        modified = sorted(line[3:] for line in (status or "").splitlines())
    return {
        "command": shlex.join(["hrpqp", *(sys.argv[1:] if _command_line is None else _command_line)]),
        "commit": commit,
        "modified": modified,
        "version": __version__,
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "load_average": [round(x, 2) for x in os.getloadavg()] if hasattr(os, "getloadavg") else None,
        "cores": os.cpu_count(),
    }


def with_provenance(obj: dict) -> dict:
    """`obj` with `provenance` as its first key."""
    return {"provenance": provenance(), **{k: v for k, v in obj.items() if k != "provenance"}}


def write_json(obj, dest: str | None) -> None:
    """Write `obj` (with its provenance) as indented JSON to the file `dest`, to standard output for
    `-`, nowhere for None."""
    if not dest:
        return
    text = json.dumps(with_provenance(obj), indent=2)
    if dest == "-":
        print(text)
    else:
        with open(dest, "w") as f:
            f.write(text + "\n")


def _git(root: Path, *args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout.rstrip() if out.returncode == 0 else None  # keeps a porcelain line's leading status
