"""The robot as data: an MJCF plus a YAML description (bodies, soles, frames, gear ratios).

Joint names, order, torque limits and armature are read from the MJCF, never written in code.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import yaml

from ..resources import config_file, resolve


class ConfigError(ValueError):
    """A configuration problem, with a message naming the offending key or file."""


@dataclass(frozen=True)
class Sole:
    name: str
    body: str
    geom: str
    center_site: str
    vertex_sites: tuple[str, ...]


@dataclass(frozen=True)
class RobotDescription:
    model_path: Path
    floating_base_body: str
    initial_keyframe: str
    soles: dict[str, Sole]
    frames: dict[str, str]
    joint_names: tuple[str, ...]  # actuated joints, in the MJCF's motor order
    torque_limits: np.ndarray  # (nj,) symmetric, from the motors' ctrlrange
    armature: np.ndarray  # (nj,) kg m^2, rotor inertia reflected through the gear
    gear_ratios: np.ndarray  # (nj,)
    position_limits: np.ndarray  # (nj, 2)
    min_base_height: float = 0.45
    max_tilt_deg: float = 45.0
    source: Path | None = field(default=None, compare=False)

    @property
    def nj(self) -> int:
        return len(self.joint_names)

    @classmethod
    def load(cls, path: str | Path = "robots/hrp5p_like.yaml") -> "RobotDescription":
        p = config_file(path)
        if not p.exists():
            raise ConfigError(f"robot description file not found: {path}")
        with open(p) as f:
            raw = yaml.safe_load(f) or {}
        return cls.from_dict(raw, source=p)

    @classmethod
    def from_dict(cls, raw: dict, source: Path | None = None) -> "RobotDescription":
        def need(key, where=raw, prefix=""):
            if key not in where:
                raise ConfigError(f"robot description {source}: missing key '{prefix}{key}'")
            return where[key]

        known = {"model", "floating_base_body", "initial_keyframe", "soles", "frames", "gear_ratios", "fall"}
        unknown = set(raw) - known
        if unknown:
            raise ConfigError(f"robot description {source}: unknown key(s) {sorted(unknown)}")
        model_path = resolve(need("model"))
        if not model_path.exists():
            raise ConfigError(f"robot description {source}: model file not found: {raw['model']}")
        try:
            m = mujoco.MjModel.from_xml_path(str(model_path))
        except Exception as e:
            raise ConfigError(f"model {model_path}: MuJoCo cannot load it: {e}") from None

        def has(objtype, name):
            return mujoco.mj_name2id(m, objtype, name) >= 0

        base = need("floating_base_body")
        if not has(mujoco.mjtObj.mjOBJ_BODY, base):
            raise ConfigError(f"floating_base_body '{base}' is not a body of {model_path.name}")
        key = raw.get("initial_keyframe", "")
        if key and not has(mujoco.mjtObj.mjOBJ_KEY, key):
            raise ConfigError(f"initial_keyframe '{key}' is not a keyframe of {model_path.name}")

        soles = {}
        for sname, s in need("soles").items():
            pre = f"soles.{sname}."
            sole = Sole(
                name=sname,
                body=need("body", s, pre),
                geom=need("geom", s, pre),
                center_site=need("center_site", s, pre),
                vertex_sites=tuple(need("vertex_sites", s, pre)),
            )
            if not has(mujoco.mjtObj.mjOBJ_BODY, sole.body):
                raise ConfigError(f"{pre}body '{sole.body}' is not a body of {model_path.name}")
            if not has(mujoco.mjtObj.mjOBJ_GEOM, sole.geom):
                raise ConfigError(f"{pre}geom '{sole.geom}' is not a geom of {model_path.name}")
            for site in (sole.center_site, *sole.vertex_sites):
                if not has(mujoco.mjtObj.mjOBJ_SITE, site):
                    raise ConfigError(f"{pre}: site '{site}' is not a site of {model_path.name}")
            soles[sname] = sole

        frames = dict(raw.get("frames", {}))
        for fname, target in frames.items():
            if not (has(mujoco.mjtObj.mjOBJ_BODY, target) or has(mujoco.mjtObj.mjOBJ_SITE, target)):
                raise ConfigError(f"frames.{fname}: '{target}' is neither a body nor a site of {model_path.name}")

        joint_names, limits, arm, prange = [], [], [], []
        for a in range(m.nu):
            if m.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
                raise ConfigError(f"actuator {a} of {model_path.name} does not drive a joint")
            j = m.actuator_trnid[a, 0]
            joint_names.append(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j))
            lo, hi = m.actuator_ctrlrange[a]
            limits.append(min(-lo, hi))
            arm.append(m.dof_armature[m.jnt_dofadr[j]])
            prange.append(m.jnt_range[j] if m.jnt_limited[j] else (-np.inf, np.inf))

        gr = dict(raw.get("gear_ratios", {}))
        default_ratio = gr.pop("default", None)
        unknown_j = set(gr) - set(joint_names)
        if unknown_j:
            raise ConfigError(f"gear_ratios: joint(s) {sorted(unknown_j)} not actuated in {model_path.name}")
        if default_ratio is None and set(gr) != set(joint_names):
            raise ConfigError("gear_ratios: give 'default' or a ratio for every actuated joint")
        ratios = np.array([float(gr[j] if j in gr else default_ratio) for j in joint_names])
        if np.any(ratios <= 0):
            raise ConfigError("gear_ratios: every ratio must be > 0")

        fall = raw.get("fall", {})
        return cls(
            model_path=model_path,
            floating_base_body=base,
            initial_keyframe=key,
            soles=soles,
            frames=frames,
            joint_names=tuple(joint_names),
            torque_limits=np.array(limits),
            armature=np.array(arm),
            gear_ratios=ratios,
            position_limits=np.array(prange, dtype=float),
            min_base_height=float(fall.get("min_base_height", 0.45)),
            max_tilt_deg=float(fall.get("max_tilt_deg", 45.0)),
            source=source,
        )
