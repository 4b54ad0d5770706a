"""The sole contact is Table II's penalty contact: it carries a shifting load without flickering.

A hard MuJoCo contact (impedance near 1) carries the load at nanometre depths, so while the CoM
moves over the other foot the unloading sole's vertices drop out and land again every few ticks
and the measured normal force chatters by hundreds of N; the QP's expected force is smooth."""

from dataclasses import replace

import numpy as np
import pytest

from hrp_qp_control.experiments.closed_loop import ClosedLoop
from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.controller.config import ControllerConfig
from hrp_qp_control.robot.model import build_controller_model
from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.experiments.scenario_runner import ScenarioHook
from sim_bridge.params import load_sim_params
from sim_bridge.simulator import Simulator


def test_impedance_reaches_the_sole_geoms():
    desc = RobotDescription.load()
    params = load_sim_params()
    sim = Simulator(desc, replace(params, contact=replace(params.contact, impedance=0.2)))
    m = sim.mj_model
    for sole in desc.soles.values():
        assert m.geom_solimp[m.geom(sole.geom).id][:2] == pytest.approx([0.2, 0.2])
    assert params.contact.impedance < 0.1  # the shipped default is the penalty end


@pytest.mark.slow
def test_weight_transfer_measured_normal_force_is_smooth():
    """lifting_feet, passivity: the CoM moves over the right foot from 3.5 s. Over 4-5 s the
    left sole's measured normal force changes smoothly tick to tick, like the QP's."""
    cfg = ControllerConfig.load("controller.yaml")
    cfg.integral.mode = "passivity"
    desc = RobotDescription.load(cfg.robot)
    ctrl = WholeBodyController(desc, cfg, build_controller_model(desc, 0.10, 0))
    loop = ClosedLoop(Simulator(desc, load_sim_params()), ctrl)
    hook = ScenarioHook(loop, "lifting_feet")
    summary = loop.run(5.0, hook=hook)
    assert not summary["fell"]
    log = loop.log
    left = log.sole_names.index("left")
    window = (log.t >= 4.0) & (log.t < 5.0)
    measured = log.wrench_measured[window, left, 2]
    expected = log.wrench_expected[window, left, 2]
    assert np.all(measured > 100.0)  # the left sole still carries load throughout
    assert np.percentile(np.abs(np.diff(measured)), 99) < 50.0  # N per tick (hard contact: ~460)
    assert np.max(np.abs(np.diff(measured))) < 5 * max(np.max(np.abs(np.diff(expected))), 10.0)
