"""contacts.model: wrench, one 6D wrench per sole: its contact wrench cone against wrenches built
from vertex forces (inside) and the faces' limits (tight), and in closed loop the QP's sole
wrenches within the cone while the tasks ask for more, and a release ramp to a zero wrench."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrp_qp_control.experiments.closed_loop import ClosedLoop
from hrp_qp_control.controller.constraints import wrench_inequalities
from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.controller.config import ControllerConfig
from hrp_qp_control.controller.reference import Constant
from hrp_qp_control.robot.description import ConfigError, RobotDescription
from sim_bridge.params import SimParams
from sim_bridge.simulator import Simulator

# An off-centre rectangle, so that a sign or min/max mix-up shows.
VERTICES = np.array([[0.14, 0.06, 0.0], [0.14, -0.08, 0.0], [-0.10, 0.06, 0.0], [-0.10, -0.08, 0.0]])
MU = 0.3


def vertex_wrench(forces):
    """The wrench about the sole origin of forces applied at the vertices."""
    return np.concatenate([forces.sum(axis=0), np.cross(VERTICES, forces).sum(axis=0)])


@settings(max_examples=200, deadline=None)
@given(fz=st.lists(st.floats(0, 1e3), min_size=4, max_size=4), t=st.lists(st.floats(-1, 1), min_size=8, max_size=8))
def test_any_vertex_forces_in_the_friction_pyramid_give_a_wrench_in_the_cone(fz, t):
    m = MU / np.sqrt(2.0)
    fz = np.array(fz)
    t = np.array(t).reshape(4, 2)
    forces = np.column_stack([t * m * fz[:, None], fz])
    w = vertex_wrench(forces)
    assert (wrench_inequalities(VERTICES, MU) @ w).max() <= 1e-9 * (1 + fz.sum())


def about_origin(w_c):
    """A wrench given about the rectangle's centre c, moved to the sole origin: tau = tau_c + c x f."""
    c = np.array([*(VERTICES[:, :2].min(axis=0) + VERTICES[:, :2].max(axis=0)) / 2.0, 0.0])
    return np.concatenate([w_c[:3], w_c[3:] + np.cross(c, w_c[:3])])


def test_the_cone_is_tight_where_the_vertex_forces_end():
    """Just inside each face the wrench is admissible, just beyond it is not (X, Y the half-lengths)."""
    C = wrench_inequalities(VERTICES, MU)
    m, fz = MU / np.sqrt(2.0), 100.0
    X, Y = (VERTICES[:, :2].max(axis=0) - VERTICES[:, :2].min(axis=0)) / 2.0
    limits = {0: m * fz, 1: m * fz, 3: Y * fz, 4: X * fz, 5: m * (X + Y) * fz}  # friction, CoP, yaw
    for k, limit in limits.items():
        for sign in (1.0, -1.0):
            for scale, admitted in ((0.999, True), (1.001, False)):
                w = np.zeros(6)
                w[2], w[k] = fz, sign * scale * limit
                assert ((C @ about_origin(w)).max() <= 0) == admitted, (k, sign, scale)
    # the yaw torque at a vertex-force extreme: all tangential forces around the centre
    m_forces = [
        np.array(
            [
                -np.sign(v[1] - 0.5 * (VERTICES[:, 1].min() + VERTICES[:, 1].max())),
                np.sign(v[0] - 0.5 * (VERTICES[:, 0].min() + VERTICES[:, 0].max())),
                0.0,
            ]
        )
        * m
        * 25.0
        + np.array([0, 0, 25.0])
        for v in VERTICES
    ]
    w = vertex_wrench(np.array(m_forces))
    assert (C @ w).max() == pytest.approx(0.0, abs=1e-9)


def test_no_normal_force_no_wrench():
    C = wrench_inequalities(VERTICES, MU)
    for k in (0, 1, 3, 4, 5):
        w = np.zeros(6)
        w[k] = 1.0
        assert (C @ w).max() > 0 and (C @ -w).max() > 0


@pytest.fixture(scope="module")
def desc():
    return RobotDescription.load()


def wrench_config():
    cfg = ControllerConfig.load()
    cfg.contacts.model = "wrench"
    return cfg


def standing(desc, cfg):
    sim = Simulator(desc, SimParams())
    ctrl = WholeBodyController(desc, cfg)
    loop = ClosedLoop(sim, ctrl)
    loop.start()
    return sim, ctrl, loop


def test_config_names_the_models():
    raw = {"contacts": {"model": "cones"}}
    with pytest.raises(ConfigError, match="contacts.model"):
        ControllerConfig.from_dict(raw)


def test_qp_wrenches_respect_the_constraints_when_tasks_ask_for_more(desc):
    cfg = wrench_config()
    sim, ctrl, loop = standing(desc, cfg)
    assert ctrl.nx == ctrl.nv + 12  # 6 per sole
    c0 = ctrl.current_value("com").pos

    def hook(t, state, c):
        if t >= 0.05:
            c.set_reference("com", Constant(pos=c0 + np.array([0.4, -0.5, 0.0])))
            c.set_reference("base", Constant(pos=state.q[:3], rot=np.diag([1.0, -1.0, -1.0])))

    loop.run(0.3, hook=hook, stop_on_fall=False)
    assert ctrl.qp_failures == 0
    cmd = ctrl.step(loop.robot_state(), 0.3)
    assert cmd.ok
    tight = 0
    for name, c in ctrl.soles.items():
        w = cmd.expected_wrenches[name]
        C = wrench_inequalities(c.vertices, cfg.contacts.friction_coefficient)
        assert w[2] >= -1e-6
        assert (C @ w).max() <= 1e-4 * max(w[2], 1.0)
        tight += (C @ w).max() > -1e-2 * w[2]  # a constraint is active: the test is not trivial
    assert tight >= 1
    log = loop.log
    assert log.wrench_expected[:, :, 2].min() >= -1e-4
    assert np.abs(log.wrench_expected[:, :, :2]).max() > 10.0  # friction was used


def test_released_sole_wrench_ramps_to_zero(desc):
    cfg = wrench_config()
    sim, ctrl, loop = standing(desc, cfg)
    rf = ctrl.current_value("right_foot").pos
    c0 = ctrl.current_value("com").pos
    release_at = 1.0
    ctrl.set_reference("com", Constant(pos=[rf[0], rf[1], c0[2]]))

    def hook(t, state, c):
        if abs(t - release_at) < 1e-9 or (t > release_at and c.contact_state("left") == "active"):
            c.set_contact("left", False)

    loop.run(release_at + cfg.contacts.release_duration + 0.3, hook=hook)
    log = loop.log
    w = log.wrench_expected[:, log.sole_names.index("left")]
    k0 = int(round(release_at / cfg.period))
    ramp = int(round(cfg.contacts.release_duration / cfg.period))
    f_start = w[k0 - 1, 2]
    assert f_start > 20.0
    assert np.all(-np.diff(w[k0 - 1 : k0 + ramp + 1, 2]) <= 1.5 * f_start / ramp)  # a ramp, no jump
    assert np.all(w[k0 + ramp :] == 0.0)  # the whole wrench, yaw torque included
    assert not sim.fallen()
