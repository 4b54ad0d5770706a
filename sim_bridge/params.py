"""Simulator parameters: dataclasses and validation of the `sim_bridge` ros__parameters dict."""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

from hrp_qp_control.core.errors import ConfigError, load_yaml
from hrp_qp_control.resources import config_path

from .actuator import ActuatorParams, FrictionParams


@dataclass(frozen=True)
class ContactParams:
    """Foot-floor contact approximating the paper's Table II penalty contact; see `contact_solref`."""

    stiffness: float = 1.0e7  # N/m per sole vertex (Table II)
    damping: float = 1.0e3  # N s/m per sole vertex (Table II)
    friction: float = 0.4  # static coefficient (Table II); MuJoCo has a single coefficient
    vertex_mass: float = 0.0  # kg carried per vertex; 0 -> robot mass / number of sole vertices
    impedance: float = 0.01  # solimp dmin = dmax; small: a penalty spring, see `contact_solref`
    min_timeconst_steps: float = 1.0  # cap k so the spring's time constant 1/sqrt(k) >= this many dt
    min_damping_ratio: float = 1.0
    condim: int = 3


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
class SimParams:
    robot: str = "hrp5p_like"
    physics_dt: float = 0.001
    integrator: str = "discrete"  # MuJoCo integrator; see sim_bridge/simulator.py INTEGRATORS
    actuator: ActuatorParams = ActuatorParams()
    contact: ContactParams = ContactParams()
    extra: dict = field(default_factory=dict, compare=False)  # keys of other layers (the node's)


def _build(cls, raw: dict, where: str, nested: dict | None = None):
    nested = nested or {}
    names = {f.name for f in fields(cls)} - {"extra"}
    kwargs = {}
    for key, value in raw.items():
        if key not in names:
            raise ConfigError(f"{where}: unknown key '{key}'")
        if key in nested:
            if not isinstance(value, dict):
                raise ConfigError(f"{where}.{key}: expected a mapping")
            value = nested[key](value, f"{where}.{key}")
        else:
            default = getattr(cls(), key)
            if isinstance(default, bool):
                if not isinstance(value, bool):
                    raise ConfigError(f"{where}.{key}: expected true/false, got {value!r}")
            elif isinstance(default, (int, float)):
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ConfigError(f"{where}.{key}: expected a number, got {value!r}")
                value = type(default)(value)
        kwargs[key] = value
    return cls(**kwargs)


def _friction(raw, where):
    p = _build(FrictionParams, raw, where)
    if p.breakaway_velocity <= 0:
        raise ConfigError(f"{where}.breakaway_velocity must be > 0")
    return p


def _actuator(raw, where):
    return _build(ActuatorParams, raw, where, {"friction": _friction})


def _contact(raw, where):
    p = _build(ContactParams, raw, where)
    if p.stiffness <= 0 or p.damping < 0 or p.friction <= 0:
        raise ConfigError(f"{where}: stiffness and friction must be > 0, damping >= 0")
    if not 0 < p.impedance < 1:
        raise ConfigError(f"{where}.impedance must be in (0, 1)")
    if raw.get("condim", 3) not in (1, 3, 4, 6):
        raise ConfigError(f"{where}.condim must be 1, 3, 4 or 6")
    return p


def _nest(raw: dict) -> dict:
    """ROS 2 flattens nested parameters to dotted names ("actuator.friction.coulomb_torque")."""
    out: dict = {}
    for key, value in raw.items():
        *parents, leaf = str(key).split(".")
        node = out
        for p in parents:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(f"sim_bridge: '{key}' clashes with a non-mapping value")
        if isinstance(value, dict) and isinstance(node.get(leaf), dict):
            node[leaf].update(_nest(value))
        else:
            node[leaf] = _nest(value) if isinstance(value, dict) else value
    return out


def sim_params_from_dict(raw: dict, allow: frozenset[str] = frozenset()) -> SimParams:
    """Validate a `ros__parameters` dict (nested, or flat with dotted names).
    Top-level keys in `allow` (the node's own parameters) are passed through in `extra`."""
    raw = _nest(dict(raw or {}))
    extra = {k: raw.pop(k) for k in list(raw) if k in allow}
    p = _build(SimParams, raw, "sim_bridge", {"actuator": _actuator, "contact": _contact})
    if p.physics_dt <= 0:
        raise ConfigError("sim_bridge.physics_dt must be > 0")
    if p.integrator not in ("discrete", "implicitfast", "implicit"):
        raise ConfigError(f"sim_bridge.integrator: '{p.integrator}' is not one of discrete, implicitfast, implicit")
    return replace(p, extra=extra)


def load_sim_params(path: str = "sim_bridge.yaml", allow: frozenset[str] = frozenset()) -> SimParams:
    """Read a ROS 2 params file (`sim_bridge: ros__parameters: {...}`)."""
    raw = load_yaml(config_path(str(path)), "simulator params file")
    try:
        params = raw["sim_bridge"]["ros__parameters"]
    except (KeyError, TypeError):
        raise ConfigError(f"{path}: expected 'sim_bridge: ros__parameters: {{...}}'") from None
    return sim_params_from_dict(params, allow)
