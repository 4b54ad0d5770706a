"""Test helper: the HRP-5P-like MJCF with its base welded to the world (and optionally only some
joints left free), as a robot description, plus a bare MuJoCo loop with ideal actuators."""

from __future__ import annotations

import copy

import mujoco
import numpy as np

from hrp_qp_control.controller.config import ControllerConfig
from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.robot.state import RobotState

RIGHT_ARM = ("RSC", "RSP", "RSR", "RSY", "REP", "RWRY", "RWRR", "RWRP", "RHDY")


class FixedBaseRobot:
    def __init__(self, directory, joints=RIGHT_ARM):
        full = RobotDescription.load()
        spec = mujoco.MjSpec.from_file(str(full.model_path))
        keep = set(full.joint_names if joints is None else joints)
        for j in list(spec.joints):
            if j.name not in keep:
                spec.delete(j)  # the free joint too: the base is welded to the world
        for a in list(spec.actuators):
            if a.name not in keep:
                spec.delete(a)
        for el in (*spec.keys, *spec.sensors):
            spec.delete(el)
        for g in list(spec.geoms):
            if g.name == "floor":
                spec.delete(g)
        path = directory / "fixed_base.xml"
        path.write_text(spec.to_xml())
        self.desc = RobotDescription.from_dict(
            {
                "model": str(path),
                "floating_base_body": full.floating_base_body,
                "soles": {},
                "frames": dict(full.frames),
                "gear_ratios": {"default": 100},
            }
        )
        self.m = mujoco.MjModel.from_xml_path(str(path))
        self.d = mujoco.MjData(self.m)
        self.dofs = np.array(
            [self.m.jnt_dofadr[mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in self.desc.joint_names]
        )
        self.qadr = np.array(
            [self.m.jnt_qposadr[mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in self.desc.joint_names]
        )
        self.tick = 0
        full_m = mujoco.MjModel.from_xml_path(str(full.model_path))
        key = full_m.key_qpos[mujoco.mj_name2id(full_m, mujoco.mjtObj.mjOBJ_KEY, full.initial_keyframe)]
        self.halfsit = np.array(
            [
                key[full_m.jnt_qposadr[mujoco.mj_name2id(full_m, mujoco.mjtObj.mjOBJ_JOINT, j)]]
                for j in self.desc.joint_names
            ]
        )

    def random_state(self, rng, spread=0.2, speed=0.5):
        """Half-sitting plus noise, kept 0.1 rad inside the joint ranges (no MuJoCo limit forces)."""
        lo, hi = self.desc.position_limits[:, 0] + 0.1, self.desc.position_limits[:, 1] - 0.1
        q = np.clip(self.halfsit + rng.uniform(-spread, spread, self.desc.nj), lo, hi)
        self.set_state(q, rng.normal(0, speed, self.desc.nj))

    def set_state(self, q, v):
        self.d.qpos[self.qadr] = q
        self.d.qvel[self.dofs] = v
        mujoco.mj_forward(self.m, self.d)

    def state(self) -> RobotState:
        return RobotState(
            t=float(self.d.time), q=self.d.qpos[self.qadr].copy(), v=self.d.qvel[self.dofs].copy(), stamp=self.tick
        )

    def apply(self, tau, steps=5):
        """Ideal actuators: the joint torque is the command."""
        self.d.qfrc_applied[:] = 0.0
        self.d.qfrc_applied[self.dofs] = tau
        for _ in range(steps):
            mujoco.mj_step(self.m, self.d)
        self.tick += 1


def arm_config(tasks=("posture", "right_hand"), **integral) -> ControllerConfig:
    """The default config restricted to the given tasks, without contacts."""
    cfg = copy.deepcopy(ControllerConfig.load())
    cfg.contacts.soles = []
    cfg.tasks = {k: v for k, v in cfg.tasks.items() if k in tasks}
    for t in cfg.tasks.values():
        t.sole = None
        t.active = True
    for k, v in integral.items():
        setattr(cfg.integral, k, v)
    return cfg
