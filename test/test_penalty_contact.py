"""Table II's contact (contact.model table2): a loaded sole read as depth against force.

A rigid 'sole' (a free box with four vertex sites, Table II's contact at each) is loaded by its
weight. Its static depth at two loads gives the stiffness per vertex; its free vertical oscillation
after being set down at zero depth gives the damping (logarithmic decrement) and, independently,
the stiffness again (frequency). Then friction: kinetic deceleration, and creep below the
stick-slip threshold under a push below the static limit. Last, the same measurements on the
robot's own sole at the `table2` set-up's physics step and integrator, within 5 %."""

from dataclasses import replace
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from hrp_qp_control.robot.description import ConfigError, RobotDescription
from sim_bridge.params import ContactParams, load_sim_params, sim_params_from_dict
from sim_bridge.penalty_contact import PenaltyContact
from sim_bridge.simulator import INTEGRATORS, Simulator

G = 9.81
HALF = (0.12, 0.07, 0.015)  # the box half sizes; its vertex sites sit at the bottom face's corners
MJCF = """
<mujoco>
  <option timestep="{dt}" gravity="0 0 -9.81" integrator="{integrator}"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05"/>
    <body name="foot" pos="0 0 {z0}">
      <freejoint/>
      <geom name="sole" type="box" size="{hx} {hy} {hz}" mass="{mass}"/>
      <site name="fl" pos="{hx} {hy} -{hz}"/> <site name="fr" pos="{hx} -{hy} -{hz}"/>
      <site name="bl" pos="-{hx} {hy} -{hz}"/> <site name="br" pos="-{hx} -{hy} -{hz}"/>
    </body>
  </worldbody>
</mujoco>"""
TABLE_II = ContactParams(model="table2")  # 1e7 N/m, 1e3 N s/m, friction 0.4 / 0.3, threshold 1 mm/s


class LoadedSole:
    def __init__(self, mass: float, dt: float = 2e-4, params: ContactParams = TABLE_II, integrator: str = "Euler"):
        hx, hy, hz = HALF
        xml = MJCF.format(dt=dt, z0=hz, hx=hx, hy=hy, hz=hz, mass=mass, integrator=integrator)
        self.m = mujoco.MjModel.from_xml_string(xml)
        self.d = mujoco.MjData(self.m)
        self.mass = mass
        desc = SimpleNamespace(soles={"sole": SimpleNamespace(vertex_sites=["fl", "fr", "bl", "br"])})
        self.contact = PenaltyContact(self.m, desc, params, {"sole": self.m.geom("sole").id})
        mujoco.mj_forward(self.m, self.d)

    def step(self, n: int = 1, push=(0.0, 0.0)) -> None:
        for _ in range(n):
            mujoco.mj_step1(self.m, self.d)
            self.contact.apply(self.m, self.d)
            self.d.xfrc_applied[self.m.body("foot").id, :2] += push
            mujoco.mj_step2(self.m, self.d)

    def depth(self) -> float:
        return HALF[2] - float(self.d.qpos[2])  # of the bottom face below the floor

    def trace(self, seconds: float) -> np.ndarray:
        out = []
        for _ in range(int(round(seconds / self.m.opt.timestep))):
            self.step()
            out.append(self.depth())
        return np.array(out)


def test_the_sole_leaves_mujoco_collision():
    sole = LoadedSole(50.0)
    assert sole.m.geom("sole").contype == 0 and sole.m.geom("sole").conaffinity == 0
    sole.step(100)
    assert sole.d.ncon == 0 and sole.contact.force[:, 2].sum() > 0  # ours carries it, MuJoCo's does not


def test_static_stiffness_per_vertex_is_table_ii():
    """Depth at rest under two loads: the force per vertex (weight / 4) against the depth."""
    depths, forces = [], []
    for mass in (50.0, 100.0):
        sole = LoadedSole(mass)
        sole.step(int(0.5 / sole.m.opt.timestep))  # damping ratio 0.03-0.05: settled within 0.5 s
        assert np.allclose(sole.contact.depth, sole.contact.depth[0], rtol=1e-6)  # level: all four alike
        depths.append(sole.depth())
        forces.append(mass * G / 4)
        # the floor carries the weight
        assert sole.contact.force[:, 2].sum() == pytest.approx(mass * G, rel=1e-3)
    k = (forces[1] - forces[0]) / (depths[1] - depths[0])
    assert k == pytest.approx(1.0e7, rel=0.2)
    assert forces[1] / depths[1] == pytest.approx(1.0e7, rel=0.2)  # a spring from zero depth: no offset
    print(
        f"static stiffness per vertex: {k:.4g} N/m (Table II 1e7); depth at {forces[1]:.0f} N: {1e6 * depths[1]:.1f} um"
    )


