"""Table II's sole contact applied by us: a spring-damper and stick-slip friction at each sole vertex.

The paper's simulation (Simscape Contact Forces Library) puts a penalty sphere at each sole corner:
normal force K d + B d_dot (depth d, no pull), friction mu(v) Fn against the slip velocity with a
static coefficient up to the stick-slip threshold velocity and a kinetic one beyond. MuJoCo's soft
contact cannot be held to that stiffness: its force per unit depth is its reference acceleration
times the contact's effective mass in the constraint metric, which changes with the posture and
the joint friction (see docs/simulator.md). So in the `table2` contact model the sole geoms leave
MuJoCo's collision and this module computes each vertex's force from its depth below the floor
plane and its velocity, at the state of each physics step, and applies it through `xfrc_applied`
on the foot body (force at the vertex = force + moment about the body's centre of mass).

Friction law (continuous stick-slip, as in the Contact Forces Library: no discontinuity at zero
slip): mu(s) = mu_s s / v_th below the threshold v_th, then mu_k + (mu_s - mu_k) exp(1 - s / v_th)
(it equals mu_s at v_th and decays to mu_k). The decay scale is not given by the paper; v_th is
our choice for it. Below v_th this is a viscous friction of slope mu_s Fn / v_th (5e4 N s/m per
vertex under the standing load): stable only with a physics step well under 1 ms.
"""

from __future__ import annotations

import mujoco
import numpy as np

from hrp_qp_control.robot.description import ConfigError, RobotDescription


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a x b of (n, 3) arrays: np.cross's axis handling costs more than the product at
    n = 8, and this runs at every physics step."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=1)


class PenaltyContact:
    def __init__(self, m: mujoco.MjModel, desc: RobotDescription, params, sole_geoms: dict[str, int]):
        self.p = params
        self.sole_names = tuple(sole_geoms)
        sites, sole_index = [], []
        for k, name in enumerate(self.sole_names):
            for v in desc.soles[name].vertex_sites:
                sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, v)
                if sid < 0:
                    raise ConfigError(f"sole '{name}': vertex site '{v}' is not in the model")
                sites.append(sid)
                sole_index.append(k)
        self.sites = np.array(sites)
        self.sole_of_vertex = np.array(sole_index)
        self.bodies = m.site_bodyid[self.sites]
        self.roots = m.body_rootid[self.bodies]
        self.floor_z = self._floor_height(m, sole_geoms)
        for g in sole_geoms.values():  # out of MuJoCo's collision: this model carries the soles
            m.geom_contype[g] = 0
            m.geom_conaffinity[g] = 0
        self.force = np.zeros((len(sites), 3))  # world-frame force of the floor on each vertex
        self.depth = np.zeros(len(sites))

    @staticmethod
    def _floor_height(m, sole_geoms) -> float:
        """Height of the floor: the one horizontal plane geom outside the robot."""
        robot_root = m.body_rootid[m.geom_bodyid[next(iter(sole_geoms.values()))]]
        planes = [
            g
            for g in range(m.ngeom)
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE and m.body_rootid[m.geom_bodyid[g]] != robot_root
        ]
        if len(planes) != 1:
            raise ConfigError(f"contact.model table2 needs exactly one floor plane, the model has {len(planes)}")
        g = planes[0]
        if m.geom_bodyid[g] != 0 or not np.allclose(m.geom_quat[g], [1, 0, 0, 0]):
            raise ConfigError("contact.model table2: the floor plane must be a horizontal world geom")
        return float(m.geom_pos[g][2])

    def friction_coefficient(self, slip: np.ndarray) -> np.ndarray:
        p = self.p
        r = slip / p.stick_slip_velocity
        return np.where(
            r < 1.0, p.friction * r, p.kinetic_friction + (p.friction - p.kinetic_friction) * np.exp(1.0 - r)
        )

    def apply(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        """Forces at the current positions and velocities (call after mj_step1) into xfrc_applied."""
        p = self.p
        pos = d.site_xpos[self.sites]
        cvel = d.cvel[self.bodies]  # [omega, v] of each body at its tree's subtree centre of mass
        vel = cvel[:, 3:] + _cross(cvel[:, :3], pos - d.subtree_com[self.roots])
        depth = self.floor_z - pos[:, 2]
        fn = np.where(depth > 0.0, p.stiffness * depth - p.damping * vel[:, 2], 0.0)
        np.maximum(fn, 0.0, out=fn)  # a penalty contact pushes, never pulls
        slip_v = vel[:, :2]
        slip = np.hypot(slip_v[:, 0], slip_v[:, 1])
        mu = self.friction_coefficient(slip)
        scale = np.divide(mu * fn, slip, out=np.zeros_like(slip), where=slip > 0.0)
        self.force[:, :2] = -scale[:, None] * slip_v
        self.force[:, 2] = fn
        self.depth = depth
        torque = _cross(pos - d.xipos[self.bodies], self.force)
        d.xfrc_applied[self.bodies] = 0.0
        np.add.at(d.xfrc_applied, self.bodies, np.hstack([self.force, torque]))

    def sole_wrenches(self, d: mujoco.MjData, sole_sites: dict[str, int]):
        """Wrench of the floor on each sole about its centre site, in the site frame (as the
        contact sensor of the MuJoCo contact model reads it), and whether any vertex presses."""
        pos = d.site_xpos[self.sites]
        out, touching = {}, {}
        for k, name in enumerate(self.sole_names):
            sel = self.sole_of_vertex == k
            site = sole_sites[name]
            c, R = d.site_xpos[site], d.site_xmat[site].reshape(3, 3)
            f = self.force[sel]
            out[name] = np.concatenate([R.T @ f.sum(axis=0), R.T @ np.cross(pos[sel] - c, f).sum(axis=0)])
            touching[name] = bool(np.any(f[:, 2] > 0.0))
        return out, touching
