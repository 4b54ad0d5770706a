"""One definition per parameter (params/schema.py): the packaged params files are generated
from the definitions (a drift fails here), the core's parameter dataclass takes its defaults from
them, values are checked against their types and bounds, and --help shows every description."""

from pathlib import Path

import pytest
import yaml

from hrp_qp_control.params.schema import Param, Schema, _scalar
from hrp_qp_control.params.files import schemas
from hrp_qp_control.robot.description import ConfigError
from hrp_qp_control.params.task_manager import TASK_MANAGER_PARAMS, TaskManagerParams
from hrp_qp_control.ros.middleware.arguments import flatten
from hrp_qp_control.ros.startup import help_text

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("file_name", sorted(schemas()))
def test_the_params_file_is_the_one_generated_from_the_definitions(file_name):
    schema = schemas()[file_name]
    text = (REPO / "config" / file_name).read_text()
    assert text == schema.params_file(), (
        f"config/{file_name} differs from its definitions: run python -m hrp_qp_control.params.files"
    )
    values = flatten(yaml.safe_load(text)[schema.node]["ros__parameters"])
    defaults = schema.file_values()
    assert values == defaults and all(type(values[k]) is type(v) for k, v in defaults.items())


def test_the_core_dataclass_takes_its_defaults_from_the_definitions():
    assert TaskManagerParams() == TaskManagerParams.from_values({})
    p = TaskManagerParams.from_values({"support.com_margin": 0.05, "limits.com.max_velocity": 0.1})
    assert p.com_margin == 0.05 and p.limits["com"].vmax == 0.1 and p.limits["com"].amax == 0.5


@pytest.mark.parametrize(
    "values,named",
    [
        ({"support.com_margn": 0.05}, "support.com_margn: unknown parameter"),
        ({"limits.com.duration": 0.0}, "limits.com.duration: must be > 0, got 0.0"),
        ({"support.release_delay": -0.1}, "support.release_delay: must be >= 0, got -0.1"),
        ({"quaternion_tolerance": "small"}, "quaternion_tolerance: must be a number, got 'small'"),
        ({"wait_for_controller": 1}, "wait_for_controller: must be true or false, got 1"),
        ({"scenario": 3}, "scenario: must be a string, got 3"),
        ({"reference_lead": float("nan")}, "reference_lead: must be finite"),
    ],
)
def test_bad_values_name_their_parameter(values, named):
    with pytest.raises(ConfigError, match="^" + named.replace(".", r"\.").replace("(", r"\(")):
        TaskManagerParams.from_values(values)


def test_choices_and_integers():
    s = Schema("n", "", (Param("mode", "a", "a mode", choices=("a", "b")), Param("count", 3, "a count", low=1)))
    assert s.read({"mode": "b", "count": 2.0}) == {"mode": "b", "count": 2}
    for values, named in (
        ({"mode": "c"}, "mode: must be one of"),
        ({"count": 2.5}, "count: must be an integer"),
        ({"count": 0}, "count: must be >= 1"),
    ):
        with pytest.raises(ConfigError, match=named):
            s.read(values)


@pytest.mark.parametrize(
    "value", [1e-07, 1e22, 1.0e7, 5e-5, 0.1, -2.5, 0.0, 7, True, False, "", "a: b", "robots/x.yaml", "1.0"]
)
def test_written_values_read_back_as_the_same_value_and_type(value):
    back = yaml.safe_load(f"k: {_scalar(value)}")["k"]
    assert back == value and type(back) is type(value)


def test_help_shows_every_description_with_unit_and_bounds():
    text = help_text(
        "task_manager",
        "",
        "task_manager.yaml",
        "task_manager",
        {},
        {p.name: p.help() for p in TASK_MANAGER_PARAMS.params},
    )
    for p in TASK_MANAGER_PARAMS.params:
        assert not p.in_file or p.help() in text, p.name
    assert "[m/s^2, > 0]" in text and "[s, >= 0]" in text


