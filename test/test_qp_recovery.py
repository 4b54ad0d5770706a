"""An infeasible episode leaves no trace: once the problem is feasible again the QP solves again,
in as few iterations per tick as before, and the robot stands."""

import numpy as np

from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.controller.config import ControllerConfig
from hrp_qp_control.robot.model import build_controller_model
from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.robot.state import RobotState
from sim_bridge.params import load_sim_params
from sim_bridge.simulator import Simulator


def test_infeasible_ticks_are_bounded_and_the_qp_recovers():
    desc = RobotDescription.load()
    sim = Simulator(desc, load_sim_params("sim_bridge.yaml"))
    cfg = ControllerConfig.load()
    cfg.failure_hold_ticks = 0  # the safe command from the first failure (the held solution: test_bounded_tick.py)
    ctrl = WholeBodyController(desc, cfg, build_controller_model(desc, 0.1, 0))

    def tick(k):
        s = sim.state()
        cmd = ctrl.step(RobotState(t=s.t, q=s.q, v=s.v, stamp=k), k * cfg.period)
        sim.step(cmd.tau, 5)
        return cmd

    s = sim.state()
    ctrl.reset(RobotState(t=s.t, q=s.q, v=s.v))
    before = [tick(k).qp_iterations for k in range(20)]
    v_max = ctrl.joint_limits.v_max.copy()
    ctrl.joint_limits.v_max = np.full(desc.nj, 1e-9)  # no joint may move: no feasible acceleration
    failing = [tick(k) for k in range(20, 25)]
    assert all(not c.ok and c.safe for c in failing)
    ctrl.joint_limits.v_max = v_max
    after = [tick(k) for k in range(25, 85)]
    assert all(c.ok for c in after)
    assert max(c.qp_iterations for c in after[5:]) <= max(before[5:]) + 1
    assert not sim.fallen()
