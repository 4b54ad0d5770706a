"""A tick's QP work is bounded whatever the references or the QP's feasibility (checked by
iteration counts, never by wall time): pathological references are refused before the solve,
an infeasible QP stops at proxsuite's caps, and both take the failure path (the previous solution
held for failure_hold_ticks, then the safe command)."""

import numpy as np
import pytest

from hrp_qp_control.core.controller import WholeBodyController
from hrp_qp_control.core.controller_config import ControllerConfig
from hrp_qp_control.core.model import build_controller_model
from hrp_qp_control.core.reference import Constant
from hrp_qp_control.core.robot import RobotDescription
from hrp_qp_control.core.state import RobotState
from sim_bridge.params import load_sim_params
from sim_bridge.simulator import Simulator

HOLD = 2


class Loop:
    def __init__(self, **qp):
        self.desc = RobotDescription.load()
        self.sim = Simulator(self.desc, load_sim_params("sim_bridge.yaml"))
        self.cfg = ControllerConfig.load()
        for k, v in qp.items():
            setattr(self.cfg.qp, k, v)
        self.ctrl = WholeBodyController(self.desc, self.cfg, build_controller_model(self.desc, 0.1, 0))
        self.ctrl.failure_hold_ticks = HOLD
        s = self.sim.state()
        self.ctrl.reset(RobotState(t=s.t, q=s.q, v=s.v))
        self.k = 0

    def tick(self):
        s = self.sim.state()
        cmd = self.ctrl.step(RobotState(t=s.t, q=s.q, v=s.v, stamp=self.k), self.k * self.cfg.period)
        self.sim.step(cmd.tau, 5)
        self.k += 1
        return cmd, self.ctrl.qp.outer_iterations


def pathological(ctrl, which):
    if which in ("com far", "both"):  # a CoM target 1000 km away
        ctrl.set_reference("com", Constant(pos=ctrl.current_value("com").pos + [1e6, 0.0, 0.0]))
    if which in ("gains", "both"):
        for name in ctrl.tasks:
            ctrl.set_task_gains(name, 1e12, 1e12)


def assert_failure_path(cmds, limits):
    assert all(not c.ok for c in cmds)
    assert [c.safe for c in cmds[:HOLD]] == [False] * HOLD  # the previous solution, held
    assert all(c.safe for c in cmds[HOLD:])  # then the safe command
    for c in cmds:
        assert np.all(np.isfinite(c.tau)) and np.all(np.abs(c.tau) <= limits)


@pytest.mark.parametrize("which", ["com far", "gains", "both"])
def test_pathological_references_are_refused_without_solving(which):
    loop = Loop()
    assert all(loop.tick()[0].ok for _ in range(10))
    pathological(loop.ctrl, which)
    cmds = [loop.tick() for _ in range(6)]
    for cmd, outer in cmds:
        assert cmd.qp_iterations == 0 and outer == 0
        assert "beyond qp.max_task_acceleration" in cmd.qp_status
    assert_failure_path([c for c, _ in cmds], loop.ctrl.torque_limits)


@pytest.mark.parametrize("case", ["gains unguarded", "infeasible"])
def test_a_failing_solve_stops_at_the_iteration_caps(case):
    loop = Loop(max_task_acceleration=np.inf) if case == "gains unguarded" else Loop()
    qp = loop.cfg.qp
    assert all(loop.tick()[0].ok for _ in range(10))
    if case == "infeasible":
        loop.ctrl.joint_limits.v_max = np.full(loop.desc.nj, 1e-9)  # no joint may move
    else:
        pathological(loop.ctrl, "gains")
    cmds = [loop.tick() for _ in range(8)]
    for cmd, outer in cmds:
        assert 1 <= outer <= qp.max_iter
        assert cmd.qp_iterations <= qp.max_iter * (qp.max_iter_in + 1)
    failed = [c for c, _ in cmds if not c.ok]
    assert len(failed) >= 4  # these QPs are not solved within the caps (or are infeasible)
    if case == "infeasible":
        assert_failure_path([c for c, _ in cmds], loop.ctrl.torque_limits)
        assert {c.qp_status for c, _ in cmds} <= {"proxqp_primal_infeasible", "proxqp_max_iter_reached"}


def test_the_objective_guard_is_far_from_a_legitimate_tick():
    """The guard's bound is two orders above what the bowing step asks (60 deg at kp 100)."""
    loop = Loop()
    assert all(loop.tick()[0].ok for _ in range(5))
    loop.ctrl.set_task_gains("chest", 100.0, 20.0)
    now = loop.ctrl.current_value("chest")
    c, s = np.cos(np.radians(60)), np.sin(np.radians(60))
    loop.ctrl.set_reference("chest", Constant(pos=now.pos, rot=np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]) @ now.rot))
    cmd, _ = loop.tick()
    assert cmd.ok
    worst = np.abs(loop.ctrl.stack.b[loop.ctrl.stack.weight != 0]).max()
    assert 50 < worst < loop.cfg.qp.max_task_acceleration / 50
