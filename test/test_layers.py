"""The layering of docs/architecture.md section 2: only hrp_qp_control/ros imports a middleware, and the core,
the simulator and the MCAP writer load none."""

import ast
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
MIDDLEWARE = ("rclpy", "cyclonedds")


def _imports(path: Path):
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module


def test_only_the_ros_layer_imports_a_middleware():
    offenders = []
    for package in ("hrp_qp_control", "sim_bridge"):
        for path in (REPO / package).rglob("*.py"):
            if (REPO / "hrp_qp_control" / "ros") in path.parents:
                continue
            bad = [m for m in _imports(path) if m.split(".")[0] in MIDDLEWARE]
            if bad:
                offenders.append(f"{path.relative_to(REPO)}: {bad}")
    assert not offenders, offenders


def test_core_simulator_and_mcap_writer_load_no_middleware():
    code = (
        "import sys, pkgutil, importlib, hrp_qp_control.core as core\n"
        "for m in pkgutil.iter_modules(core.__path__): importlib.import_module('hrp_qp_control.core.' + m.name)\n"
        "import sim_bridge.simulator, hrp_qp_control.closed_loop, hrp_qp_control.ros.mcap_log\n"
        f"print(sorted(m for m in sys.modules if m.split('.')[0] in {MIDDLEWARE!r}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def _package_imports(path: Path):
    """Absolute names of the hrp_qp_control modules `path` imports (relative imports resolved)."""
    package = path.relative_to(REPO).with_suffix("").parts[:-1]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else ()
            yield ".".join((*base, node.module or ""))


def test_nothing_below_the_command_line_imports_it():
    offenders = []
    for package in ("hrp_qp_control", "sim_bridge"):
        for path in (REPO / package).rglob("*.py"):
            if (REPO / "hrp_qp_control" / "cli") in path.parents:
                continue
            bad = [m for m in _package_imports(path) if m.startswith("hrp_qp_control.cli")]
            if bad:
                offenders.append(f"{path.relative_to(REPO)}: {bad}")
    assert not offenders, offenders
