"""Configuration errors name what is wrong: robot description and simulator parameters."""

import pytest
import yaml

from hrp_qp_control.robot.description import ConfigError, RobotDescription
from hrp_qp_control.runtime.resources import config_path
from sim_bridge.params import load_sim_params, sim_params_from_dict

from config_edits import set_at


SOURCE = config_path("robots/hrp5p_like.yaml")  # its model path is relative to this file's folder


@pytest.fixture
def raw():
    with open(SOURCE) as f:
        return yaml.safe_load(f)


def test_the_shipped_description_loads(raw):
    desc = RobotDescription.from_dict(raw, source=SOURCE)
    assert desc.nj == 35
    assert desc.joint_names[:6] == ("RCY", "RCR", "RCP", "RKP", "RAP", "RAR")
    assert desc.gear_ratios[desc.joint_names.index("RKP")] == 200


def test_unknown_key(raw):
    raw["gear_ratio"] = {}
    with pytest.raises(ConfigError, match="gear_ratio"):
        RobotDescription.from_dict(raw, source=SOURCE)


def test_missing_model_file(raw):
    raw["model"] = "models/no_such_robot.xml"
    with pytest.raises(ConfigError, match="no_such_robot.xml"):
        RobotDescription.from_dict(raw, source=SOURCE)


def test_missing_description_file():
    with pytest.raises(ConfigError, match="no_such_description.yaml"):
        RobotDescription.load("robots/no_such_description.yaml")


def test_gear_ratio_for_a_joint_the_model_lacks(raw):
    raw["gear_ratios"]["RTOE"] = 100
    with pytest.raises(ConfigError, match="RTOE"):
        RobotDescription.from_dict(raw, source=SOURCE)


def test_sole_site_the_model_lacks(raw):
    raw["soles"]["left"]["vertex_sites"][0] = "L_sole_nowhere"
    with pytest.raises(ConfigError, match="L_sole_nowhere"):
        RobotDescription.from_dict(raw, source=SOURCE)


@pytest.mark.parametrize(
    "path,value,problem",
    [
        (("model",), KeyError, "model: missing"),
        (("gear_ratio",), {}, "gear_ratio: unknown key (known: ["),
        (("fall",), {"max_tilt_deg": "steep"}, "fall.max_tilt_deg: must be a number, got 'steep'"),
        (("fall",), {"max_tilt": 30}, "fall.max_tilt: unknown key (known: ['max_tilt_deg', 'min_base_height'])"),
        (("soles", "left", "geom"), KeyError, "soles.left.geom: missing"),
        (("soles", "left"), "L_sole", "soles.left: must be a mapping, got 'L_sole'"),
        (
            ("soles", "left", "vertex_sites", 0),
            "L_sole_nowhere",
            "soles.left.vertex_sites: 'L_sole_nowhere' is not a site",
        ),
        (("gear_ratios", "RKP"), -1, "gear_ratios.RKP: must be > 0, got -1.0"),
        (("floating_base_body",), "nobody", "floating_base_body: 'nobody' is not a body of hrp5p_like.xml"),
        (("frames",), {"chest": 3}, "frames.chest: must be a string, got 3"),
        (("initial_posture",), {"RKP": "bent"}, "initial_posture.RKP: must be a number, got 'bent'"),
    ],
)
def test_robot_file_errors_are_one_line_naming_the_key(raw, path, value, problem):
    with pytest.raises(ConfigError) as e:
        RobotDescription.from_dict(set_at(raw, path, value), source=SOURCE)
    assert str(e.value).startswith(f"robot file {SOURCE}: {problem}") and "\n" not in str(e.value), str(e.value)


def test_a_robot_files_fall_limits_default_from_their_definitions(raw):
    from hrp_qp_control.robot.description import FALL

    raw.pop("fall", None)
    desc = RobotDescription.from_dict(raw, source=SOURCE)
    assert (desc.min_base_height, desc.max_tilt_deg) == (FALL["min_base_height"].default, FALL["max_tilt_deg"].default)
    raw["fall"] = {"min_base_height": 0.3}
    assert RobotDescription.from_dict(raw, source=SOURCE).min_base_height == 0.3


def test_shipped_sim_params_load():
    p = load_sim_params()
    assert p.physics_dt == 0.001
    assert p.actuator.torque_scale == 0.9
    assert p.actuator.friction.breakaway_torque == 0.05
    assert p.contact.stiffness == 1e7


@pytest.mark.parametrize(
    "params, named",
    [
        ({"actuatr": {}}, "actuatr"),
        ({"actuator": {"friction": {"coulomb": 0.04}}}, "coulomb"),
        ({"contact": {"stifness": 1e7}}, "stifness"),
        ({"actuator.friction.viscous": 0.1}, "viscous"),  # ROS 2's flattened form
        ({"physics_dt": "fast"}, "physics_dt"),
        ({"actuator": {"enable_torque_scale": 1}}, "enable_torque_scale"),
        ({"integrator": "verlet"}, "verlet"),
    ],
)
def test_bad_sim_params_name_the_key(params, named):
    with pytest.raises(ConfigError, match=named):
        sim_params_from_dict(params)


def test_flat_and_nested_sim_params_agree():
    nested = sim_params_from_dict({"actuator": {"torque_scale": 0.8, "friction": {"coulomb_torque": 0.03}}})
    flat = sim_params_from_dict({"actuator.torque_scale": 0.8, "actuator.friction.coulomb_torque": 0.03})
    assert nested == flat
    assert nested.actuator.friction.coulomb_torque == 0.03


def test_node_keys_pass_through_checked():
    p = sim_params_from_dict({"mode": "realtime"})
    assert p.extra["mode"] == "realtime" and p.extra["rate_factor"] == 1.0
    with pytest.raises(ConfigError, match="mode: must be one of"):
        sim_params_from_dict({"mode": "fast"})
