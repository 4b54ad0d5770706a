"""The robot as data: an MJCF plus a YAML description (bodies, soles, frames, gear ratios).

Joint names, order, torque limits and armature are read from the MJCF, never written in code.
Paths in a robot file are relative to the robot file's folder. What a robot file leaves out
(sole sites, the initial posture's keyframe, the floor) is filled in by `model_defaults`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import mujoco
import numpy as np

from hrp_qp_control.runtime.resources import robot_file, share_dir
from hrp_qp_control.params.errors import ConfigError, load_yaml
from hrp_qp_control.params.schema import Param, Record
from .model_defaults import GENERATED_KEYFRAME, Defaults, SoleSites, box_sole_sites, check_polygon, derive, has_floor

__all__ = ["ConfigError", "FRAME_ROLES", "ROBOT_FILE", "RobotDescription", "Sole"]

# Task-frame roles the packaged controller config and scenarios use; a robot file maps those its robot has.
FRAME_ROLES = ("base", "chest", "left_hand", "right_hand", "left_foot", "right_foot")
DEFAULT_GEAR_RATIO = 100.0  # without gear_ratios: a harmonic drive's usual order (reflects the motor friction)
# A robot file's keys (params/schema.py Record: the checks and one-line errors of the nodes' parameters).
ROBOT_FILE = Record(
    params=(
        Param("name", "", "the robot's name (default: the robot file's name)"),
        Param("model", "", "its MJCF, relative to the robot file's folder"),
        Param("floating_base_body", "", "the MJCF body carrying the free joint"),
        Param("initial_keyframe", "", "initial_posture's former name: a keyframe of the MJCF"),
    ),
    mappings=("soles", "frames", "gear_ratios", "fall", "scenario_overrides"),
    anything=("initial_posture",),  # a keyframe's name or a map joint -> angle
    required=("model", "floating_base_body", "soles"),
)
SOLE = Record(
    params=(
        Param("geom", "", "the sole's geom (a box: its bottom face is the sole, sites made for it)"),
        Param("body", "", "the geom's body"),
        Param("center_site", "", "the sole's centre: a site of the MJCF"),
    ),
    lists=("vertex_sites",),  # the sole polygon's vertices: sites of the MJCF
    required=("geom",),
)
FALL = Record(
    params=(
        Param("min_base_height", 0.45, "a base below this height is a fall", "m"),
        Param("max_tilt_deg", 45.0, "a base tilted beyond this is a fall", "deg", positive=True),
    )
)
GEAR_RATIO = Param("default", DEFAULT_GEAR_RATIO, "motor turns per joint turn", positive=True)
FRAME = Param("frame", "", "a body, a site or a sole of the MJCF")
ANGLE = Param("angle", 0.0, "a joint's initial angle", "rad")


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
    min_base_height: float  # fall.* (FALL)
    max_tilt_deg: float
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
        """A robot file's mapping, checked (ConfigError "<robot file>: <key>: <problem>"), its MJCF read.

        Args:
            raw: the robot file's content.
            source: the file it came from (relative paths are taken from its folder).
        """
        where = f"robot file {source}: " if source else "robot description: "
        raw = ROBOT_FILE.read(raw, where)
        model_path = Path(raw["model"]).expanduser()
        if not model_path.is_absolute():
            model_path = ((source.parent if source else Path.cwd()) / model_path).resolve()
        if not model_path.exists():
            raise ConfigError(
                f"{where}model: file not found: {raw['model']} (paths are relative to the robot file's folder)"
            )
        try:
            m = mujoco.MjModel.from_xml_path(str(model_path))
        except Exception as e:  # MuJoCo's messages can span lines; the first says what is wrong
            raise ConfigError(
                f"{where}model: MuJoCo cannot load {model_path.name}: {str(e).strip().splitlines()[0]}"
            ) from None
        r = _Reading(m, model_path.name, where)
        base = raw["floating_base_body"]
        free = r.floating_base(base)
        joint_names, limits, arm, prange = r.actuated()
        soles_raw = raw["soles"]
        if free and not soles_raw:
            r.fail("soles: at least one sole for a floating base (each sole's name -> its geom)")
        # a floating robot stands on the floor; one welded to the world is left as its MJCF has it
        defaults = Defaults(sites={}, keyframe_posture=None, add_floor=bool(soles_raw) and not has_floor(m))
        soles: dict[str, Sole] = {}
        generated: dict[str, tuple] = {}  # a site still to be made -> (body id, position)
        for name, entry in soles_raw.items():
            soles[str(name)] = r.sole(str(name), entry, defaults, generated)
        frames = {}
        for name, target in raw.get("frames", {}).items():
            frames[str(name)] = r.frame(
                str(name), replace(FRAME, name=str(name)).check(target, f"{where}frames."), soles
            )
        key_name = r.posture(
            raw.get("initial_posture", raw.get("initial_keyframe", "")), bool(soles_raw), joint_names, prange, defaults
        )
        derived = model_path
        if defaults.needed:
            vertices = [v for s in soles.values() for v in s.vertex_sites]
            derived = derive(model_path, base, defaults, vertices)
        fall = FALL.read(raw.get("fall", {}), f"{where}fall.", defaults=True)
        return cls(
            model_path=derived,
            floating_base_body=base,
            initial_keyframe=key_name,
            soles=soles,
            frames=frames,
            joint_names=tuple(joint_names),
            torque_limits=np.array(limits),
            armature=np.array(arm),
            gear_ratios=r.gear_ratios(raw.get("gear_ratios") or {"default": DEFAULT_GEAR_RATIO}, joint_names),
            position_limits=np.array(prange, dtype=float),
            min_base_height=fall["min_base_height"],
            max_tilt_deg=fall["max_tilt_deg"],
            source=source,
            name=raw.get("name") or (source.stem if source else "robot"),
            model_source=model_path,
            mass=float(np.sum(m.body_mass)),
            scenario_overrides=dict(raw.get("scenario_overrides", {})),
        )


def _shown(path: Path) -> str:
    """`path` relative to the share directory when it is one of the package's files, else as given."""
    try:
        return Path(path).resolve().relative_to(share_dir().resolve()).as_posix()
    except ValueError:
        return str(path)


