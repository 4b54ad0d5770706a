"""`colcon build` of the package, as a ROS 2 user does it, into a temporary workspace."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

REPO = Path(__file__).resolve().parents[1]
EXECUTABLES = ("sim_bridge", "controller", "task_manager")


def _tracked_files():
    out = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True)
    if out.returncode != 0:
        pytest.skip("not a git checkout")
    return [line for line in out.stdout.splitlines() if line]


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    ws = tmp_path_factory.mktemp("colcon_ws")
    src = ws / "src" / "hrp_qp_control"
    for rel in _tracked_files():
        dst = src / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        if (REPO / rel).is_file():
            shutil.copy2(REPO / rel, dst)
    colcon = Path(sys.executable).with_name("colcon")
    result = subprocess.run(
        [str(colcon), "build", "--base-paths", "src", "--event-handlers", "console_direct-"],
        cwd=ws,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return ws


def test_colcon_installs_ament_index_marker(workspace):
    marker = workspace / "install/hrp_qp_control/share/ament_index/resource_index/packages/hrp_qp_control"
    assert marker.exists()
    share = workspace / "install/hrp_qp_control/share/hrp_qp_control"
    assert (share / "package.xml").exists()
    assert (share / "models/hrp5p_like.xml").exists() and (share / "models/talos/talos.xml").exists()
    assert (share / "config/robots/hrp5p_like.yaml").exists()
    assert (share / "rviz/hrp_qp_control.rviz").exists() and (share / "foxglove/hrp_qp_control.json").exists()


@pytest.mark.parametrize("exe", EXECUTABLES)
def test_colcon_executables_start(workspace, exe):
    path = workspace / "install/hrp_qp_control/lib/hrp_qp_control" / exe
    assert path.exists(), f"{exe} not installed where `ros2 run` looks"
    site = next((workspace / "install/hrp_qp_control/lib").glob("python3*/site-packages"))
    env = dict(os.environ, PYTHONPATH=str(site))
    result = subprocess.run([str(path), "--help"], capture_output=True, text=True, env=env, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    assert exe in result.stdout or "usage" in result.stdout.lower()


def test_installed_package_finds_its_share_directory(workspace):
    """Config and model are found from the colcon install, not from the source checkout."""
    site = next((workspace / "install/hrp_qp_control/lib").glob("python3*/site-packages"))
    code = "from hrp_qp_control.runtime.resources import share_dir; print(share_dir())"
    env = dict(os.environ, PYTHONPATH=str(site))
    env.pop("HRP_QP_SHARE", None)
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=workspace, timeout=60
    )
    assert out.returncode == 0, out.stderr
    assert Path(out.stdout.strip()) == (workspace / "install/hrp_qp_control/share/hrp_qp_control").resolve()


def test_the_installed_package_is_typed(workspace, tmp_path):
    """py.typed installed beside both packages (PEP 561): mypy, finding hrp_qp_control in the
    install only, sees the exported classes and flags a misspelt name."""
    site = next((workspace / "install/hrp_qp_control/lib").glob("python3*/site-packages"))
    assert (site / "hrp_qp_control" / "py.typed").exists() and (site / "sim_bridge" / "py.typed").exists()
    user = tmp_path / "user.py"
    user.write_text("import hrp_qp_control as hqc\nreveal_type(hqc.WholeBodyController)\nhqc.WholeBodyControler\n")
    env = dict(os.environ, PYTHONPATH=str(site))
    env.pop("MYPYPATH", None)
    out = subprocess.run(
        [sys.executable, "-m", "mypy", "--no-incremental", "--follow-imports=silent", str(user)],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=600,
    )
    assert 'Revealed type is "def (desc: hrp_qp_control.robot.description.RobotDescription' in out.stdout, out.stdout
    assert 'Module has no attribute "WholeBodyControler"' in out.stdout, out.stdout
