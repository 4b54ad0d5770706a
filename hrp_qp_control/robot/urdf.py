"""The robot's URDF, written from its MJCF as MuJoCo compiles it, for the ROS tools that read URDF only
(/robot_description, robot_state_publisher, RViz's RobotModel, Foxglove's URDF layer).

Our own writer (docs/robots.md says why not a converter from PyPI): one link per body of the floating
base's subtree, named as the body; one joint per hinge or slide, named as the MJCF joint (revolute,
continuous when unlimited, prismatic) with its range and its motor's torque limit as effort; a fixed
joint `<body>_fixed` for a body without joints and `<site>_fixed` for each site, a massless link
named as the site (the sole centres the wrenches are given in, the hands); the visuals from the
geoms (box, sphere, cylinder; a capsule as a cylinder and two spheres, an ellipsoid as its bounding
sphere, a mesh by its file's file:// URI); the inertial as MuJoCo computes it. The root link is `root_link` (the
state contract's base frame): the base body itself when it has that name, else a massless link
fixed to it.

URDF puts a link's frame on its joint: a body whose joint sits off the body's origin (MJCF joint
`pos`) gets its link frame on the joint, the visuals, inertial and child joints moved by as much.

`UrdfTree.transforms` is what robot_state_publisher computes from this URDF and the joint positions:
each movable joint's parent -> child transform; `UrdfTree.fixed` the fixed ones (its /tf_static).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import mujoco
import numpy as np
import pinocchio as pin

from .description import ConfigError, RobotDescription

_KIND = {mujoco.mjtJoint.mjJNT_HINGE: "revolute", mujoco.mjtJoint.mjJNT_SLIDE: "prismatic"}
G = mujoco.mjtGeom


@dataclass(frozen=True)
class Joint:
    name: str
    kind: str  # revolute | continuous | prismatic | fixed
    parent: str
    child: str
    xyz: np.ndarray  # origin: the child link's frame in the parent link's at zero position
    quat: np.ndarray  # (w, x, y, z)
    axis: np.ndarray  # in the child link's frame
    lower: float = 0.0
    upper: float = 0.0
    effort: float = 0.0


def _num(x) -> str:
    """Space-separated, each the shortest text that reads back as the same float64 (exact)."""
    return " ".join(repr(float(v)) for v in np.atleast_1d(x))


def _rotation(quat_wxyz) -> np.ndarray:
    return pin.Quaternion(*quat_wxyz).normalized().toRotationMatrix()


def _origin(xyz, quat_wxyz=None, R=None) -> str:
    rpy = pin.rpy.matrixToRpy(_rotation(quat_wxyz) if R is None else R)
    return f'<origin xyz="{_num(xyz)}" rpy="{_num(rpy)}"/>'


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products of (..., 4) quaternions (w, x, y, z)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


class UrdfTree:
    """The URDF of a robot description: its XML, its links and joints, and their transforms."""

    def __init__(self, desc: RobotDescription, root_link: str = "base_link"):
        m = mujoco.MjModel.from_xml_path(str(desc.model_path))
        self.name = desc.name
        self.root_link = root_link
        effort = dict(zip(desc.joint_names, np.asarray(desc.torque_limits, dtype=float)))
        base = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, desc.floating_base_body)
        bodies = [b for b in range(m.nbody) if b == base or self._under(m, b, base)]
        self.links: list[str] = []
        self.joints: list[Joint] = []
        self._link_xml: list[str] = []
        offset = {}  # body -> its link frame's origin in the body frame (the joint's pos)
        for b in bodies:
            # one joint per body below the base, the base's free (RobotDescription checks both)
            j = m.body_jntadr[b]
            offset[b] = np.zeros(3) if b == base or j < 0 else m.jnt_pos[j].copy()
        if m.body(base).name != root_link:
            self._add_link(root_link, "")
            self.joints.append(
                Joint(f"{root_link}_to_{m.body(base).name}", "fixed", root_link, m.body(base).name, *self._identity())
            )
        for b in bodies:
            name, shift = m.body(b).name, offset[b]
            self._add_link(name, self._inertial(m, b, shift) + "".join(self._visuals(m, b, shift)))
            if b != base:
                parent = m.body_parentid[b]
                # the child link in the parent link: Trans(-shift_parent) * body pose * Trans(shift)
                R = _rotation(m.body_quat[b])
                xyz = m.body_pos[b] - offset[parent] + R @ shift
                self.joints.append(self._joint(m, b, m.body(parent).name, name, xyz, m.body_quat[b], effort))
            for s in range(m.nsite):
                if m.site_bodyid[s] == b:
                    site = m.site(s).name
                    self._add_link(site, "")
                    at = m.site_pos[s] - shift, m.site_quat[s].copy()
                    self.joints.append(Joint(f"{site}_fixed", "fixed", name, site, *at, np.zeros(3)))
        self._check_names(desc.name)
        self.movable = [j for j in self.joints if j.kind != "fixed"]
        self.fixed = [j for j in self.joints if j.kind == "fixed"]
        mov = self.movable
        self._q0 = np.array([j.quat for j in mov]).reshape(-1, 4)
        self._p0 = np.array([j.xyz for j in mov]).reshape(-1, 3)
        self._axis = np.array([j.axis for j in mov]).reshape(-1, 3)
        self._prismatic = np.array([j.kind == "prismatic" for j in mov], dtype=bool)
        self._axis_in_parent = np.array([_rotation(j.quat) @ j.axis for j in mov]).reshape(-1, 3)

    @staticmethod
    def _under(m, b: int, base: int) -> bool:
        while b > 0:
            b = m.body_parentid[b]
            if b == base:
                return True
        return False

    @staticmethod
    def _identity():
        return np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3)

    def _add_link(self, name: str, body: str) -> None:
        self.links.append(name)
        self._link_xml.append(
            f"  <link name={quoteattr(name)}>{body}</link>" if body else f"  <link name={quoteattr(name)}/>"
        )

    @staticmethod
    def _joint(m, b, parent: str, child: str, xyz, quat, effort: dict) -> Joint:
        if m.body_jntnum[b] == 0:
            return Joint(f"{child}_fixed", "fixed", parent, child, xyz, quat.copy(), np.zeros(3))
        j = m.body_jntadr[b]
        kind = _KIND.get(mujoco.mjtJoint(m.jnt_type[j]))
        name = m.joint(j).name
        if kind is None or not name:
            raise ConfigError(f"URDF: joint {name or j} of body {child}: only named hinges and slides below the base")
        lower, upper = m.jnt_range[j] if m.jnt_limited[j] else (0.0, 0.0)
        if kind == "revolute" and not m.jnt_limited[j]:
            kind = "continuous"
        axis = m.jnt_axis[j] / np.linalg.norm(m.jnt_axis[j])
        return Joint(
            name, kind, parent, child, xyz, quat.copy(), axis, float(lower), float(upper), effort.get(name, 0.0)
        )

    @staticmethod
    def _inertial(m, b: int, shift) -> str:
        R = _rotation(m.body_iquat[b])
        I = R @ np.diag(m.body_inertia[b]) @ R.T  # in the link's axes, about the CoM
        return (
            f'<inertial><origin xyz="{_num(m.body_ipos[b] - shift)}" rpy="0 0 0"/><mass value="{_num(m.body_mass[b])}"/>'
            f'<inertia ixx="{_num(I[0, 0])}" ixy="{_num(I[0, 1])}" ixz="{_num(I[0, 2])}" iyy="{_num(I[1, 1])}" '
            f'iyz="{_num(I[1, 2])}" izz="{_num(I[2, 2])}"/></inertial>'
        )

    @staticmethod
    def _visuals(m, b: int, shift):
        """(xml of) each visible geom's shapes, in the link's frame."""
        for g in range(m.ngeom):
            if m.geom_bodyid[g] != b:
                continue
            rgba = m.mat_rgba[m.geom_matid[g]] if m.geom_matid[g] >= 0 else m.geom_rgba[g]
            rgba = np.round(rgba.astype(float), 4)  # MuJoCo's float32, as the MJCF wrote it
            if rgba[3] <= 0:
                continue
            color = f'<material name="rgba {_num(rgba)}"><color rgba="{_num(rgba)}"/></material>'
            pos, quat, size = m.geom_pos[g] - shift, m.geom_quat[g], m.geom_size[g]
            R = _rotation(quat)
            kind = G(m.geom_type[g])
            shapes = []  # (xyz in the link, shape xml)
            if kind == G.mjGEOM_BOX:
                shapes = [(pos, f'<box size="{_num(2 * size)}"/>')]
            elif kind == G.mjGEOM_SPHERE:
                shapes = [(pos, f'<sphere radius="{_num(size[0])}"/>')]
            elif kind == G.mjGEOM_ELLIPSOID:
                shapes = [(pos, f'<sphere radius="{_num(size.max())}"/>')]
            elif kind == G.mjGEOM_CYLINDER:
                shapes = [(pos, f'<cylinder radius="{_num(size[0])}" length="{_num(2 * size[1])}"/>')]
            elif kind == G.mjGEOM_CAPSULE:
                end = R[:, 2] * size[1]
                shapes = [
                    (pos, f'<cylinder radius="{_num(size[0])}" length="{_num(2 * size[1])}"/>'),
                    (pos + end, f'<sphere radius="{_num(size[0])}"/>'),
                    (pos - end, f'<sphere radius="{_num(size[0])}"/>'),
                ]
            for xyz, shape in shapes:
                yield f"<visual>{_origin(xyz, quat)}<geometry>{shape}</geometry>{color}</visual>"
            if kind == G.mjGEOM_MESH:
                yield UrdfTree._mesh(m, g, pos, R, color)

    @staticmethod
    def _mesh(m, g: int, pos, R, color: str) -> str:
        """A mesh geom by its file: MuJoCo keeps the file's (scaled) vertices moved to the mesh's
        inertial frame, v = Rm^T (scale v_file - pm); the visual's frame undoes that."""
        k = m.geom_dataid[g]
        start = int(m.mesh_pathadr[k])
        path = Path(m.paths[start : m.paths.index(b"\0", start)].decode()).resolve()
        Rm = _rotation(m.mesh_quat[k])
        frame_R, frame_p = R @ Rm.T, pos - R @ Rm.T @ m.mesh_pos[k]
        shape = f'<mesh filename={quoteattr(path.as_uri())} scale="{_num(m.mesh_scale[k])}"/>'
        return f"<visual>{_origin(frame_p, R=frame_R)}<geometry>{shape}</geometry>{color}</visual>"

    def _check_names(self, robot: str) -> None:
        for what, names in (("link", self.links), ("joint", [j.name for j in self.joints])):
            seen = set()
            for n in names:
                if n in seen:
                    raise ConfigError(f"URDF of {robot}: two {what}s named {n!r} (a body and a site of that name?)")
                seen.add(n)

    def xml(self) -> str:
        """The URDF document."""
        out = ['<?xml version="1.0"?>', f"<robot name={quoteattr(self.name)}>", *self._link_xml]
        for j in self.joints:
            x = [f"  <joint name={quoteattr(j.name)} type={quoteattr(j.kind)}>{_origin(j.xyz, j.quat)}"]
            x.append(f"<parent link={quoteattr(j.parent)}/><child link={quoteattr(j.child)}/>")
            if j.kind != "fixed":
                x.append(f'<axis xyz="{_num(j.axis)}"/>')
                # the MJCF gives no velocity limit: 0 here says unknown
                bounds = f'lower="{_num(j.lower)}" upper="{_num(j.upper)}" ' if j.kind != "continuous" else ""
                x.append(f'<limit {bounds}effort="{_num(j.effort)}" velocity="0"/>')
            out.append("".join(x) + "</joint>")
        out.append("</robot>")
        return "\n".join(out) + "\n"

    def transforms(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each movable joint's child link in its parent link at these joint positions (in the order
        of `movable`): translations (n, 3) and quaternions (n, 4, w x y z), as robot_state_publisher
        computes them."""
        positions = np.asarray(positions, dtype=float)
        half = 0.5 * np.where(self._prismatic, 0.0, positions)
        motion = np.concatenate([np.cos(half)[:, None], np.sin(half)[:, None] * self._axis], axis=1)
        xyz = self._p0 + np.where(self._prismatic, positions, 0.0)[:, None] * self._axis_in_parent
        return xyz, quat_mul(self._q0, motion)


def urdf_of(desc: RobotDescription, root_link: str = "base_link") -> str:
    """The URDF document of a robot description (see UrdfTree)."""
    return UrdfTree(desc, root_link).xml()
