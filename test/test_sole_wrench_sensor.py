"""The sole wrench read-out equals an independent per-contact sum of MuJoCo's contact forces."""

import mujoco
import numpy as np
import pytest

from hrp_qp_control.robot.description import RobotDescription
from sim_bridge.params import load_sim_params
from sim_bridge.simulator import Simulator


def reference_wrenches(sim):
    """Per contact: mj_contactForce (contact frame, acting on geom2) to the world, summed about
    the sole centre, expressed in the sole frame."""
    m, d = sim.mj_model, sim.mj_data
    out = {}
    for sole in sim.desc.soles.values():
        g = m.geom(sole.geom).id
        site = m.site(sole.center_site).id
        p, R = d.site_xpos[site], d.site_xmat[site].reshape(3, 3)
        f_sum, t_sum, pressed = np.zeros(3), np.zeros(3), False
        for i in range(d.ncon):
            c = d.contact[i]
            if g not in (c.geom1, c.geom2):
                continue
            cf = np.zeros(6)
            mujoco.mj_contactForce(m, d, i, cf)
            sign = 1.0 if c.geom2 == g else -1.0
            frame = c.frame.reshape(3, 3)
            f = sign * frame.T @ cf[:3]
            f_sum += f
            t_sum += np.cross(c.pos - p, f) + sign * frame.T @ cf[3:]
            pressed |= cf[0] > 0
        out[sole.name] = (np.concatenate([R.T @ f_sum, R.T @ t_sum]), pressed)
    return out


@pytest.mark.parametrize("condim", [3, 6])
def test_sole_wrenches_match_the_per_contact_sum(condim):
    """Standing, then a limp collapse (soles partly off the floor, other bodies touching it)."""
    from dataclasses import replace

    params = load_sim_params()
    sim = Simulator(RobotDescription.load(), replace(params, contact=replace(params.contact, condim=condim)))
    limp = np.zeros(sim.desc.nj)
    seen = {"loaded": 0, "free": 0, "other_contacts": 0}
    for _ in range(250):  # 2.5 s
        sim.step(limp, 10)
        wrenches, touching = sim.sole_wrenches()
        ref = reference_wrenches(sim)
        for name, (w, pressed) in ref.items():
            assert wrenches[name] == pytest.approx(w, abs=1e-9 * max(1.0, np.abs(w).max()))
            assert touching[name] == pressed
            seen["loaded" if pressed else "free"] += 1
        sole_geoms = {sim.mj_model.geom(s.geom).id for s in sim.desc.soles.values()}
        d = sim.mj_data
        seen["other_contacts"] += any(
            {d.contact.geom1[i], d.contact.geom2[i]}.isdisjoint(sole_geoms) for i in range(d.ncon)
        )
    assert seen["loaded"] > 0 and seen["free"] > 0 and seen["other_contacts"] > 0, seen