class _Reading:
    """A robot file's keys against its MJCF `m` (named `mname`); `where` prefixes every message."""

    def __init__(self, m: mujoco.MjModel, mname: str, where: str):
        self.m, self.mname, self.where = m, mname, where

    def fail(self, msg: str):
        raise ConfigError(f"{self.where}{msg}")

    def has(self, objtype, name) -> bool:
        return mujoco.mj_name2id(self.m, objtype, str(name)) >= 0

    def floating_base(self, base: str) -> list:
        """The free joints (the base's, or none: a robot welded to the world)."""
        m = self.m
        if not self.has(mujoco.mjtObj.mjOBJ_BODY, base):
            self.fail(f"floating_base_body: '{base}' is not a body of {self.mname}")
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, base)
        free = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
        if free and free != [m.body_jntadr[b]]:
            self.fail(f"floating_base_body: '{base}' must carry the one free joint of {self.mname}")
        return free

    def actuated(self):
        """(joint names, torque limits, armatures, position ranges) in the motors' order; every other
        joint is the free one."""
        m, mname = self.m, self.mname
        joint_names, limits, arm, prange = [], [], [], []
        for a in range(m.nu):
            if m.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
                self.fail(f"model: actuator {a} of {mname} does not drive a joint")
            j = m.actuator_trnid[a, 0]
            joint_names.append(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j))
            lo, hi = m.actuator_ctrlrange[a]
            limits.append(min(-lo, hi))
            arm.append(m.dof_armature[m.jnt_dofadr[j]])
            prange.append(m.jnt_range[j] if m.jnt_limited[j] else (-np.inf, np.inf))
        for j in range(m.njnt):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"#{j}"
            body = m.jnt_bodyid[j]
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                continue
            if int(m.jnt_type[j]) not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
                self.fail(
                    f"model: joint '{name}' of {mname} is a ball joint: only hinge and slide joints are controlled"
                )
            if m.body_jntnum[body] > 1:
                self.fail(
                    f"model: body '{mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, body)}' of {mname} has "
                    f"{m.body_jntnum[body]} joints: give each joint its own body (pinocchio would merge "
                    "them into one composite joint)"
                )
            if name not in joint_names:
                self.fail(
                    f"model: joint '{name}' of {mname} is passive (no <motor>): weld it (delete the <joint>) or give it a motor"
                )
        return joint_names, limits, arm, prange

    def sole(self, name: str, entry, defaults: Defaults, generated: dict) -> Sole:
        """soles.<name>: its geom and body, its centre and vertex sites (a box's made when not given)."""
        m, mname, pre = self.m, self.mname, f"soles.{name}."
        s = SOLE.read(entry, f"{self.where}{pre}")
        geom = s["geom"]
        if not self.has(mujoco.mjtObj.mjOBJ_GEOM, geom):
            self.fail(f"{pre}geom: '{geom}' is not a geom of {mname}")
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, geom)
        gbody = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[g])
        body = s.get("body", gbody)
        if not self.has(mujoco.mjtObj.mjOBJ_BODY, body):
            self.fail(f"{pre}body: '{body}' is not a body of {mname}")
        if body != gbody:
            self.fail(f"{pre}geom: '{geom}' belongs to body '{gbody}', not '{body}'")
        vertices = s.get("vertex_sites")
        if vertices is not None and not all(isinstance(v, str) for v in vertices):
            self.fail(f"{pre}vertex_sites: must be a list of site names, got {vertices!r}")
        if "center_site" in s and vertices is not None:
            sites = SoleSites(s["center_site"], tuple(vertices))
        else:
            box, _, new = box_sole_sites(m, name, geom, f"{self.where}{pre}")
            sites = SoleSites(
                s.get("center_site", box.center), tuple(vertices) if vertices is not None else box.vertices
            )
            defaults.sites[body] = defaults.sites.get(body, []) + [
                x for x in new if x[0] in (sites.center, *sites.vertices)
            ]
            for site, pos, _ in new:
                generated[site] = (m.geom_bodyid[g], pos)
        for key, names in (("center_site", (sites.center,)), ("vertex_sites", sites.vertices)):
            for site in names:
                if site not in generated and not self.has(mujoco.mjtObj.mjOBJ_SITE, site):
                    self.fail(f"{pre}{key}: '{site}' is not a site of {mname}")
        check_polygon(m, name, sites, f"{self.where}{pre}", generated)
        return Sole(name, body, geom, sites.center, sites.vertices)

    def frame(self, name: str, target: str, soles: dict) -> str:
        """frames.<name>: a body or a site of the MJCF (a sole's name: its centre site)."""
        on_model = self.has(mujoco.mjtObj.mjOBJ_BODY, target) or self.has(mujoco.mjtObj.mjOBJ_SITE, target)
        if target in soles and not on_model:
            return soles[target].center_site
        if not on_model:
            self.fail(f"frames.{name}: '{target}' is neither a body, a site nor a sole of {self.mname}")
        return target

    def posture(self, posture, has_soles: bool, joint_names, prange, defaults: Defaults) -> str:
        """initial_posture: a keyframe's name, or a map joint -> angle made a keyframe; the keyframe's name."""
        if isinstance(posture, str) and posture:
            if not self.has(mujoco.mjtObj.mjOBJ_KEY, posture):
                self.fail(f"initial_posture: '{posture}' is not a keyframe of {self.mname}")
            return posture
        if not has_soles and not posture:
            return ""  # welded to the world, no posture given: the MJCF's qpos0
        if not (isinstance(posture, dict) or posture in ("", None)):
            self.fail("initial_posture: give a keyframe name or a map of joint -> angle (rad)")
        angles = {}
        for joint, angle in (posture or {}).items():
            if joint not in joint_names:
                self.fail(f"initial_posture.{joint}: not an actuated joint of {self.mname}")
            angle = float(replace(ANGLE, name=str(joint)).check(angle, f"{self.where}initial_posture."))
            lo, hi = prange[joint_names.index(joint)]
            if not lo <= angle <= hi:
                self.fail(f"initial_posture.{joint}: {angle:g} rad is outside its range [{lo:g}, {hi:g}]")
            angles[joint] = angle
        defaults.keyframe_posture = angles
        return GENERATED_KEYFRAME

    def gear_ratios(self, raw: dict, joint_names) -> np.ndarray:
        """gear_ratios: `default` and/or one per actuated joint, each > 0."""
        ratios = {
            str(j): replace(GEAR_RATIO, name=str(j)).check(r, f"{self.where}gear_ratios.") for j, r in raw.items()
        }
        default_ratio = ratios.pop("default", None)
        unknown = set(ratios) - set(joint_names)
        if unknown:
            self.fail(f"gear_ratios: joint(s) {sorted(unknown)} not actuated in {self.mname}")
        if default_ratio is None and set(ratios) != set(joint_names):
            self.fail("gear_ratios: give 'default' or a ratio for every actuated joint")
        return np.array([float(ratios.get(j, default_ratio)) for j in joint_names])
