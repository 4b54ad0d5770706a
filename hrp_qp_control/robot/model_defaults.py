"""What a robot file may leave out, filled in on a derived copy of its MJCF.

A sole given by a box geom alone gets a centre site (bottom-face centre, the box's axes) and four
corner sites; an initial posture given as a joint -> angle map (or none at all) becomes a
keyframe with the base placed so that the lowest sole vertex touches z = 0; a model without a
floor plane gets one. The derived MJCF is written once to a cache folder, named by its content,
so the simulator and the controller (even in other processes) load the very same file.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from hrp_qp_control.params.errors import ConfigError

GENERATED_KEYFRAME = "initial"
CORNERS = {"fl": (1, 1), "fr": (1, -1), "bl": (-1, 1), "br": (-1, -1)}


@dataclass
class SoleSites:
    center: str
    vertices: tuple[str, ...]


@dataclass
class Defaults:
    """The edits a robot file asks of its model (nothing to do when every list is empty)."""

    sites: dict  # body -> [(name, pos, quat)]
    keyframe_posture: dict | None  # joint -> angle for the generated keyframe, or None
    add_floor: bool

    @property
    def needed(self) -> bool:
        return bool(self.sites) or self.keyframe_posture is not None or self.add_floor


def box_sole_sites(m: mujoco.MjModel, sole: str, geom: str, where: str) -> tuple[SoleSites, str, list]:
    """Centre and corner sites of a box geom's bottom face, in its body's frame."""
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, geom)
    if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX:
        raise ConfigError(f"{where}geom '{geom}' is not a box: give center_site and vertex_sites for it")
    hx, hy, hz = m.geom_size[g]
    pos, quat = m.geom_pos[g].copy(), m.geom_quat[g].copy()
    flat = np.zeros(9)
    mujoco.mju_quat2Mat(flat, quat)
    R = flat.reshape(3, 3)
    body = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[g])
    centre = f"hrpqp_{sole}_center"
    sites = [(centre, pos + R @ [0, 0, -hz], quat)]
    names = []
    for tag, (sx, sy) in CORNERS.items():
        names.append(f"hrpqp_{sole}_{tag}")
        sites.append((names[-1], pos + R @ [sx * hx, sy * hy, -hz], quat))
    return SoleSites(centre, tuple(names)), body, sites


def check_polygon(m: mujoco.MjModel, sole: str, sites: SoleSites, where: str, extra: dict) -> None:
    """At least 3 non-collinear vertices in the sole plane (positions at the model's qpos0)."""
    if len(sites.vertices) < 3:
        raise ConfigError(
            f"{where}vertex_sites: {len(sites.vertices)} vertices; a sole polygon needs at least 3 "
            "non-collinear ones (or leave vertex_sites out to use the sole box's bottom face)"
        )
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)

    def place(name):
        if name in extra:  # a site still to be generated: (body id, pos in body)
            b, p = extra[name]
            return d.xpos[b] + d.xmat[b].reshape(3, 3) @ p, d.xmat[b].reshape(3, 3)
        i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name)
        return d.site_xpos[i].copy(), d.site_xmat[i].reshape(3, 3)

    c, R = place(sites.center)
    pts = np.array([(R.T @ (place(v)[0] - c))[:2] for v in sites.vertices])
    spread = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)
    if spread.size < 2 or spread[1] < 1e-4:
        raise ConfigError(
            f"{where}vertex_sites: the {len(pts)} vertices are collinear (or coincide) in the sole "
            "plane: a sole polygon needs at least 3 non-collinear vertices"
        )


def has_floor(m: mujoco.MjModel) -> bool:
    return any(m.geom_bodyid[g] == 0 and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE for g in range(m.ngeom))


def initial_qpos(m: mujoco.MjModel, base: str, posture: dict, vertex_sites: list[str]) -> np.ndarray:
    """qpos0 with the posture's joint angles, the base lowered/raised so the lowest vertex is at z = 0."""
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0
    for joint, angle in posture.items():
        d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint)]] = angle
    mujoco.mj_kinematics(m, d)
    lowest = min(d.site_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s)][2] for s in vertex_sites)
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, base)
    j = m.body_jntadr[b]
    d.qpos[m.jnt_qposadr[j] + 2] -= lowest
    return d.qpos.copy()


def derive(model_path: Path, base: str, defaults: Defaults, vertex_sites: list[str]) -> Path:
    """The MJCF with the defaults filled in, in the cache folder; its path."""
    spec = mujoco.MjSpec.from_file(str(model_path))
    for attr in ("meshdir", "texturedir"):  # the copy lives elsewhere: asset folders made absolute
        folder = Path(getattr(spec, attr) or ".")
        setattr(spec, attr, str(folder if folder.is_absolute() else (model_path.parent / folder).resolve()))
    for body, sites in defaults.sites.items():
        b = spec.body(body)
        for name, pos, quat in sites:
            b.add_site(name=name, pos=list(pos), quat=list(quat), size=[0.005, 0.005, 0.005])
    if defaults.add_floor:
        spec.worldbody.add_geom(
            name="hrpqp_floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], contype=0, conaffinity=1
        )
    m = spec.compile()
    if defaults.keyframe_posture is not None:
        qpos = initial_qpos(m, base, defaults.keyframe_posture, vertex_sites)
        spec.add_key(name=GENERATED_KEYFRAME, qpos=list(qpos))
        spec.compile()
    xml = spec.to_xml()
    digest = hashlib.sha256(xml.encode()).hexdigest()[:16]
    out = cache_dir() / f"{model_path.stem}-{digest}.xml"
    if not out.exists():
        tmp = out.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(xml)
        os.replace(tmp, out)  # atomic: another process may be writing the same file
    return out


def cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    for root in (Path(base), Path(tempfile.gettempdir())):
        folder = root / "hrp_qp_control" / "models"
        try:
            folder.mkdir(parents=True, exist_ok=True)
            if os.access(folder, os.W_OK):
                return folder
        except OSError:
            continue
    raise ConfigError("no writable cache folder for the derived robot model (set XDG_CACHE_HOME)")
