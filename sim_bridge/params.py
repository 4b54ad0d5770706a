"""Simulator parameters: the dataclasses the simulator reads, built from the `sim_bridge`
ros__parameters (checked against their definitions, sim_bridge/param_defs.py)."""

from __future__ import annotations

from dataclasses import dataclass, field

from hrp_qp_control.params.errors import ConfigError, load_yaml
from hrp_qp_control.params.schema import FROM_SCHEMA, build
from hrp_qp_control.runtime.resources import config_path

from .actuator import ActuatorParams, FrictionParams
from .param_defs import SIM_BRIDGE_PARAMS
from .sensors import EncoderParams, ImuParams


@dataclass(frozen=True)
@SIM_BRIDGE_PARAMS.fill("contact.")
class ContactParams:
    """Foot-floor contact: `model` mujoco_soft (MuJoCo's soft contact, see `contact_solref`) or
    table2 (Table II's per-vertex penalty contact, sim_bridge/penalty_contact.py)."""

    model: str = FROM_SCHEMA  # mujoco_soft | table2
    stiffness: float = FROM_SCHEMA  # N/m per sole vertex (Table II)
    damping: float = FROM_SCHEMA  # N s/m per sole vertex (Table II)
    friction: float = FROM_SCHEMA  # static coefficient (Table II); mujoco_soft has this one only
    kinetic_friction: float = FROM_SCHEMA  # Table II; table2 only
    stick_slip_velocity: float = FROM_SCHEMA  # m/s, Table II's threshold; table2 only
    vertex_mass: float = FROM_SCHEMA  # kg carried per vertex; 0 -> robot mass / vertices
    impedance: float = FROM_SCHEMA  # solimp dmin = dmax; small: a penalty spring, see `contact_solref`
    min_timeconst_steps: float = FROM_SCHEMA  # spring time constant >= this many dt
    min_damping_ratio: float = FROM_SCHEMA
    condim: int = FROM_SCHEMA


def contact_solref(c: ContactParams, vertex_mass: float, dt: float) -> tuple[float, float, float]:
    """MuJoCo direct solref (-k, -b) for Table II's per-vertex spring-damper, and its damping ratio.

    Table II's spring-damper acts at each sole vertex (the Simscape Contact Forces Library puts a
    small sphere at each foot corner); MuJoCo's box-plane collision likewise gives one contact per
    sole corner. The direct solref is a reference acceleration a_ref = -b v - k r, i.e. stiffness
    and damping per unit mass: k = K / m_v, b = B / m_v with m_v the mass each vertex carries
    (104.835 kg / 8 vertices: k = 7.6e5 1/s^2, b = 76 1/s).

    Table II's damping makes this a 140 Hz mode with damping ratio 0.04; MuJoCo at 1 ms resolves
    it but the feet ring (standing, +-19 N std on the total normal force), so the damping is raised
    to `min_damping_ratio` (critical: b = 1750 1/s, steady 1028 N). The stiffness is kept unless
    its time constant 1/sqrt(k) falls below `min_timeconst_steps` physics steps (1 step: Table II's
    k passes at dt = 1 ms; MuJoCo's documentation advises 2 steps, which caps k at 2.5e5 1/s^2).

    The impedance d (solimp dmin = dmax) decides what kind of contact this reference makes. MuJoCo
    solves a1 + d (b v + k r) = (1 - d) a0 (a0: the acceleration without the contact), and scales
    a direct solref by d so that a1 = (1 - d) a0 - b v - k r. With d -> 1 the contact is hard: it
    cancels a0 whatever the depth, so a loaded sole rests at a depth ~(1 - d) a0 / k (at d = 0.99,
    129 N per vertex at 2 nm, 6.5e10 N/m) and a nanometre of lift drops a vertex; while the weight
    shifts the soles then flicker in and out of contact and the measured force chatters by
    hundreds of N per tick. With d -> 0 the contact force is a function of depth and depth rate
    only, the penalty spring-damper of Table II: 129 N at 0.2 um (6.6e8 N/m; stiffer than Table
    II's 1e7 because the vertex's effective mass in MuJoCo's constraint metric, with the friction
    damping in it, exceeds the robot mass / 8 assumed above).
    """
    k = c.stiffness / vertex_mass
    k_max = 1.0 / (c.min_timeconst_steps * dt) ** 2
    k = min(k, k_max)
    b = max(c.damping / vertex_mass, 2.0 * c.min_damping_ratio * k**0.5)
    return -k, -b, b / (2.0 * k**0.5)


@dataclass(frozen=True)
@SIM_BRIDGE_PARAMS.fill(complete=False)
class SimParams:
    """What the simulator reads: the params file's parameters; the node's own in `extra`."""

    robot: str = FROM_SCHEMA
    physics_dt: float = FROM_SCHEMA
    integrator: str = FROM_SCHEMA  # MuJoCo integrator; see sim_bridge/simulator.py INTEGRATORS
    actuator: ActuatorParams = ActuatorParams()
    contact: ContactParams = ContactParams()
    imu: ImuParams = ImuParams()
    encoders: EncoderParams = EncoderParams()
    extra: dict = field(default_factory=dict, compare=False)  # the node's own parameters


def sim_params_from_dict(raw: dict) -> SimParams:
    """Checked `ros__parameters` (nested, or flat with dotted names) over the defined defaults;
    the node's own parameters (not in the params file) in `extra`."""
    v = SIM_BRIDGE_PARAMS.read(raw or {}, "sim_bridge: ")
    return build(
        SimParams,
        v,
        actuator=build(ActuatorParams, v, friction=build(FrictionParams, v)),
        contact=build(ContactParams, v),
        imu=build(ImuParams, v),
        encoders=build(EncoderParams, v),
        extra={p.name: v[p.name] for p in SIM_BRIDGE_PARAMS.params if not p.in_file},
    )


def load_sim_params(path: str = "sim_bridge.yaml") -> SimParams:
    """Read a ROS 2 params file (`sim_bridge: ros__parameters: {...}`)."""
    raw = load_yaml(config_path(str(path)), "simulator params file")
    try:
        params = raw["sim_bridge"]["ros__parameters"]
    except (KeyError, TypeError):
        raise ConfigError(f"{path}: expected 'sim_bridge: ros__parameters: {{...}}'") from None
    return sim_params_from_dict(params)
