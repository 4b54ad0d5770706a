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
    assert not cfg.tasks and cfg.failure_hold_ticks == 5 and cfg.regularization == 1e-6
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
    assert WholeBodyController(desc, ControllerConfig.load()).failure_hold_ticks == 5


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
        ({"stale_periods": 0}, "stale_periods: must be >= 1, got 0"),
        ({"mass_error": 1.0}, "mass_error: must be < 1, got 1.0"),
    ],
)
def test_the_controller_nodes_own_parameters_are_checked_by_their_definitions(values, named):
    from hrp_qp_control.nodes.controller_node import CONTROLLER_NODE_PARAMS, NODE_PARAMS

    assert {k: p.default for k, p in NODE_PARAMS.items()} == CONTROLLER_NODE_PARAMS.defaults()
    with pytest.raises(ConfigError, match="^" + named.replace(".", r"\.").replace("[", r"\[")):
        CONTROLLER_NODE_PARAMS.read(values)


def test_what_the_nodes_share_is_defined_once():
    from hrp_qp_control.params.common import COMMON
    from hrp_qp_control.params.controller import CONTROLLER_NODE_PARAMS, CONTROLLER_PARAMS
    from sim_bridge.param_defs import SIM_BRIDGE_PARAMS

    schemas = (CONTROLLER_PARAMS, CONTROLLER_NODE_PARAMS, TASK_MANAGER_PARAMS, SIM_BRIDGE_PARAMS)
    by_name: dict = {}
    for schema in schemas:
        for p in schema.params:
            by_name.setdefault(p.name, []).append(p)
    for name, params in by_name.items():
        if name in COMMON:  # the same definition; only whether it is in a node's file is the node's
            assert all(p.default == COMMON[name].default and p.help() == COMMON[name].help() for p in params), name
    assert {n for n, ps in by_name.items() if len(ps) > 1} - set(COMMON) == {"thread_priority"}  # 50 and 40
    for name in ("robot", "control_period"):
        assert [name in s._by_name for s in (CONTROLLER_PARAMS, TASK_MANAGER_PARAMS, SIM_BRIDGE_PARAMS)] == [True] * 3
    assert all(
        n in s._by_name
        for n in ("mode", "stale_periods", "safe_damping_time")
        for s in (CONTROLLER_NODE_PARAMS, SIM_BRIDGE_PARAMS)
    )


@pytest.mark.parametrize(
    "values,named",
    [
        ({"update_period": 0.007}, "update_period: must be a positive multiple of control_period (0.005 s), got 0.007"),
        ({"control_period": 0.003}, "update_period: must be a positive multiple of control_period (0.003 s), got 0.02"),
        ({"reference_lead": 0.2025}, "reference_lead: must be a positive multiple of control_period"),
        (
            {"min_reference_interval": 0.19},
            "min_reference_interval: must be in [0, reference_lead - update_period] = [0, 0.18] s, got 0.19",
        ),
        ({"reference_period": 0.005}, "reference_period: renamed control_period"),
    ],
)
def test_rules_between_parameters_and_renamed_keys_name_the_key(values, named):
    with pytest.raises(
        ConfigError, match="^" + named.replace(".", r"\.").replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")
    ):
        TaskManagerParams.from_values(values)
    assert TaskManagerParams.from_values({"min_reference_interval": 0.18}).com_margin == 0.02  # the bound itself


def test_the_simulators_rules_and_renamed_keys():
    from sim_bridge.params import sim_params_from_dict

    assert sim_params_from_dict({"physics_dt": 0.0025}).extra["control_period"] == 0.005
    with pytest.raises(
        ConfigError,
        match=r"^sim_bridge: control_period: must be a positive multiple of physics_dt \(0\.002 s\), got 0\.005$",
    ):
        sim_params_from_dict({"physics_dt": 0.002})
    with pytest.raises(ConfigError, match="^sim_bridge: stale_damping_time: renamed safe_damping_time$"):
        sim_params_from_dict({"stale_damping_time": 0.01})


def test_a_dataclass_filled_from_the_schema_gets_its_defaults_and_must_cover_its_group():
    from dataclasses import dataclass

    from hrp_qp_control.params.schema import FROM_SCHEMA, build

    s = Schema(
        "n", "", (Param("g.a", 1.0, "a"), Param("g.b", (1.0, 2.0), "b"), Param("g.c", "x", "c"), Param("top", 3, "t"))
    )

    @dataclass
    @s.fill("g.")
    class G:
        a: float = FROM_SCHEMA
        b: list[float] = FROM_SCHEMA
        c: str = FROM_SCHEMA

    assert G() == G(1.0, [1.0, 2.0], "x") and G().b is not G().b
    assert build(G, s.read({"g.a": 2, "g.c": "y"})) == G(2.0, [1.0, 2.0], "y")
    with pytest.raises(TypeError, match=r"no field for the parameter\(s\) \['g.c'\]"):
        s.fill("g.")(
            type("H", (), {"__annotations__": {"a": "float", "b": "list[float]"}, "a": FROM_SCHEMA, "b": FROM_SCHEMA})
        )
    with pytest.raises(TypeError, match="g.a is a float, not int"):
        s.fill("g.", complete=False)(type("H", (), {"__annotations__": {"a": "int"}, "a": FROM_SCHEMA}))
    with pytest.raises(TypeError, match="no parameter 'g.d'"):
        s.fill("g.", complete=False)(type("H", (), {"__annotations__": {"d": "int"}, "d": FROM_SCHEMA}))
