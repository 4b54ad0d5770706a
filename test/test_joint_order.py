"""A robot description may list its joints in another order than the model's: the controller
maps them (robot/model.py joint_map), and its commands are the same as with the model's order."""

import dataclasses

import numpy as np
import pytest

from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.controller.config import ControllerConfig
from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.robot.state import RobotState
from sim_bridge.params import load_sim_params
from sim_bridge.simulator import Simulator

pytestmark = pytest.mark.unit


def _permuted(desc: RobotDescription, perm: list[int]) -> RobotDescription:
    per_joint = ("torque_limits", "armature", "gear_ratios", "position_limits")
    fields = {f: np.asarray(getattr(desc, f))[perm] for f in per_joint if getattr(desc, f) is not None}
    return dataclasses.replace(desc, joint_names=tuple(desc.joint_names[i] for i in perm), **fields)


@pytest.mark.parametrize("contact_model", ["pyramid", "wrench"])
def test_a_description_in_another_joint_order_gives_the_same_command(contact_model):
    desc = RobotDescription.load()
    perm = list(range(desc.nj))
    perm[0], perm[1] = perm[1], perm[0]
    perm[-1], perm[-3] = perm[-3], perm[-1]
    cfg = ControllerConfig.load()
    cfg.contacts.model = contact_model
    straight, swapped = WholeBodyController(desc, cfg), WholeBodyController(_permuted(desc, perm), cfg)
    assert not swapped._state_in_model_order
    s = Simulator(desc, load_sim_params("sim_bridge.yaml")).state()  # standing, description order
    q, v = s.q, s.v + np.random.default_rng(0).uniform(-0.05, 0.05, s.v.size)
    joints_q, joints_v = np.r_[:7, 7 + np.array(perm)], np.r_[:6, 6 + np.array(perm)]
    straight.reset(RobotState(t=0.0, q=q, v=v))
    swapped.reset(RobotState(t=0.0, q=q[joints_q], v=v[joints_v]))
    for k in range(3):
        a = straight.step(RobotState(t=0.0, q=q, v=v, stamp=k), 0.005 * k)
        b = swapped.step(RobotState(t=0.0, q=q[joints_q], v=v[joints_v], stamp=k), 0.005 * k)
        assert a.ok and b.ok
        np.testing.assert_allclose(b.tau, a.tau[perm], rtol=1e-6, atol=1e-6 * np.abs(a.tau).max())