def test_damping_per_vertex_is_table_ii():
    """Set down at zero depth, the sole rings about its rest depth; the decay of its peaks gives the
    damping ratio, their spacing the frequency, each vertex carrying a quarter of the mass."""
    sole = LoadedSole(100.0)
    z = sole.trace(0.4)
    dt = sole.m.opt.timestep
    x = z - z[-int(0.1 / dt) :].mean()  # about the rest depth (the ringing is down to ~1e-4 by then)
    peaks = [i for i in range(1, len(x) - 1) if x[i] > x[i - 1] and x[i] >= x[i + 1] and x[i] > 0]
    assert len(peaks) >= 5
    amp = x[peaks[:5]]
    delta = np.mean(np.log(amp[:-1] / amp[1:]))
    zeta = delta / np.sqrt(4 * np.pi**2 + delta**2)
    omega_d = 2 * np.pi / (np.mean(np.diff(peaks[:5])) * dt)
    omega_n = omega_d / np.sqrt(1 - zeta**2)
    m_vertex = sole.mass / 4
    k, b = m_vertex * omega_n**2, 2 * zeta * omega_n * m_vertex
    assert k == pytest.approx(1.0e7, rel=0.2)
    assert b == pytest.approx(1.0e3, rel=0.2)
    print(
        f"from the ringing: stiffness {k:.4g} N/m, damping {b:.4g} N s/m per vertex (Table II 1e7, 1e3); "
        f"damping ratio {zeta:.4f}"
    )


def _settled(mass=100.0):
    sole = LoadedSole(mass)
    sole.step(int(0.5 / sole.m.opt.timestep))
    return sole


def test_kinetic_friction_decelerates_a_sliding_sole_at_mu_k_g():
    sole = _settled()
    sole.d.qvel[0] = 0.5  # m/s, far above the stick-slip threshold
    sole.step(int(0.1 / sole.m.opt.timestep))
    decel = (0.5 - sole.d.qvel[0]) / 0.1
    assert decel == pytest.approx(0.3 * G, rel=0.02)  # kinetic 0.3, not static 0.4


def test_below_the_static_limit_the_sole_creeps_below_the_threshold_above_it_slides():
    weight = 100.0 * G
    sole = _settled()
    sole.step(int(0.5 / sole.m.opt.timestep), push=(0.2 * weight, 0.0))  # half the static limit
    creep = sole.d.qvel[0]
    assert 0 < creep < 1e-3  # stuck, in the continuous model's sense: slipping below 1 mm/s
    assert creep == pytest.approx(1e-3 * 0.2 / 0.4, rel=0.05)  # mu_s s / v_th = push / weight
    sole = _settled()
    sole.step(int(0.2 / sole.m.opt.timestep), push=(0.45 * weight, 0.0))  # above mu_s = 0.4
    assert sole.d.qvel[0] > 0.2  # slides: (0.45 - 0.3) g over 0.2 s, less the start


def test_contact_model_is_selected_by_name_and_today_s_stays():
    desc = RobotDescription.load()
    params = load_sim_params()
    assert params.contact.model == "mujoco_soft" and Simulator(desc, params).penalty is None
    sim = Simulator(desc, replace(params, physics_dt=0.0005, contact=replace(params.contact, model="table2")))
    assert sim.penalty is not None
    for sole in desc.soles.values():
        assert sim.mj_model.geom(sole.geom).contype == 0
    # the read-out is the sum of the vertex forces (at the keyframe the soles sit within 0.1 um of the floor)
    assert np.all(sim.penalty.depth < 1e-7)
    wrenches, _ = sim.sole_wrenches()
    assert sum(w[2] for w in wrenches.values()) == pytest.approx(sim.penalty.force[:, 2].sum())
    with pytest.raises(ConfigError, match=r"contact.model: must be one of \['mujoco_soft', 'table2'\], got 'hard'"):
        sim_params_from_dict({"contact": {"model": "hard"}})
    with pytest.raises(
        ConfigError,
        match=r"^sim_bridge: contact.kinetic_friction: must be in \(0, contact.friction\] = \(0, 0.4\], got 0.5$",
    ):
        sim_params_from_dict({"contact": {"model": "table2", "kinetic_friction": 0.5}})


# The robot's own sole: its vertex sites where the robot's model puts them (the foot body's frame),
# on a rigid body whose centre of mass is over their centroid, loaded by half the robot's weight (a
# sole standing in double support) or all of it (single support); the `table2` set-up's step and
# the simulator's integrator. Its rotational inertia is large: with a small one (2 kg m^2) the
# vertices' slip couples into pitch, the stick-slip friction's viscous slope (mu_s Fn / v_th, applied
# explicitly) then exceeds its stability limit at 0.5 ms on this free body and it dithers at the
# step rate; this test reads the normal direction.
ROBOT_SOLE = """
<mujoco>
  <option timestep="{dt}" gravity="0 0 -9.81"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05"/>
    <body name="foot" pos="0 0 {z0}">
      <freejoint/>
      <inertial pos="{cx} {cy} {cz}" mass="{mass}" diaginertia="50 50 50"/>
      <geom name="sole" type="box" size="0.01 0.01 0.01" pos="{cx} {cy} {cz}" mass="0"/>
      {sites}
    </body>
  </worldbody>
</mujoco>"""


