"""Packaged files are found by name wherever the package is installed, and a same-named folder in
the working directory does not shadow them."""

import os
import subprocess
import sys

from hrp_qp_control.runtime.resources import config_path, model_path, share_dir

CODE = "from hrp_qp_control.runtime.resources import config_path, model_path; print(config_path('controller.yaml')); print(model_path())"


def test_packaged_files_exist():
    assert config_path("controller.yaml").is_file()
    assert config_path("robots/hrp5p_like.yaml").is_file()
    assert model_path().is_file()
    assert model_path().parent.parent == share_dir()


def test_working_directory_config_folder_does_not_shadow_the_package(tmp_path):
    (tmp_path / "config").mkdir()
    (tmp_path / "config" / "controller.yaml").write_text("controller: {ros__parameters: {control_period: 1.0}}\n")
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "hrp5p_like.xml").write_text("<mujoco/>\n")
    out = subprocess.run(
        [sys.executable, "-c", CODE],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env={k: v for k, v in os.environ.items() if k != "HRP_QP_SHARE"},
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    cfg, model = out.stdout.split()
    assert cfg == str(config_path("controller.yaml"))
    assert model == str(model_path())


def test_share_directory_from_the_environment(tmp_path):
    for sub in ("config", "models"):
        (tmp_path / sub).mkdir()
    out = subprocess.run(
        [sys.executable, "-c", CODE],
        capture_output=True,
        text=True,
        env=dict(os.environ, HRP_QP_SHARE=str(tmp_path)),
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[0] == str(tmp_path / "config" / "controller.yaml")
