"""PlaCo's whole-body torque controller (DynamicsSolver) on the common benchmark scenario.

Runs in its own venv (placo 0.10 pins pinocchio 3.8). PlaCo loads the MJCF directly
(placo.Flags.mjcf goes through pinocchio's MJCF parser, armature and effort limits included).
Tasks as PlaCo's examples build a standing humanoid: each sole a hard frame task with a planar
(unilateral, friction-bounded) contact, soft CoM, hand position, base and chest orientation tasks,
a soft posture task to half-sitting, and the motors' torque limits.

python placo_peer.py --model PATH --steps N --repeats R [--json FILE] [--torque-scale S]
"""

from __future__ import annotations

import os
import sys
from contextlib import contextmanager
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pinocchio
import placo

sys.path.insert(0, str(Path(__file__).resolve().parent))
import scenario as sc  # noqa: E402  (a sibling file: this script runs outside the package)

# Task gains and weights, tuned on this scenario (kd = 2 sqrt(kp) everywhere: critically damped).
COM_KP, COM_WEIGHT = 400.0, 100.0
HAND_KP, HAND_WEIGHT = 400.0, 10.0
ORIENTATION_KP, ORIENTATION_WEIGHT = 400.0, 10.0
FOOT_KP = 400.0
POSTURE_KP, POSTURE_WEIGHT = 100.0, 1e-2
CONTACT_WEIGHT_MOMENTS = 1e-3
# PlaCo regularises torques (1e-3 by default); a 105 kg robot needs it far lower, as PlaCo's
# example for its heavy robot (megabot) does, or the cost fights gravity compensation.
TORQUE_COST = 1e-6


@contextmanager
def stdout_to_stderr():
    """PlaCo's C++ loader logs on stdout; the peer's stdout carries only its JSON report."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


class PlacoController:
    def __init__(self, scenario: sc.Scenario):
        with stdout_to_stderr():
            self.robot = placo.RobotWrapper(scenario.model_path, placo.Flags.mjcf | placo.Flags.ignore_collisions)
        model = self.robot.model
        # pinocchio 3.8's MJCF parser keeps the floating body's <body pos> as the free joint's
        # placement, on top of the free joint's absolute position (MuJoCo's qpos): drop it.
        model.jointPlacements[1] = pinocchio.SE3.Identity()
        names = [model.names[i] for i in range(2, model.njoints)]
        if names != scenario.joint_names:
            raise RuntimeError("pinocchio joint order differs from the MuJoCo actuator order")
        q, v = scenario.state()
        self._set_state(q, v)

        self.solver = placo.DynamicsSolver(self.robot)
        self.solver.dt = sc.CONTROL_PERIOD
        self.solver.torque_cost = TORQUE_COST
        for joint, limit in zip(scenario.joint_names, scenario.torque_limit):
            self.robot.set_torque_limit(joint, float(limit))
        self.solver.enable_torque_limits(True)

        targets = scenario.targets()
        self.com_task = self.solver.add_com_task(targets.com[0])
        self._configure(self.com_task, "com", COM_KP, COM_WEIGHT)

        self.hand_tasks = {}
        for side, site in scenario.robot.hand_sites.items():
            task = self.solver.add_position_task(site, targets.hands[side][0])
            self._configure(task, f"{side}_hand", HAND_KP, HAND_WEIGHT)
            self.hand_tasks[side] = task

        for frame, rot in (
            (scenario.robot.base_body, scenario.base_rot0),
            (scenario.robot.chest_body, scenario.chest_rot0),
        ):
            task = self.solver.add_orientation_task(frame, rot)
            self._configure(task, frame, ORIENTATION_KP, ORIENTATION_WEIGHT)

        self.feet = []
        for side, site in scenario.robot.sole_center_sites.items():
            foot = self.solver.add_frame_task(site, self.robot.get_T_world_frame(site))
            foot.configure(f"{side}_foot", "hard", 1.0, 1.0)
            for sub in (foot.position(), foot.orientation()):
                sub.kp = FOOT_KP
            contact = self.solver.add_planar_contact(foot)
            contact.length, contact.width = self._sole_size(scenario, side)
            contact.mu = scenario.friction
            contact.weight_moments = CONTACT_WEIGHT_MOMENTS
            self.feet.append((foot, contact))

        self.posture = self.solver.add_joints_task()
        self.posture.set_joints({j: float(x) for j, x in zip(scenario.joint_names, scenario.q_halfsit[7:])})
        self._configure(self.posture, "posture", POSTURE_KP, POSTURE_WEIGHT)

    @staticmethod
    def _configure(task, name: str, kp: float, weight: float) -> None:
        task.configure(name, "soft", weight)
        task.kp = kp

    @staticmethod
    def _sole_size(scenario: sc.Scenario, side: str) -> tuple[float, float]:
        """Length (x) and width (y) of the sole rectangle from its vertex sites, in the sole frame."""
        center = scenario.data.site_xpos[scenario.site_ids[scenario.robot.sole_center_sites[side]]]
        rot = scenario.data.site_xmat[scenario.site_ids[scenario.robot.sole_center_sites[side]]].reshape(3, 3)
        local = np.array([rot.T @ (scenario.site_pos(s) - center) for s in scenario.robot.sole_vertex_sites[side]])
        return float(np.ptp(local[:, 0])), float(np.ptp(local[:, 1]))

    def _set_state(self, q: np.ndarray, v: np.ndarray) -> None:
        self.robot.state.q = q
        self.robot.state.qd = v
        self.robot.update_kinematics()

    def step(self, q: np.ndarray, v: np.ndarray, t: float, targets: sc.Targets) -> np.ndarray:
        self._set_state(q, v)
        com, dcom, ddcom = targets.com
        self.com_task.target_world = com
        self.com_task.dtarget_world = dcom
        self.com_task.ddtarget_world = ddcom
        for side, task in self.hand_tasks.items():
            p, dp, ddp = targets.hands[side]
            task.target_world = p
            task.dtarget_world = dp
            task.ddtarget_world = ddp
        result = self.solver.solve(False)
        if not result.success:
            raise RuntimeError(f"PlaCo QP failed at t = {t:.3f} s")
        return result.tau[6:].copy()


if __name__ == "__main__":
    sys.exit(sc.main("placo", version("placo"), PlacoController))
