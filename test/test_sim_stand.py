"""The simulated robot stands in half-sitting under a joint PD hold with the paper's full
disturbance model; the controller's model carries the paper's link-mass errors; falls are seen."""

import mujoco
import numpy as np
import pytest

from hrp_qp_control.robot.model import build_controller_model, joint_map, link_masses
from sim_bridge.params import load_sim_params
from sim_bridge.pd_hold import JointPDHold
from sim_bridge.simulator import Simulator

CONTROL_STEPS = 5  # 5 ms control period over 1 ms physics


def standing(desc, seed=0):
    sim = Simulator(desc, load_sim_params())
    model = build_controller_model(desc, mass_error=0.10, seed=seed)
    hold = JointPDHold(model, joint_map(desc, model), sim.state().q[7:], desc.torque_limits)
    return sim, hold


def run(sim, hold, duration, on_tick=None):
    for _ in range(int(round(duration / (CONTROL_STEPS * sim.physics_dt)))):
        s = sim.state()
        sim.step(hold(s.q, s.v), CONTROL_STEPS)
        if on_tick:
            on_tick(sim)


@pytest.mark.slow
def test_stands_10s_with_full_disturbances(desc):
    sim, hold = standing(desc)
    s0 = sim.state()
    fell_at = []
    run(sim, hold, 10.0, lambda sim: sim.fallen() and fell_at.append(sim.state().t))
    s = sim.state()
    assert s.t == pytest.approx(10.0)
    assert not fell_at
    assert abs(s.q[2] - s0.q[2]) < 5e-3
    assert np.max(np.abs(s.q[7:] - s0.q[7:])) < 0.05
    assert all(s.sole_contacts.values())

    # Statics: the measured sole wrenches carry the weight, with no net moment about the CoM.
    m, d = sim.mj_model, sim.mj_data
    weight = float(np.sum(m.body_mass)) * -m.opt.gravity[2]
    force, moment = np.zeros(3), np.zeros(3)
    for sole in desc.soles.values():
        site = m.site(sole.center_site).id
        R = d.site_xmat[site].reshape(3, 3)
        f, tq = R @ s.sole_wrenches[sole.name][:3], R @ s.sole_wrenches[sole.name][3:]
        force += f
        moment += np.cross(d.site_xpos[site] - d.subtree_com[0], f) + tq
    assert force == pytest.approx([0.0, 0.0, weight], abs=1e-3 * weight)
    assert np.linalg.norm(moment) < 1.0  # N m, against ~500 N m of weight moment about the soles


def test_perturbed_masses_within_10_percent_and_reproducible(desc):
    exact = link_masses(build_controller_model(desc, mass_error=0.0))
    a = link_masses(build_controller_model(desc, mass_error=0.10, seed=0))
    b = link_masses(build_controller_model(desc, mass_error=0.10, seed=0))
    c = link_masses(build_controller_model(desc, mass_error=0.10, seed=1))
    assert np.array_equal(a, b)
    ratio = a / exact
    assert np.all(np.abs(ratio - 1) <= 0.10)
    assert np.all(ratio != 1.0)
    assert not np.array_equal(a, c)
    assert np.array_equal(link_masses(build_controller_model(desc, mass_error=0.10, seed=None)), exact)
    # the sim's masses are the exact model's
    m = mujoco.MjModel.from_xml_path(str(desc.model_path))
    assert np.sum(exact) == pytest.approx(np.sum(m.body_mass), abs=1e-9)


def test_perturbed_inertia_scales_with_mass_and_keeps_the_com(desc):
    exact = build_controller_model(desc, mass_error=0.0)
    pert = build_controller_model(desc, mass_error=0.10, seed=0)
    for i in range(1, exact.njoints):
        k = pert.inertias[i].mass / exact.inertias[i].mass
        assert np.allclose(pert.inertias[i].inertia, k * exact.inertias[i].inertia)
        assert np.allclose(pert.inertias[i].lever, exact.inertias[i].lever)
    assert np.array_equal(pert.armature, exact.armature)


def test_fallen_detects_a_push(desc):
    sim, hold = standing(desc)
    run(sim, hold, 0.2)
    assert not sim.fallen()
    base = sim.mj_model.body(desc.floating_base_body).id
    sim.mj_data.xfrc_applied[base, 0] = 1500.0  # N, forward, for 0.2 s
    run(sim, hold, 0.2)
    sim.mj_data.xfrc_applied[base] = 0.0
    run(sim, hold, 2.0)
    assert sim.fallen()


def test_fallen_detects_a_limp_collapse(desc):
    sim = Simulator(desc, load_sim_params())
    assert not sim.fallen()
    limp = np.zeros(desc.nj)
    for _ in range(400):  # 2 s
        sim.step(limp, CONTROL_STEPS)
    assert sim.state().q[2] < desc.min_base_height
    assert sim.fallen()


def test_fallen_detects_tilt(desc):
    sim = Simulator(desc, load_sim_params())
    tilt = np.deg2rad(desc.max_tilt_deg + 5)
    qpos = sim.mj_data.qpos
    qpos[3:7] = [np.cos(tilt / 2), np.sin(tilt / 2), 0.0, 0.0]  # about x, base kept high
    assert sim.fallen()
    tilt = np.deg2rad(desc.max_tilt_deg - 5)
    qpos[3:7] = [np.cos(tilt / 2), 0.0, np.sin(tilt / 2), 0.0]
    assert not sim.fallen()


def test_contact_parameters_reach_the_model(desc):
    """Table II per vertex, mass-normalised: k = K / (M / 8); damping raised to critical;
    the stiffness cap applies once the time constant would fall under min_timeconst_steps."""
    from dataclasses import replace

    params = load_sim_params()
    sim = Simulator(desc, params)
    m = sim.mj_model
    k = 1e7 / (float(np.sum(m.body_mass)) / 8)
    assert sim.contact_solref == pytest.approx([-k, -2 * np.sqrt(k)])
    for sole in desc.soles.values():
        g = m.geom(sole.geom).id
        assert np.array_equal(m.geom_solref[g], sim.contact_solref)
        assert m.geom_friction[g, 0] == 0.4
    assert m.geom_friction[m.geom("floor").id, 0] == 0.4
    coarse = Simulator(desc, replace(params, physics_dt=0.002))
    assert coarse.contact_solref[0] == pytest.approx(-1 / 0.002**2)
