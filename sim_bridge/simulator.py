"""MuJoCo simulation of a torque-controlled humanoid, read out in pinocchio's convention.

`Simulator.step(tau_cmd, n)` holds a joint torque command (description joint order) for n physics
steps and runs the actuator model at every one of them (friction depends on the velocity).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from hrp_qp_control.estimation.imu import ImuReading
from hrp_qp_control.robot.description import ConfigError, RobotDescription
from hrp_qp_control.robot.state import mujoco_to_pinocchio

from .actuator import ActuatorModel
from .params import ContactParams, SimParams, contact_solref
from .penalty_contact import PenaltyContact
from .sensors import Encoders, Imu


# The joint friction is handed to MuJoCo as velocity-dependent joint damping (see ActuatorModel),
# up to ~5e4 N m s/rad at rest. `implicitfast` integrates that damping implicitly but solves the
# contact forces in the undamped metric M, so the nearly locked joints and the contact solve
# disagree and the soles chatter (standing: +-230 N std on the total normal force). `discrete`
# solves constraints and implicit damping together in M + h D: the same robot stands with a
# steady 1028 N. Without friction the two integrators agree.
INTEGRATORS = {
    "discrete": mujoco.mjtIntegrator.mjINT_DISCRETE,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
}


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (np.cross costs more than the rest of the read-out)."""
    return np.stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ],
        axis=-1,
    )


@dataclass
class SimState:
    t: float
    q: np.ndarray  # (7 + nj,) pinocchio [p, quat xyzw, qj], joints in description order
    v: np.ndarray  # (6 + nj,) pinocchio [v_body, omega_body, qjdot]
    tau_applied: np.ndarray  # (nj,) joint torque the actuators applied over the last step
    base_pos: np.ndarray  # (3,) world
    base_quat: np.ndarray  # (4,) xyzw, base to world
    base_lin_vel: np.ndarray  # (3,) base frame
    base_ang_vel: np.ndarray  # (3,) base frame
    sole_wrenches: dict[str, np.ndarray]  # name -> (6,) [force, torque] on the sole, sole-site frame
    sole_contacts: dict[str, bool]