def test_the_controller_config_takes_its_defaults_from_the_definitions():
    from hrp_qp_control.controller import constraints
    from hrp_qp_control.controller.config import ContactConfig, ControllerConfig, LimitConfig
    from hrp_qp_control.params.controller import CONTACT_MODELS, CONTROLLER_PARAMS, PACKAGED_TASKS
    from hrp_qp_control.controller.integral import IntegralSettings
    from hrp_qp_control.controller.qp.solver import QPSettings

    cfg = ControllerConfig.from_dict({})
    assert (cfg.qp, cfg.integral, cfg.contacts, cfg.limits) == (
        QPSettings(),
        IntegralSettings(),
        ContactConfig(),
        LimitConfig(),
    )
    assert not cfg.tasks and cfg.failure_hold_ticks == 0 and cfg.regularization == 1e-6
    assert cfg.contacts.soles == ["left", "right"] and ControllerConfig.defaults().contacts.soles == []
    packaged = ControllerConfig.load()
    assert list(packaged.tasks) == list(PACKAGED_TASKS)
    packaged.tasks, packaged.source = {}, ""
    assert packaged == cfg
    assert CONTACT_MODELS == constraints.CONTACT_MODELS
    assert CONTROLLER_PARAMS["contacts.kp"].value is not CONTROLLER_PARAMS["contacts.kp"].value  # a fresh list


@pytest.mark.parametrize(
    "values,named",
    [
        ({"constraints.torque_limit_fraction": 1.5}, "constraints.torque_limit_fraction: must be <= 1, got 1.5"),
        ({"contacts": {"kp": [1.0, -1.0, 0.0, 0.0, 0.0, 0.0]}}, "contacts.kp: entries must be >= 0, got -1.0"),
        ({"contacts.soles": "left"}, "contacts.soles: needs a list of names, got 'left'"),
        ({"qp.max_iter": 2.5}, "qp.max_iter: must be an integer, got 2.5"),
        ({"failure_hold_ticks": -1}, "failure_hold_ticks: must be >= 0, got -1"),
        ({"integral": {"passivity": {"lambda": 0}}}, "integral.passivity.lambda: must be > 0, got 0.0"),
        ({"qp": 3}, "qp: unknown parameter"),
    ],
)
def test_bad_controller_values_name_their_parameter(values, named):
    from hrp_qp_control.controller.config import ControllerConfig

    with pytest.raises(ConfigError, match="^controller config: " + named.replace(".", r"\.").replace("[", r"\[")):
        ControllerConfig.from_dict(values)


def test_the_controller_takes_failure_hold_ticks_from_its_config(desc):
    from hrp_qp_control.controller.controller import WholeBodyController
    from hrp_qp_control.controller.config import ControllerConfig

    cfg = ControllerConfig.from_dict({"failure_hold_ticks": 3})
    assert WholeBodyController(desc, cfg).failure_hold_ticks == 3
    assert WholeBodyController(desc, ControllerConfig.load()).failure_hold_ticks == 0


def test_controller_help_shows_every_description():
    from hrp_qp_control.params.controller import CONTROLLER_PARAMS, TASK_FIELDS, descriptions, task_fields_help

    text = help_text("controller", "", "controller.yaml", "controller", {}, descriptions(), task_fields_help())
    for p in CONTROLLER_PARAMS.params:
        assert not p.in_file or p.help() in text, p.name
    for p in TASK_FIELDS:
        assert f"  {p.name:<8}  {p.help()}" in text, p.name
    assert "tasks.com.mask" in text and "[6 numbers >= 0]" in text


@pytest.mark.parametrize(
    "values,named",
    [
        ({"mode": "fast"}, "mode: must be one of ['lockstep', 'realtime'], got 'fast'"),
        ({"qp_hold_ticks": -1}, "qp_hold_ticks: must be >= 0, got -1"),
        ({"stale_periods": 0}, "stale_periods: must be >= 1, got 0"),
        ({"mass_error": 1.0}, "mass_error: must be < 1, got 1.0"),
    ],
)
def test_the_controller_nodes_own_parameters_are_checked_by_their_definitions(values, named):
    from hrp_qp_control.nodes.controller_node import CONTROLLER_NODE_PARAMS, NODE_PARAMS

    assert {k: p.default for k, p in NODE_PARAMS.items()} == CONTROLLER_NODE_PARAMS.defaults()
    with pytest.raises(ConfigError, match="^" + named.replace(".", r"\.").replace("[", r"\[")):
        CONTROLLER_NODE_PARAMS.read(values)
