"""The controller params file: defaults of Tables III/IV load, ROS-compatible types only, and
every invalid entry fails at start-up with a message naming its dotted key."""

import copy

import pytest
import yaml

from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.controller.config import ControllerConfig
from hrp_qp_control.robot.description import ConfigError, RobotDescription
from hrp_qp_control.runtime.resources import config_path


@pytest.fixture(scope="module")
def raw():
    with open(config_path("controller.yaml")) as f:
        return yaml.safe_load(f)


def leaves(d, prefix=""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from leaves(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def test_defaults_are_the_papers_tables(raw):
    cfg = ControllerConfig.from_dict(raw)
    assert cfg.period == 0.005 and cfg.regularization == 1e-6
    assert cfg.integral.lambda_passivity == 200.0 and cfg.integral.lambda_decoupled == 30.0
    assert cfg.integral.aware_passivity and not cfg.integral.aware_decoupled
    assert cfg.contacts.friction_coefficient < 0.4
    assert cfg.contacts.kp == [0.0, 0.0, 0.0, 100.0, 100.0, 0.0]
    assert cfg.contacts.kv == [200.0] * 6
    t = cfg.tasks
    assert (t["posture"].weight, t["com"].weight, t["base"].weight, t["chest"].weight) == (10.0, 1000.0, 200.0, 500.0)
    assert t["com"].mask == [1.0, 1.0, 0.0]
    assert t["base"].mask == [0.0, 0.0, 5.0, 2.0, 2.0, 2.0]
    assert t["chest"].mask == [0.0, 0.0, 0.0, 1.0, 1.0, 1.0]
    assert t["right_hand"].weight == t["left_hand"].weight == 100.0
    assert t["right_foot"].weight == t["left_foot"].weight == 500.0
    assert t["right_foot"].sole == "right" and t["left_foot"].sole == "left"


def test_only_ros_parameter_types(raw):
    for key, v in leaves(raw["controller"]["ros__parameters"]):
        if isinstance(v, list):
            assert v and len({type(x) for x in v}) == 1, key
            v = v[0]
        assert isinstance(v, (bool, int, float, str)), key


@pytest.mark.parametrize(
    "path,value,named",
    [
        (("tasks", "com", "weight"), "heavy", "tasks.com.weight"),
        (("tasks", "com", "mask"), [1.0, 1.0], "tasks.com.mask"),
        (("tasks", "chest", "type"), "spline", "tasks.chest.type"),
        (("tasks", "chest", "wieght"), 1.0, "tasks.chest.wieght"),
        (("integral", "mode"), "integral", "integral.mode"),
        (("integral", "passivity", "lambda"), -1.0, "integral.passivity.lambda"),
        (("integral", "decoupled", "aware"), "yes", "integral.decoupled.aware"),
        (("contacts", "kp"), [1.0, 2.0, 3.0], "contacts.kp"),
        (("qp", "regularization"), 0.0, "qp.regularization"),
        (("control_period",), "fast", "control_period"),
        (("period",), 0.005, "period: renamed control_period"),
        (("unknown_section",), 1, "unknown_section"),
    ],
)
def test_bad_values_name_their_key(raw, path, value, named):
    bad = copy.deepcopy(raw)
    node = bad["controller"]["ros__parameters"]
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    with pytest.raises(ConfigError, match=named.replace(".", r"\.")):
        ControllerConfig.from_dict(bad)


def test_names_unknown_to_the_robot_fail_at_construction(raw):
    desc = RobotDescription.load()
    bad = copy.deepcopy(raw)
    bad["controller"]["ros__parameters"]["tasks"]["chest"]["frame"] = "no_such_link"
    with pytest.raises(ConfigError, match=r"tasks\.chest\.frame"):
        WholeBodyController(desc, bad)
    bad = copy.deepcopy(raw)
    bad["controller"]["ros__parameters"]["contacts"]["soles"] = ["left", "middle"]
    with pytest.raises(ConfigError, match=r"contacts\.soles"):
        WholeBodyController(desc, bad)


def test_bare_ros_parameters_mapping_is_accepted(raw):
    a = ControllerConfig.from_dict(raw)
    b = ControllerConfig.from_dict(raw["controller"]["ros__parameters"])
    assert a == b


def test_flat_dotted_ros_names_are_accepted(raw):
    params = raw["controller"]["ros__parameters"]
    flat = dict(leaves(params))
    assert "integral.passivity.lambda" in flat and "tasks.com.mask" in flat
    assert ControllerConfig.from_dict(flat) == ControllerConfig.from_dict(params)


def test_each_controller_keeps_its_own_copy_of_the_config(desc):
    cfg = ControllerConfig.load()
    pristine = copy.deepcopy(cfg)
    a = WholeBodyController(desc, cfg)
    a.set_integral_lambda(50.0, "passivity")
    a.set_mode("decoupled")
    a.set_integral_lambda(7.0)
    a.set_task_weight("com", 1.0)
    a.set_task_gains("com", 1.0, 2.0)
    b = WholeBodyController(desc, cfg)
    assert cfg == pristine
    assert a.integral.settings.lambda_passivity == 50.0 and a.integral.settings.lambda_decoupled == 7.0
    assert b.integral.settings.lambda_passivity == pristine.integral.lambda_passivity == 200.0
    assert b.integral.settings.lambda_decoupled == 30.0 and b.mode == "passivity"
    com = b.tasks["com"]
    assert com.weight == 1000.0 and (com.kp, com.kv) != (1.0, 2.0)