class Simulator:
    """The robot in MuJoCo with the paper's actuator model (section IV-A: torque scale, motor
    friction through the gear) and the chosen contact model; its state in pinocchio's convention."""

    def __init__(self, desc: RobotDescription, params: SimParams = SimParams()):
        """The robot's MuJoCo model and data, at its initial posture.

        Args:
            desc: the robot description (its MJCF).
            params: the simulator's parameters (load_sim_params: the packaged file's).
        """
        self.desc = desc
        self.params = params
        self.mj_model = mujoco.MjModel.from_xml_path(str(desc.model_path))
        m = self.mj_model
        m.opt.timestep = params.physics_dt
        m.opt.integrator = INTEGRATORS[params.integrator]
        # Joint torques go through qfrc_applied (the MJCF's motors stay at ctrl = 0).
        self.mj_data = mujoco.MjData(m)
        self.physics_dt = params.physics_dt

        jid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in desc.joint_names]
        self._qadr = np.array([m.jnt_qposadr[j] for j in jid])
        self._dadr = np.array([m.jnt_dofadr[j] for j in jid])
        root = m.body_jntadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, desc.floating_base_body)]
        if root < 0 or m.jnt_type[root] != mujoco.mjtJoint.mjJNT_FREE:
            raise ConfigError(f"floating_base_body '{desc.floating_base_body}' has no free joint")
        self._root_q = m.jnt_qposadr[root]
        self._root_v = m.jnt_dofadr[root]
        self._base_damping = m.dof_damping[self._dadr].copy()

        self.actuator = ActuatorModel(params.actuator, desc.gear_ratios, desc.torque_limits)
        self._sole_geom = {s.name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, s.geom) for s in desc.soles.values()}
        self._sole_site = {
            s.name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s.center_site) for s in desc.soles.values()
        }
        self._sole_of_geom = np.full(m.ngeom, -1)  # geom id -> index in _sole_geom, -1 not a sole
        self._sole_of_geom[list(self._sole_geom.values())] = np.arange(len(self._sole_geom))
        self.contact_solref, self.contact_solimp = self._apply_contact(params.contact)
        # table2: the soles leave MuJoCo's collision; their forces are applied between mj_step1 and 2
        self.penalty = (
            PenaltyContact(m, desc, params.contact, self._sole_geom) if params.contact.model == "table2" else None
        )

        self._tau_applied = np.zeros(desc.nj)  # actuator joint torque of the last physics step
        self._qdot, self._damping = np.zeros(desc.nj), np.zeros(desc.nj)
        # what a robot senses of the floating base and the joints (sim_bridge/sensors.py)
        self.imu = Imu(params.imu, m.opt.gravity)
        self.encoders = Encoders(params.encoders)
        self.reset()

    # -- set-up -----------------------------------------------------------------------------------
    def _apply_contact(self, c: ContactParams):
        """Sole geoms get Table II's contact; MuJoCo mixes a pair's solref by solmix weights and
        takes the larger friction, so the floor (any geom the soles touch) gets the same friction."""
        m = self.mj_model
        n_vertices = sum(len(s.vertex_sites) for s in self.desc.soles.values())
        vertex_mass = c.vertex_mass or float(np.sum(m.body_mass)) / max(n_vertices, 1)
        k, b, _ = contact_solref(c, vertex_mass, self.physics_dt)
        solref = np.array([k, b])
        solimp = np.array([c.impedance, c.impedance, 0.001, 0.5, 2.0])
        for g in self._sole_geom.values():
            m.geom_solref[g] = solref
            m.geom_solimp[g] = solimp
            m.geom_solmix[g] = 1e6  # the soles' parameters win the mix against the floor's
            m.geom_friction[g, 0] = c.friction
            m.geom_condim[g] = c.condim
        sole_bodies = {m.geom_bodyid[g] for g in self._sole_geom.values()}
        robot_root = m.body_rootid[next(iter(sole_bodies))]
        for g in range(m.ngeom):
            if m.body_rootid[m.geom_bodyid[g]] != robot_root and m.geom_conaffinity[g]:
                m.geom_friction[g, 0] = c.friction
        return solref, solimp

    def reset(self, keyframe: str | None = None) -> None:
        """Back to a keyframe (default the robot's initial posture), at rest, time 0.

        Raises:
            ConfigError: no such keyframe.
        """
        m, d = self.mj_model, self.mj_data
        key = keyframe if keyframe is not None else self.desc.initial_keyframe
        if key:
            k = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, key)
            if k < 0:
                raise ConfigError(f"keyframe '{key}' is not in {self.desc.model_path.name}")
            mujoco.mj_resetDataKeyframe(m, d, k)
        else:
            mujoco.mj_resetData(m, d)
        m.dof_damping[self._dadr] = self._base_damping
        self._tau_applied[:] = 0.0
        self.imu.reset()
        self.encoders.reset()
        mujoco.mj_forward(m, d)
        if self.penalty is not None:  # the read-out's sole forces before the first step
            self.penalty.apply(m, d)

    # -- stepping ---------------------------------------------------------------------------------
    def step(self, tau_cmd: np.ndarray, n_steps: int = 1) -> None:
        """Hold the joint torque command for n physics steps (actuator model at each)."""
        m, d, act = self.mj_model, self.mj_data, self.actuator
        tau_motor = act.motor_torque_command(np.asarray(tau_cmd, dtype=float))
        dadr, qdot, damping = self._dadr, self._qdot, self._damping
        d.qfrc_applied[dadr] = tau_motor
        if not act.has_friction and self.penalty is None:
            self._tau_applied[:] = tau_motor
            mujoco.mj_step(m, d, n_steps)
            return
        c = np.zeros(self.desc.nj)
        for _ in range(n_steps):
            if act.has_friction:
                # friction as implicit joint damping (see ActuatorModel): -c(qdot_k) qdot_{k+1}
                np.take(d.qvel, dadr, out=qdot)
                c = act.friction_damping(qdot)
                np.add(self._base_damping, c, out=damping)
                m.dof_damping[dadr] = damping
            if self.penalty is None:
                mujoco.mj_step(m, d)
            else:
                mujoco.mj_step1(m, d)
                self.penalty.apply(m, d)
                mujoco.mj_step2(m, d)
        np.take(d.qvel, dadr, out=qdot)
        np.multiply(c, qdot, out=self._tau_applied)
        np.subtract(tau_motor, self._tau_applied, out=self._tau_applied)

    # -- read-out ---------------------------------------------------------------------------------
    def state(self) -> SimState:
        """The state now: (q, v) in pinocchio's convention, the applied torques, the measured sole
        wrenches and contacts."""
        d = self.mj_data
        rq, rv = self._root_q, self._root_v
        qpos = np.concatenate([d.qpos[rq : rq + 7], d.qpos[self._qadr]])
        qvel = np.concatenate([d.qvel[rv : rv + 6], d.qvel[self._dadr]])
        q, v = mujoco_to_pinocchio(qpos, qvel)
        wrenches, contacts = self.sole_wrenches()
        return SimState(
            t=float(d.time),
            q=q,
            v=v,
            tau_applied=self._tau_applied.copy(),
            base_pos=q[:3].copy(),
            base_quat=q[3:7].copy(),
            base_lin_vel=v[:3].copy(),
            base_ang_vel=v[3:6].copy(),
            sole_wrenches=wrenches,
            sole_contacts=contacts,
        )

    def imu_reading(self) -> ImuReading:
        """The base link's IMU sample now (read once per control tick: its accelerometer is the mean
        specific force since the previous read)."""
        d, rq, rv = self.mj_data, self._root_q, self._root_v
        q, v = mujoco_to_pinocchio(d.qpos[rq : rq + 7], d.qvel[rv : rv + 6])
        return self.imu.read(float(d.time), q, v)

    def measured_joint_positions(self, positions: np.ndarray) -> np.ndarray:
        """The encoders' reading of the joint positions `positions` (a SimState's q[7:]) now."""
        return self.encoders.read(float(self.mj_data.time), positions)

    def sole_wrenches(self) -> tuple[dict[str, np.ndarray], dict[str, bool]]:
        """Sum of each sole geom's contact forces, as the wrench the environment applies to the
        sole, about the sole centre site and in its frame (what an ideal sole F/T sensor reads).
        One vectorised pass over the contacts touching any sole."""
        m, d = self.mj_model, self.mj_data
        if self.penalty is not None:
            return self.penalty.sole_wrenches(d, self._sole_site)
        con = d.contact
        s1, s2 = self._sole_of_geom[con.geom1], self._sole_of_geom[con.geom2]
        on = np.flatnonzero((s1 >= 0) | (s2 >= 0))
        cf = np.empty((on.size, 6))
        for row, i in zip(cf, on):
            mujoco.mj_contactForce(m, d, int(i), row)  # contact frame: normal, tangents
        # frame rows are the contact axes in world: world vector = frame^T cf
        frame = con.frame[on].reshape(-1, 3, 3)
        f_world = np.matmul(cf[:, None, :3], frame)[:, 0]
        t_origin = np.matmul(cf[:, None, 3:], frame)[:, 0] + _cross(con.pos[on], f_world)
        # MuJoCo's contact force acts on geom2: +1 for the sole as geom2, -1 as geom1
        soles = np.arange(len(self._sole_geom))[:, None]
        sign = (s2[on] == soles).astype(float) - (s1[on] == soles)
        forces, torques = sign @ f_world, sign @ t_origin
        pressed = np.abs(sign) @ (cf[:, 0] > 0.0)
        out, touching = {}, {}
        for k, name in enumerate(self._sole_geom):
            site = self._sole_site[name]
            p_site, R_site = d.site_xpos[site], d.site_xmat[site].reshape(3, 3)
            torque = torques[k] - _cross(p_site, forces[k])  # about the sole centre
            out[name] = np.concatenate([R_site.T @ forces[k], R_site.T @ torque])
            touching[name] = bool(pressed[k] > 0)
        return out, touching

    def fallen(self) -> bool:
        """Base below the description's min height, or tilted beyond its max tilt."""
        d = self.mj_data
        rq = self._root_q
        if d.qpos[rq + 2] < self.desc.min_base_height:
            return True
        w, x, y, _z = d.qpos[rq + 3 : rq + 7]
        cos_tilt = 1.0 - 2.0 * (x * x + y * y)  # world z . base z
        return cos_tilt < np.cos(np.deg2rad(self.desc.max_tilt_deg))

    def open_viewer(self, warn):
        """MuJoCo's passive viewer on this simulation; None without a display (said through `warn`)."""
        import os

        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            warn("viewer: no display; running headless")
            return None
        import mujoco.viewer

        return mujoco.viewer.launch_passive(self.mj_model, self.mj_data)
