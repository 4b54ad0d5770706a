"""The robot as data: an MJCF plus a YAML description (bodies, soles, frames, gear ratios).

Joint names, order, torque limits and armature are read from the MJCF, never written in code.
Paths in a robot file are relative to the robot file's folder. What a robot file leaves out
(sole sites, the initial posture's keyframe, the floor) is filled in by `model_defaults`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from hrp_qp_control.runtime.resources import robot_file, share_dir
from hrp_qp_control.params.errors import ConfigError, load_yaml
from .model_defaults import GENERATED_KEYFRAME, Defaults, SoleSites, box_sole_sites, check_polygon, derive, has_floor

__all__ = ["ConfigError", "FRAME_ROLES", "RobotDescription", "Sole"]

# Task-frame roles the packaged controller config and scenarios use; a robot file maps those its robot has.
FRAME_ROLES = ("base", "chest", "left_hand", "right_hand", "left_foot", "right_foot")
DEFAULT_GEAR_RATIO = 100.0  # without gear_ratios: a harmonic drive's usual order (reflects the motor friction)
KNOWN_KEYS = {
    "name",
    "model",
    "floating_base_body",
    "initial_posture",
    "initial_keyframe",
    "soles",
    "frames",
    "gear_ratios",
    "fall",
    "scenario_overrides",
}


@dataclass(frozen=True)
class Sole:
    name: str
    body: str
    geom: str
    center_site: str
    vertex_sites: tuple[str, ...]


@dataclass(frozen=True)
class RobotDescription:
    model_path: Path  # the MJCF every core loads (a derived copy when the robot file left defaults)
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
    name: str = "robot"
    model_source: Path | None = field(default=None, compare=False)  # the MJCF the robot file names
    mass: float = 0.0  # kg, the MJCF's total
    scenario_overrides: dict = field(default_factory=dict, compare=False)

    @property
    def nj(self) -> int:
        """The number of actuated joints."""
        return len(self.joint_names)

    def identity(self) -> dict:
        """What every output says about the robot that ran; a packaged file relative to the package's
        share directory (outputs committed with the docs name no machine's paths)."""
        return {
            "name": self.name,
            "file": _shown(self.source) if self.source else None,
            "model": _shown(self.model_source or self.model_path),
            "joints": self.nj,
            "mass_kg": round(self.mass, 3),
        }

    def summary(self) -> str:
        """One line naming the robot: name, joints, mass, file."""
        return f"robot {self.name} ({self.nj} joints, {self.mass:.1f} kg, {self.source})"

    @classmethod
    def load(cls, robot: str | Path = "hrp5p_like") -> "RobotDescription":
        """A packaged robot by name (hrp5p_like, talos, h1) or a robot file by path."""
        p = robot_file(robot)
        return cls.from_dict(load_yaml(p, "robot file"), source=p)

    @classmethod
    def from_dict(cls, raw: dict, source: Path | None = None) -> "RobotDescription":
        """A robot file's mapping, checked (ConfigError naming its key), its MJCF read.

        Args:
            raw: the robot file's content.
            source: the file it came from (relative paths are taken from its folder).
        """
        where = f"robot file {source}" if source else "robot description"

        def fail(msg):
            raise ConfigError(f"{where}: {msg}")

        def need(key, d=raw, prefix=""):
            if not isinstance(d, dict) or key not in d:
                fail(f"missing key '{prefix}{key}'")
            return d[key]

        unknown = set(raw) - KNOWN_KEYS
        if unknown:
            fail(f"unknown key(s) {sorted(unknown)}")
        model_path = Path(str(need("model"))).expanduser()
        if not model_path.is_absolute():
            model_path = ((source.parent if source else Path.cwd()) / model_path).resolve()
        if not model_path.exists():
            fail(f"model file not found: {raw['model']} (paths are relative to the robot file's folder)")
        try:
            m = mujoco.MjModel.from_xml_path(str(model_path))
        except Exception as e:  # MuJoCo's messages can span lines; the first says what is wrong
            fail(f"MuJoCo cannot load model {model_path.name}: {str(e).strip().splitlines()[0]}")
        mname = model_path.name

        def has(objtype, name):
            return mujoco.mj_name2id(m, objtype, str(name)) >= 0

        base = need("floating_base_body")
        if not has(mujoco.mjtObj.mjOBJ_BODY, base):
            fail(f"floating_base_body '{base}' is not a body of {mname}")
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, base)
        free = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
        if free and free != [m.body_jntadr[b]]:  # no free joint at all: a robot welded to the world
            fail(f"floating_base_body '{base}' must carry the one free joint of {mname}")

        joint_names, limits, arm, prange = [], [], [], []
        for a in range(m.nu):
            if m.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
                fail(f"actuator {a} of {mname} does not drive a joint")
            j = m.actuator_trnid[a, 0]
            joint_names.append(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j))
            lo, hi = m.actuator_ctrlrange[a]
            limits.append(min(-lo, hi))
            arm.append(m.dof_armature[m.jnt_dofadr[j]])
            prange.append(m.jnt_range[j] if m.jnt_limited[j] else (-np.inf, np.inf))
        for j in range(m.njnt):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"#{j}"
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                continue
            elif int(m.jnt_type[j]) not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
                fail(f"joint '{name}' of {mname} is a ball joint: only hinge and slide joints are controlled")
            elif m.body_jntnum[m.jnt_bodyid[j]] > 1:
                fail(
                    f"body '{mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.jnt_bodyid[j])}' of {mname} has "
                    f"{m.body_jntnum[m.jnt_bodyid[j]]} joints: give each joint its own body (pinocchio would merge "
                    "them into one composite joint)"
                )
            elif name not in joint_names:
                fail(
                    f"joint '{name}' of {mname} is passive (no <motor>): weld it (delete the <joint>) or give "
                    "it a motor"
                )

        soles_raw = need("soles")
        if not isinstance(soles_raw, dict) or (free and not soles_raw):
            fail("'soles' must map each sole's name to its geom (at least one sole for a floating base)")
        # a floating robot stands on the floor; one welded to the world is left as its MJCF has it
        defaults = Defaults(sites={}, keyframe_posture=None, add_floor=bool(soles_raw) and not has_floor(m))
        soles, generated = {}, {}
        for sname, s in soles_raw.items():
            pre = f"soles.{sname}."
            geom = need("geom", s, pre)
            if not has(mujoco.mjtObj.mjOBJ_GEOM, geom):
                fail(f"{pre}geom '{geom}' is not a geom of {mname}")
            gbody = mujoco.mj_id2name(
                m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, geom)]
            )
            body = s.get("body", gbody)
            if not has(mujoco.mjtObj.mjOBJ_BODY, body):
                fail(f"{pre}body '{body}' is not a body of {mname}")
            if body != gbody:
                fail(f"{pre}geom '{geom}' belongs to body '{gbody}', not '{body}'")
            if "center_site" in s and "vertex_sites" in s:
                sites = SoleSites(str(s["center_site"]), tuple(s["vertex_sites"] or ()))
            else:
                box, _, new = box_sole_sites(m, sname, geom, f"{where}: {pre}")
                sites = SoleSites(
                    str(s.get("center_site", box.center)),
                    tuple(s["vertex_sites"] or ()) if "vertex_sites" in s else box.vertices,
                )
                defaults.sites[body] = defaults.sites.get(body, []) + [
                    x for x in new if x[0] in (sites.center, *sites.vertices)
                ]
                for name, pos, _ in new:
                    generated[name] = (m.geom_bodyid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, geom)], pos)
            for site in (sites.center, *sites.vertices):
                if site not in generated and not has(mujoco.mjtObj.mjOBJ_SITE, site):
                    fail(f"{pre}: site '{site}' is not a site of {mname}")
            check_polygon(m, sname, sites, f"{where}: {pre}", generated)
            soles[sname] = Sole(sname, body, geom, sites.center, sites.vertices)

        frames = {}
        for fname, target in (raw.get("frames") or {}).items():
            if (
                target in soles
                and not has(mujoco.mjtObj.mjOBJ_BODY, target)
                and not has(mujoco.mjtObj.mjOBJ_SITE, target)
            ):
                target = soles[target].center_site  # a sole's name: its centre
            elif not (has(mujoco.mjtObj.mjOBJ_BODY, target) or has(mujoco.mjtObj.mjOBJ_SITE, target)):
                fail(f"frames.{fname}: '{target}' is neither a body, a site nor a sole of {mname}")
            frames[str(fname)] = str(target)

        posture = raw.get("initial_posture", raw.get("initial_keyframe", ""))
        key_name = GENERATED_KEYFRAME
        if isinstance(posture, str) and posture:
            if not has(mujoco.mjtObj.mjOBJ_KEY, posture):
                fail(f"initial_posture: '{posture}' is not a keyframe of {mname}")
            key_name = posture
        elif not soles_raw and not posture:
            key_name = ""  # welded to the world, no posture given: the MJCF's qpos0
        elif isinstance(posture, dict) or posture in ("", None):
            angles = {}
            for joint, angle in (posture or {}).items():
                if joint not in joint_names:
                    fail(f"initial_posture.{joint}: not an actuated joint of {mname}")
                try:
                    angle = float(angle)
                except (TypeError, ValueError):
                    fail(f"initial_posture.{joint}: must be an angle in rad (got {angle!r})")
                lo, hi = prange[joint_names.index(joint)]
                if not lo <= angle <= hi:
                    fail(f"initial_posture.{joint}: {angle:g} rad is outside its range [{lo:g}, {hi:g}]")
                angles[joint] = angle
            defaults.keyframe_posture = angles
        else:
            fail("initial_posture: give a keyframe name or a map of joint -> angle (rad)")

        mass = float(np.sum(m.body_mass))
        derived = model_path
        if defaults.needed:
            vertices = [v for s in soles.values() for v in s.vertex_sites]
            derived = derive(model_path, base, defaults, vertices)

        gr = dict(raw.get("gear_ratios") or {"default": DEFAULT_GEAR_RATIO})
        default_ratio = gr.pop("default", None)
        unknown_j = set(gr) - set(joint_names)
        if unknown_j:
            fail(f"gear_ratios: joint(s) {sorted(unknown_j)} not actuated in {mname}")
        if default_ratio is None and set(gr) != set(joint_names):
            fail("gear_ratios: give 'default' or a ratio for every actuated joint")
        ratios = np.array([float(gr[j] if j in gr else default_ratio) for j in joint_names])
        if np.any(ratios <= 0):
            fail("gear_ratios: every ratio must be > 0")

        fall = raw.get("fall") or {}
        return cls(
            model_path=derived,
            floating_base_body=base,
            initial_keyframe=key_name,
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
            name=str(raw.get("name") or (source.stem if source else "robot")),
            model_source=model_path,
            mass=mass,
            scenario_overrides=dict(raw.get("scenario_overrides") or {}),
        )


def _shown(path: Path) -> str:
    """`path` relative to the share directory when it is one of the package's files, else as given."""
    try:
        return Path(path).resolve().relative_to(share_dir().resolve()).as_posix()
    except ValueError:
        return str(path)
