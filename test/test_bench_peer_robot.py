"""The peers run on the robot the bench runs on: their scenario takes the model, frames and soles
from the robot description (a RobotSpec), and a robot they cannot run on is one line."""

import json
import stat
import sys

import mujoco
import numpy as np
import pytest
import yaml

from hrp_qp_control.experiments.bench.peer_robot import peer_robot_spec, write_peer_robot_spec
from hrp_qp_control.experiments.bench.peers import runner
from hrp_qp_control.experiments.bench.peers import scenario as sc
from hrp_qp_control.robot.description import ConfigError, RobotDescription

from small_humanoid import write_small_humanoid


def test_the_hrp5p_like_spec_is_the_scenario_default():
    assert sc.RobotSpec(**peer_robot_spec(RobotDescription.load("hrp5p_like"))) == sc.RobotSpec()


def test_talos_scenario_stands_on_its_sole_boxes():
    desc = RobotDescription.load("talos")
    spec = sc.RobotSpec(**peer_robot_spec(desc))
    s = sc.Scenario(str(desc.model_path), robot=spec)
    assert s.joint_names == list(desc.joint_names)
    m = mujoco.MjModel.from_xml_path(str(desc.model_path))
    np.testing.assert_array_equal(s.q_halfsit, m.key_qpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "initial")])
    lowest = min(s.site_pos(v)[2] for vs in spec.sole_vertex_sites.values() for v in vs)
    assert lowest == pytest.approx(0.0, abs=1e-5)  # on the floor, to the digits the derived MJCF prints
    for side in ("left", "right"):  # the scenario's sole corners are the box's bottom corners
        corners = np.array([s.site_pos(v) for v in spec.sole_vertex_sites[side]])
        assert corners[:, 2].max() < 5e-4  # half-sitting's ankle roll (-0.0017 rad) tilts the soles slightly
        extent = corners.max(axis=0) - corners.min(axis=0)
        np.testing.assert_allclose(extent[:2], [0.205, 0.122], atol=1e-6)  # TALOS's sole (talos.srdf)


def test_a_robot_the_peers_cannot_run_on_is_one_line(tmp_path):
    robot = write_small_humanoid(tmp_path)
    raw = yaml.safe_load(robot.read_text())
    raw["frames"]["left_hand"] = "left_forearm"  # a body: the peers' hand tasks are on sites
    desc = RobotDescription.from_dict(raw, source=robot)
    with pytest.raises(
        ConfigError,
        match=r"bench peers: robot little .*: the peers need frames.left_hand to be an "
        r"MJCF site \(it is 'left_forearm'\)",
    ):
        peer_robot_spec(desc)


def test_the_peer_is_given_the_robot_spec(tmp_path):
    desc = RobotDescription.load("talos")
    spec_file = write_peer_robot_spec(desc, str(tmp_path))
    bin_dir = tmp_path / runner.VENVS_DIR / "tsid" / "bin"
    bin_dir.mkdir(parents=True)
    exe = bin_dir / "python"
    argv_file = tmp_path / "argv.json"
    rep = {"median_us": 1.0, "p99_us": 2.0, "steps": 1, "com_rms_m": 0.0, "hands_rms_m": 0.0, "fell": False}
    exe.write_text(
        f"#!{sys.executable}\nimport json, sys\njson.dump(sys.argv, open({str(argv_file)!r}, 'w'))\n"
        f"rep = {rep!r}\nprint(json.dumps(dict(rep, name='tsid', version='x', repeats=[rep])))\n"
    )
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    report, reason = runner.run_peer(tmp_path, "tsid", desc.model_path, 1, 1, robot_spec=spec_file)
    assert reason is None, reason
    argv = json.loads(argv_file.read_text())
    assert argv[argv.index("--model") + 1] == str(desc.model_path)
    assert sc.RobotSpec.from_json(argv[argv.index("--robot-spec") + 1]).chest_body == "torso_2_link"
