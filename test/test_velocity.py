"""The controller's velocity by finite differences (robot/velocity.py): exact on the Lie group, used
by the in-process closed loop and by the controller node over DDS."""

import numpy as np
import pinocchio as pin
import pytest

from hrp_qp_control.cli.launch import node_commands
from hrp_qp_control.experiments.closed_loop import ClosedLoop
from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.controller.config import ControllerConfig
from hrp_qp_control.robot.model import build_controller_model
from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.robot.state import RobotState
from hrp_qp_control.robot.velocity import FiniteDifferenceVelocity, velocity_source
from sim_bridge.params import load_sim_params
from sim_bridge.simulator import Simulator

from launch_fixtures import Bringup


@pytest.fixture(scope="module")
def model():
    return build_controller_model(RobotDescription.load(), 0.0)


def test_backward_difference_inverts_integration_on_the_lie_group(model):
    """q1 = q0 (+) v T (pinocchio's exp on the free flyer's SE(3)): the difference over T is v,
    base rotation included, to rounding; a plain subtraction of the quaternions would not be."""
    rng = np.random.default_rng(3)
    q0 = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
    v = rng.normal(size=model.nv)
    v[3:6] *= 3.0  # a fast base rotation: 3 rad/s per axis
    T = 0.005
    q1 = pin.integrate(model, q0, v * T)
    fd = FiniteDifferenceVelocity(model)
    first = fd(RobotState(t=1.0, q=q0, v=np.full(model.nv, 9.0)))
    assert np.array_equal(first.v, np.zeros(model.nv))  # nothing to difference: at rest
    second = fd(RobotState(t=1.0 + T, q=q1, v=np.full(model.nv, 9.0)))
    np.testing.assert_allclose(second.v, v, atol=1e-9)
    naive = (q1[:3] - q0[:3]) / T
    assert np.abs(naive - v[:3]).max() > 1e-3  # world vs body frame: the Lie group matters
    # a stamp that goes back is a new timeline: at rest again, then differences from there
    again = fd(RobotState(t=0.0, q=q1, v=v))
    assert np.array_equal(again.v, np.zeros(model.nv))


def test_unknown_velocity_source_is_one_clear_error(model):
    with pytest.raises(ValueError, match="velocity source must be one of measured, finite_difference"):
        velocity_source("kalman", model)


def test_closed_loop_feeds_the_controller_the_differenced_velocity():
    cfg = ControllerConfig.load("controller.yaml")
    desc = RobotDescription.load(cfg.robot)
    ctrl = WholeBodyController(desc, cfg, build_controller_model(desc, 0.10, 0))
    loop = ClosedLoop(Simulator(desc, load_sim_params()), ctrl, velocity="finite_difference")
    summary = loop.run(0.5)
    assert summary["completed"] and summary["qp_failures"] == 0
    log, m = loop.log, ctrl.dyn.model
    assert np.array_equal(log.v[0], np.zeros(m.nv))
    for k in (1, 50, log.n - 1):
        np.testing.assert_allclose(log.v[k], pin.difference(m, log.q[k - 1], log.q[k]) / ctrl.period, atol=1e-12)
    # and it approximates the simulator's velocity: the robot stands still, both near zero
    true_v = loop.sim.state().v
    assert np.abs(log.v[-1] - true_v).max() < 0.05


def _bringup(velocity: str):
    b = Bringup(
        node_commands(extra={"sim_bridge": ["-p", "max_sim_time:=1.0"], "controller": ["-p", f"velocity:={velocity}"]}),
        commands_topic=True,
    ).start()
    codes = b.run_to_end("sim_bridge", 120.0)
    assert codes == {"task_manager": 0, "controller": 0, "sim_bridge": 0}, b.log_text()
    return b.seen


@pytest.mark.integration
def test_controller_node_option_finite_difference():
    fd, measured = _bringup("finite_difference"), _bringup("measured")
    assert {d["velocity"] for d in fd.diagnostics if "integral_mode" in d} == {"finite_difference"}
    assert {d["velocity"] for d in measured.diagnostics if "integral_mode" in d} == {"measured"}
    common = sorted(set(fd.commands) & set(measured.commands))
    assert len(common) > 150  # most of the second's 200 ticks
    # the same run but for alpha: the commands differ (the first tick already: alpha = 0 there)
    assert any(not np.array_equal(fd.commands[s], measured.commands[s]) for s in common)
    z = np.array([fd.odom[s][0][2] for s in sorted(fd.odom)])
    assert z.min() > 0.7  # stands