def robot_sole(load_kg: float):
    from hrp_qp_control.experiments.setups import SETUPS

    desc = RobotDescription.load()
    robot = mujoco.MjModel.from_xml_path(str(desc.model_path))
    sole = desc.soles["left"]
    pos = np.array([robot.site_pos[robot.site(v).id] for v in sole.vertex_sites])
    assert len({robot.site_bodyid[robot.site(v).id] for v in sole.vertex_sites}) == 1  # one rigid foot
    c = pos.mean(axis=0)
    sites = " ".join(f'<site name="{v}" pos="{p[0]} {p[1]} {p[2]}"/>' for v, p in zip(sole.vertex_sites, pos))
    params = load_sim_params()
    dt = SETUPS["table2"].physics_dt
    m = mujoco.MjModel.from_xml_string(
        ROBOT_SOLE.format(dt=dt, z0=-c[2], cx=c[0], cy=c[1], cz=0.0, mass=load_kg, sites=sites)
    )
    m.opt.integrator = INTEGRATORS[params.integrator]
    d = mujoco.MjData(m)
    loose = SimpleNamespace(soles={"left": SimpleNamespace(vertex_sites=list(sole.vertex_sites))})
    contact = PenaltyContact(m, loose, replace(params.contact, model="table2"), {"left": m.geom("sole").id})
    mujoco.mj_forward(m, d)
    return m, d, contact, desc.mass, -c[2]


def _ring(load_kg: float, seconds: float):
    """Depth of the sole's vertices (their mean) below the floor, each physics step from being set
    down at zero depth at rest."""
    m, d, contact, mass, z0 = robot_sole(load_kg)
    out = []
    for _ in range(int(round(seconds / m.opt.timestep))):
        mujoco.mj_step1(m, d)
        contact.apply(m, d)
        mujoco.mj_step2(m, d)
        out.append(z0 - float(d.qpos[2]))
    return np.array(out), m, contact, mass


def test_table_ii_stiffness_and_damping_on_the_robot_sole_at_the_set_up_step():
    """Static: depth at rest under half and all of the robot's weight. Dynamic: the vertical ringing
    under half of it (frequency and logarithmic decrement), each vertex carrying a quarter."""
    robot_mass = RobotDescription.load().mass
    depths, forces = [], []
    for load in (robot_mass / 2, robot_mass):
        z, m, contact, _ = _ring(load, 0.6)
        rest = z[-1]
        assert np.ptp(z[-200:]) < 1e-3 * rest  # settled: damping ratio ~0.04
        assert np.allclose(contact.depth, contact.depth[0], rtol=1e-3)  # level: all four alike
        assert np.abs(contact.force[:, :2]).max() < 1e-3 * contact.force[:, 2].max()  # no slip
        depths.append(rest)
        forces.append(load * G / 4)
    k_static = (forces[1] - forces[0]) / (depths[1] - depths[0])
    assert k_static == pytest.approx(TABLE_II.stiffness, rel=0.05)
    z, m, _, _ = _ring(robot_mass / 2, 0.3)
    dt = m.opt.timestep
    x = z - z[-int(0.05 / dt) :].mean()
    peaks = [i for i in range(1, len(x) - 1) if x[i] > x[i - 1] and x[i] >= x[i + 1] and x[i] > 0]
    assert len(peaks) >= 6
    amp = x[peaks[:6]]
    delta = np.mean(np.log(amp[:-1] / amp[1:]))
    zeta = delta / np.sqrt(4 * np.pi**2 + delta**2)

    # the period from the first to the sixth peak, each peak placed by a parabola through its samples
    def vertex(i):
        a, b, c = x[i - 1], x[i], x[i + 1]
        return i + 0.5 * (a - c) / (a - 2 * b + c)

    period = (vertex(peaks[5]) - vertex(peaks[0])) / 5 * dt
    omega_n = 2 * np.pi / period / np.sqrt(1 - zeta**2)
    m_vertex = robot_mass / 2 / 4
    k, b = m_vertex * omega_n**2, 2 * zeta * omega_n * m_vertex
    print(
        f"robot sole at {1e3 * dt:g} ms: static {k_static:.4g} N/m, from the ringing {k:.4g} N/m and "
        f"{b:.4g} N s/m per vertex (Table II 1e7, 1e3), damping ratio {zeta:.4f}"
    )
    assert k == pytest.approx(TABLE_II.stiffness, rel=0.05)
    assert b == pytest.approx(TABLE_II.damping, rel=0.05)
