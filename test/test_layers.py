"""The layering of docs/architecture.md section 2, as the folders show it: only hrp_qp_control/ros imports a
middleware; the core (params, runtime, robot, controller, tasking), the simulator and the MCAP writer load
none; each folder imports only the folders below it (the controller never imports tasking, the robot
model never imports the controller, nothing below the nodes imports them)."""

import ast
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
MIDDLEWARE = ("rclpy", "cyclonedds")
CORE = ("params", "runtime", "robot", "estimation", "controller", "tasking")
# Each folder of hrp_qp_control (and sim_bridge) with the folders it may import, bottom up.
MAY_IMPORT = {
    "params": set(),
    "runtime": {"params"},  # the config error of a missing shared file
    "robot": {"params", "runtime"},
    "estimation": {"robot", "params", "runtime"},  # the floating base from the IMU and the legs
    "controller": {"estimation", "robot", "params", "runtime"},  # its config holds the estimator's settings
    "tasking": {"controller", "estimation", "robot", "params", "runtime"},
    "ros": {*CORE},
    "sim_bridge": {"ros", *CORE},
    "nodes": {"ros", *CORE},
    "experiments": {"nodes", "sim_bridge", "ros", *CORE},  # the bench starts the nodes
    "cli": {"experiments", "nodes", "sim_bridge", "ros", *CORE},
}
# Modules that gather what the layers above define, by design: the params files from every node's
# parameters.
GATHERERS = {"hrp_qp_control/params/files.py": {"sim_bridge", "nodes"}}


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
        "import sys, pkgutil, importlib\n"
        f"for p in {CORE!r}:\n"
        "    pkg = importlib.import_module('hrp_qp_control.' + p)\n"
        "    for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + '.'): importlib.import_module(m.name)\n"
        "import sim_bridge.simulator, hrp_qp_control.experiments.closed_loop, hrp_qp_control.ros.mcap_log\n"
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


def _folder(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] == "sim_bridge":
        return "sim_bridge"
    if parts[0] == "hrp_qp_control" and len(parts) > 1 and (REPO / "hrp_qp_control" / parts[1]).is_dir():
        return parts[1]
    return None


def test_each_folder_imports_only_the_folders_below_it():
    assert set(MAY_IMPORT) == {
        p.name for p in (REPO / "hrp_qp_control").iterdir() if p.is_dir() and (p / "__init__.py").exists()
    } | {"sim_bridge"}
    offenders = []
    for package in ("hrp_qp_control", "sim_bridge"):
        for path in (REPO / package).rglob("*.py"):
            rel = str(path.relative_to(REPO))
            own = _folder(".".join(path.relative_to(REPO).with_suffix("").parts))
            if own is None:
                continue
            allowed = MAY_IMPORT[own] | GATHERERS.get(rel, set()) | {own}
            bad = {m for m in _package_imports(path) if (_folder(m) or own) not in allowed}
            if bad:
                offenders.append(f"{rel}: {sorted(bad)}")
    assert not offenders, offenders


def test_no_folder_holds_more_than_twelve_modules():
    crowded = {}
    for folder in [REPO / "hrp_qp_control", *(p for p in (REPO / "hrp_qp_control").rglob("*") if p.is_dir())]:
        modules = [p for p in folder.glob("*.py") if p.name != "__init__.py"]
        if len(modules) > 12:
            crowded[str(folder.relative_to(REPO))] = len(modules)
    assert not crowded, crowded
