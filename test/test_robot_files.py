"""Robot files: packaged names, the defaults a short robot file gets (sole polygon from a box
geom, initial posture, floor), paths from the robot file's folder, and the one-line refusals."""

import subprocess
import sys

import mujoco
import numpy as np
import pytest
import yaml

from hrp_qp_control.params.errors import ConfigError
from hrp_qp_control.robot.model import build_controller_model, joint_map
from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.runtime.resources import robot_file

from small_humanoid import write_small_humanoid


@pytest.fixture
def little(tmp_path):
    return write_small_humanoid(tmp_path)


def _hrpqp(*args, cwd):
    p = subprocess.run(
        [sys.executable, "-c", "import sys; from hrp_qp_control.cli import main; sys.exit(main())", *args],
        cwd=cwd,
        text=True,
        capture_output=True,
        timeout=300,
    )
    return p.returncode, p.stdout, p.stderr.strip().splitlines()


def test_packaged_names_and_paths_name_the_same_robot():
    assert robot_file("talos") == robot_file("robots/talos.yaml")
    assert RobotDescription.load("talos").identity()["joints"] == 30
    with pytest.raises(ConfigError, match="'nao' is not a packaged robot .*hrp5p_like, talos"):
        robot_file("nao")


def test_outputs_name_a_packaged_robot_by_its_files_in_the_package_and_a_users_by_its_path(little):
    ident = RobotDescription.load("talos").identity()
    assert (ident["file"], ident["model"]) == ("config/robots/talos.yaml", "models/talos/talos.xml")
    assert RobotDescription.load(little).identity()["file"] == str(little)


def test_box_sole_gives_its_bottom_face_and_the_posture_touches_the_floor(little, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path.parent)  # the model path resolves from the robot file's folder, not from here
    desc = RobotDescription.load(str(little))
    assert desc.model_source == tmp_path / "models" / "little.xml"
    m = mujoco.MjModel.from_xml_path(str(desc.model_path))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, desc.initial_keyframe))
    mujoco.mj_kinematics(m, d)
    for sole in desc.soles.values():
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, sole.geom)
        R, c, (hx, hy, hz) = d.geom_xmat[g].reshape(3, 3), d.geom_xpos[g], m.geom_size[g]
        corners = {tuple(np.round(c + R @ [sx * hx, sy * hy, -hz], 9)) for sx in (-1, 1) for sy in (-1, 1)}
        sites = {
            tuple(np.round(d.site_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, v)], 9))
            for v in sole.vertex_sites
        }
        assert sites == corners
        centre = d.site_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, sole.center_site)]
        np.testing.assert_allclose(centre, c + R @ [0, 0, -hz], atol=1e-9)
        assert min(p[2] for p in sites) == pytest.approx(0.0, abs=1e-5)  # on the floor (to the printed digits)
    assert any(m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE for g in range(m.ngeom))  # a floor was added
    assert desc.frames["left_foot"] == desc.soles["left"].center_site
    jm = joint_map(desc, build_controller_model(desc, 0.0))  # the controller's model sees the same sites
    assert len(jm.sole_vertex_frame_ids["left"]) == 4


def test_initial_posture_map_sets_the_joints(little):
    raw = yaml.safe_load(little.read_text())
    raw["initial_posture"] = {"left_knee": 0.4, "right_knee": 0.4, "left_hip_pitch": -0.2}
    desc = RobotDescription.from_dict(raw, source=little)
    m = mujoco.MjModel.from_xml_path(str(desc.model_path))
    k = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, desc.initial_keyframe)
    q = m.key_qpos[k]
    assert q[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "left_knee")]] == 0.4
    assert q[2] < 0.9 - 0.01  # bent knees: the base is lowered onto the soles
    raw["initial_posture"] = {"left_knee": 3.0}
    with pytest.raises(ConfigError, match=r"initial_posture.left_knee: 3 rad is outside its range \[0, 2.4\]"):
        RobotDescription.from_dict(raw, source=little)


def _variant(little, edit_xml=None, **robot):
    raw = yaml.safe_load(little.read_text())
    raw.update(robot)
    if edit_xml:
        xml = little.parent.parent / "models" / "little.xml"
        xml.write_text(edit_xml(xml.read_text()))
    bad = little.parent / "bad.yaml"
    bad.write_text(yaml.safe_dump(raw))
    return bad


def _one_line_exit_2(robot, *expected, cwd):
    code, _, err = _hrpqp("simulate", "stand", "--robot", str(robot), "--duration", "0.1", "--no-progress", cwd=cwd)
    assert code == 2 and len(err) == 1, err
    for text in expected:
        assert text in err[0], err


