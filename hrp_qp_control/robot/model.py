"""The controller's model of the robot: the same MJCF in pinocchio, exact unless asked otherwise.

Paper IV-A: the controller's model has no joint friction and no torque scale, and each link mass
is randomly off by up to 10% (same seed in every run): the experiments and the nodes ask for that
error explicitly (their `mass_error` and `seed`); the library's default is the robot as described.
Rotor inertia is kept: pinocchio reads the MJCF joint `armature` into `model.armature`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .description import ConfigError, RobotDescription

# The paper's link-mass error of the controller's model (section IV-A), for the experiments.
PAPER_MASS_ERROR = 0.10


def build_controller_model(desc: RobotDescription, mass_error: float = 0.0, seed: int | None = 0) -> pin.Model:
    """The pinocchio model of the robot's MJCF, optionally with the paper's link-mass errors.

    Each link's mass and rotational inertia are scaled together by a factor drawn from
    U[1 - mass_error, 1 + mass_error] (the link's shape and CoM kept), as in the paper's section IV-A
    (mass_error 0.10, PAPER_MASS_ERROR).

    Args:
        desc: the robot description (its MJCF and armature).
        mass_error: the largest relative error of a link's mass; 0 (the default) or seed None
            gives the exact model.
        seed: the random generator's seed (the same seed gives the same errors).

    Returns:
        the controller's model.

    Raises:
        ValueError: mass_error outside [0, 1).
    """
    model = pin.buildModelFromMJCF(str(desc.model_path))
    _check_armature(desc, model)
    if mass_error and seed is not None:
        if not 0 <= mass_error < 1:
            raise ValueError(f"mass_error must be in [0, 1), got {mass_error}")
        factors = np.random.default_rng(seed).uniform(1 - mass_error, 1 + mass_error, model.njoints - 1)
        for i, k in enumerate(factors, start=1):
            I = model.inertias[i]
            # Scaling mass and rotational inertia together keeps the link's shape and CoM.
            model.inertias[i] = pin.Inertia(k * I.mass, I.lever.copy(), k * I.inertia)
    return model


def link_masses(model: pin.Model) -> np.ndarray:
    """Mass attached to each joint of the model (links lumped per joint), universe excluded."""
    return np.array([model.inertias[i].mass for i in range(1, model.njoints)])


def _check_armature(desc: RobotDescription, model: pin.Model) -> None:
    idx = joint_map(desc, model).v_idx
    if not np.allclose(model.armature[idx], desc.armature):
        model.armature[idx] = desc.armature


@dataclass(frozen=True)
class JointMap:
    """Where the description's joints and frames live in a pinocchio model."""

    q_idx: np.ndarray  # (nj,) index into q of each description joint
    v_idx: np.ndarray  # (nj,) index into v of each description joint
    frame_ids: dict[str, int]  # description frame name -> pinocchio frame id
    sole_frame_ids: dict[str, int]  # sole name -> pinocchio frame id of its centre site
    sole_vertex_frame_ids: dict[str, tuple[int, ...]]
    identity: bool  # description joint order equals pinocchio's (q[7:] needs no permutation)


def joint_map(desc: RobotDescription, model: pin.Model) -> JointMap:
    q_list, v_list = [], []
    for name in desc.joint_names:
        if not model.existJointName(name):
            raise ConfigError(f"joint '{name}' is not in the pinocchio model of {desc.model_path.name}")
        j = model.getJointId(name)
        if model.joints[j].nv != 1:
            raise ConfigError(f"joint '{name}' is not a 1-dof joint in pinocchio")
        q_list.append(model.joints[j].idx_q)
        v_list.append(model.joints[j].idx_v)

    def frame(name: str) -> int:
        if not model.existFrame(name):
            raise ConfigError(f"frame '{name}' is not in the pinocchio model of {desc.model_path.name}")
        return model.getFrameId(name)

    q_idx, v_idx = np.array(q_list), np.array(v_list)
    nj = len(desc.joint_names)
    return JointMap(
        q_idx=q_idx,
        v_idx=v_idx,
        frame_ids={k: frame(t) for k, t in desc.frames.items()},
        sole_frame_ids={s.name: frame(s.center_site) for s in desc.soles.values()},
        sole_vertex_frame_ids={s.name: tuple(frame(v) for v in s.vertex_sites) for s in desc.soles.values()},
        identity=bool(np.array_equal(v_idx, np.arange(6, 6 + nj)) and np.array_equal(q_idx, np.arange(7, 7 + nj))),
    )


def start_configuration(desc: RobotDescription, model: pin.Model) -> np.ndarray:
    """The pinocchio configuration of the robot's start: its initial keyframe (the MJCF's qpos0 when
    it has none), the floating base in pinocchio's convention (quaternion x, y, z, w)."""
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(desc.model_path))
    d = mujoco.MjData(m)
    key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, desc.initial_keyframe) if desc.initial_keyframe else -1
    if key >= 0:
        mujoco.mj_resetDataKeyframe(m, d, key)
    q = pin.neutral(model)
    if model.nq > len(desc.joint_names):  # the floating base: MuJoCo's free joint [p, qw, qx, qy, qz]
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, desc.floating_base_body)
        a = m.jnt_qposadr[m.body_jntadr[b]]
        q[:3], q[3:6], q[6] = d.qpos[a : a + 3], d.qpos[a + 4 : a + 7], d.qpos[a + 3]
    for name, i in zip(desc.joint_names, joint_map(desc, model).q_idx):
        q[i] = d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]]
    return q