@pytest.mark.slow  # hrpqp processes simulating
def test_refusals_are_one_line_exit_2(little, tmp_path):
    syntax = little.parent / "syntax.yaml"
    syntax.write_text("model: ../models/little.xml\nsoles: {left: {geom: left_sole}\n")
    _one_line_exit_2(syntax, "syntax.yaml: YAML syntax error at line 3", cwd=tmp_path)
    sites = lambda x: x.replace(
        '<geom name="left_sole"',
        '<site name="a" pos="0 0 -0.07"/><site name="b" '
        'pos="0.1 0 -0.07"/><site name="c" pos="0.2 0 -0.07"/><geom name="left_sole"',
    )
    empty = {"left": {"geom": "left_sole", "center_site": "a", "vertex_sites": []}, "right": {"geom": "right_sole"}}
    _one_line_exit_2(
        _variant(little, sites, soles=empty), "soles.left.vertex_sites: 0 vertices", "bad.yaml", cwd=tmp_path
    )
    line = {
        "left": {"geom": "left_sole", "center_site": "a", "vertex_sites": ["a", "b", "c"]},
        "right": {"geom": "right_sole"},
    }
    _one_line_exit_2(
        _variant(little, soles=line), "soles.left.vertex_sites: the 3 vertices are collinear", cwd=tmp_path
    )
    passive = lambda x: x.replace('<motor name="left_elbow" joint="left_elbow" ctrlrange="-150 150"/>', "")
    _one_line_exit_2(
        _variant(little, passive), "joint 'left_elbow' of little.xml is passive (no <motor>)", cwd=tmp_path
    )


@pytest.mark.slow  # hrpqp processes simulating
def test_every_qp_failed_is_never_completed(tmp_path):
    from hrp_qp_control.runtime.resources import config_path

    raw = yaml.safe_load(config_path("controller.yaml").read_text())
    raw["controller"]["ros__parameters"]["qp"].update(solver="proxsuite", max_iter=1)  # one outer iteration: fails
    cfg = tmp_path / "controller.yaml"
    cfg.write_text(yaml.safe_dump(raw))
    code, out, err = _hrpqp(
        "simulate", "stand", "--config", str(cfg), "--duration", "0.2", "--no-progress", "--json", "-", cwd=tmp_path
    )
    summary = yaml.safe_load(out)
    assert code == 2 and summary["every_qp_failed"] and not summary["completed"]
    assert "every QP failed (40 of 40 ticks" in err[-1] and str(cfg) in err[-1] and "qp.max_iter" in err[-1]


@pytest.mark.slow
def test_a_robot_brought_from_scratch_stands_and_lifts_its_feet(little, tmp_path):
    for scenario in ("stand", "lifting_feet"):
        code, out, err = _hrpqp(
            "simulate",
            scenario,
            "--robot",
            str(little),
            "--no-progress",
            "--json",
            "-",
            *(["--duration", "3"] if scenario == "stand" else []),
            cwd=tmp_path,
        )
        s = yaml.safe_load(out)
        assert code == 0 and s["completed"] and not s["fell"], err
        assert s["robot"]["name"] == "little" and s["robot"]["joints"] == 20
        # a hard tick may exhaust the QP's iteration caps and be held (docs/safety.md): rare, never all
        assert s["torque_limit_violations"] == 0 and s["qp_failures"] <= s["ticks"] // 100 and not s["every_qp_failed"]
    assert s["scenario_phase"] == "completed" and s["left_foot_rise_m"] > 0.04


@pytest.mark.slow  # hrpqp processes simulating
def test_a_scenario_needing_a_frame_the_robot_lacks_is_one_line_and_metrics_skip_it(little, tmp_path):
    no_chest = _variant(
        little, frames={k: v for k, v in yaml.safe_load(little.read_text())["frames"].items() if k != "chest"}
    )
    code, _, err = _hrpqp("simulate", "bowing", "--robot", str(no_chest), "--no-progress", cwd=tmp_path)
    assert code == 2 and len(err) == 1, err
    assert "bowing.yaml: gain_sets.a.chest: needs a 'chest' frame, and robot bad" in err[0] and "bad.yaml" in err[0]
    code, out, err = _hrpqp(
        "simulate",
        "lifting_feet",
        "--robot",
        str(no_chest),
        "--duration",
        "1",
        "--no-progress",
        "--json",
        "-",
        cwd=tmp_path,
    )
    s = yaml.safe_load(out)
    assert code == 1 and s["loop_completed"] and not s["fell"]  # 1 s of 24: the scenario is not over
    assert s["skipped_tasks"] == {"chest": "robot bad maps no 'chest' frame"} and "chest" not in s["final_task_errors"]
    assert "note: task chest left out (robot bad maps no 'chest' frame)" in err[0]


def test_scenario_amounts_set_per_robot(little):
    from hrp_qp_control.tasking.scenario import Scenario

    raw = yaml.safe_load(little.read_text())
    raw["scenario_overrides"] = {"bowing": {"bow": {"chest": {"rpy_deg": [0, 25, 0], "interpolation": "step"}}}}
    desc = RobotDescription.from_dict(raw, source=little)
    bow = [p for p in Scenario.load("bowing", desc).phases if p.name == "bow"][0]
    assert bow.targets[0].rpy_deg == (0.0, 25.0, 0.0)
    assert [p for p in Scenario.load("bowing", RobotDescription.load()).phases if p.name == "bow"][0].targets[
        0
    ].rpy_deg == (0.0, 60.0, 0.0)
    raw["scenario_overrides"] = {"bowing": {"kneel": {"chest": {"rpy_deg": [0, 25, 0]}}}}
    with pytest.raises(ConfigError, match="scenario_overrides.bowing.kneel: the scenario has no phase 'kneel'"):
        Scenario.load("bowing", RobotDescription.from_dict(raw, source=little))
