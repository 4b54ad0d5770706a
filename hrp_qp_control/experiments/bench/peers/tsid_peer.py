"""TSID's whole-body torque controller on the common benchmark scenario.

Runs in its own venv (pin 4.1.0 with tsid 1.10.0 built from source against it). The model is
pinocchio.buildModelFromMJCF of the scenario's MJCF (its free joint is the floating base, its
armature is in pinocchio's crba, so TSID's own rotor-inertia terms stay zero). Formulation as
TSID's biped examples build it: InverseDynamicsFormulationAccForce with the two soles as rigid
Contact6d (four corner points each, friction cones), TaskComEquality, TaskSE3Equality for the
hands (position) and for base and chest (orientation), TaskJointPosture to half-sitting,
TaskActuationBounds from the motors, solved by eiquadprog (SolverHQuadProgFast).

python tsid_peer.py --model PATH --steps N --repeats R [--json FILE] [--torque-scale S]
"""

from __future__ import annotations

import sys
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pinocchio
import tsid

sys.path.insert(0, str(Path(__file__).resolve().parent))
import scenario as sc  # noqa: E402  (a sibling file: this script runs outside the package)

# Gains and weights, tuned on this scenario (kd = 2 sqrt(kp): critically damped).
COM_KP, COM_WEIGHT = 400.0, 100.0
HAND_KP, HAND_WEIGHT = 400.0, 10.0
ORIENTATION_KP, ORIENTATION_WEIGHT = 400.0, 10.0
CONTACT_KP = 400.0
POSTURE_KP, POSTURE_WEIGHT = 100.0, 1e-2
FORCE_REGULARIZATION_WEIGHT = 1e-5
MIN_NORMAL_FORCE, MAX_NORMAL_FORCE = 0.0, 3000.0  # N per sole
POSITION_MASK = np.array([1.0, 1, 1, 0, 0, 0])
ORIENTATION_MASK = np.array([0.0, 0, 0, 1, 1, 1])


def _gains(task, kp: float, n: int) -> None:
    task.setKp(kp * np.ones(n))
    task.setKd(2.0 * np.sqrt(kp) * np.ones(n))


class TsidController:
    def __init__(self, scenario: sc.Scenario):
        model = pinocchio.buildModelFromMJCF(scenario.model_path)
        names = [model.names[i] for i in range(2, model.njoints)]
        if names != scenario.joint_names:
            raise RuntimeError("pinocchio joint order differs from the MuJoCo actuator order")
        self.robot = tsid.RobotWrapper(model, False)
        robot = self.robot
        q, v = scenario.state()
        self.formulation = tsid.InverseDynamicsFormulationAccForce("tsid", robot, False)
        form = self.formulation
        form.computeProblemData(0.0, q, v)
        data = form.data()

        self.contacts = []
        for side, site in scenario.robot.sole_center_sites.items():
            contact = tsid.Contact6d(
                f"contact_{side}",
                robot,
                site,
                self._sole_corners(scenario, side),
                np.array([0.0, 0, 1]),
                scenario.friction,
                MIN_NORMAL_FORCE,
                MAX_NORMAL_FORCE,
            )
            _gains(contact, CONTACT_KP, 6)
            contact.setReference(robot.framePosition(data, model.getFrameId(site)))
            form.addRigidContact(contact, FORCE_REGULARIZATION_WEIGHT)
            self.contacts.append(contact)

        self.com_task = tsid.TaskComEquality("task-com", robot)
        _gains(self.com_task, COM_KP, 3)
        form.addMotionTask(self.com_task, COM_WEIGHT, 1, 0.0)
        self.com_sample = tsid.TrajectorySample(3)

        self.hand_tasks = {}
        for side, site in scenario.robot.hand_sites.items():
            task = tsid.TaskSE3Equality(f"task-{side}-hand", robot, site)
            _gains(task, HAND_KP, 6)
            task.setMask(POSITION_MASK)
            form.addMotionTask(task, HAND_WEIGHT, 1, 0.0)
            # The 12-vector of an SE3 sample: translation, then the rotation column by column.
            sample = tsid.TrajectorySample(12, 6)
            sample.value(self._se3_vector(robot.framePosition(data, model.getFrameId(site))))
            task.setReference(sample)
            self.hand_tasks[side] = (task, sample)

        self.orientation_tasks = []
        for frame in (scenario.robot.base_body, scenario.robot.chest_body):
            task = tsid.TaskSE3Equality(f"task-{frame}-orientation", robot, frame)
            _gains(task, ORIENTATION_KP, 6)
            task.setMask(ORIENTATION_MASK)
            form.addMotionTask(task, ORIENTATION_WEIGHT, 1, 0.0)
            held = tsid.TrajectorySE3Constant(f"traj-{frame}", robot.framePosition(data, model.getFrameId(frame)))
            task.setReference(held.computeNext())
            self.orientation_tasks.append(task)

        posture = tsid.TaskJointPosture("task-posture", robot)
        _gains(posture, POSTURE_KP, robot.na)
        form.addMotionTask(posture, POSTURE_WEIGHT, 1, 0.0)
        posture.setReference(tsid.TrajectoryEuclidianConstant("traj-posture", scenario.q_halfsit[7:]).computeNext())
        self.posture = posture

        self.actuation_bounds = tsid.TaskActuationBounds("task-actuation-bounds", robot)
        self.actuation_bounds.setBounds(-scenario.torque_limit, scenario.torque_limit)
        form.addActuationTask(self.actuation_bounds, 1.0, 0, 0.0)

        self.solver = tsid.SolverHQuadProgFast("qp solver")
        self.solver.resize(form.nVar, form.nEq, form.nIn)

    @staticmethod
    def _sole_corners(scenario: sc.Scenario, side: str) -> np.ndarray:
        """(3, 4) sole vertices in the sole-centre frame, from the MJCF sites."""
        sid = scenario.site_ids[scenario.robot.sole_center_sites[side]]
        center = scenario.data.site_xpos[sid]
        rot = scenario.data.site_xmat[sid].reshape(3, 3)
        return np.array([rot.T @ (scenario.site_pos(s) - center) for s in scenario.robot.sole_vertex_sites[side]]).T

    @staticmethod
    def _se3_vector(placement) -> np.ndarray:
        return np.concatenate([placement.translation, placement.rotation.flatten(order="F")])

    def step(self, q: np.ndarray, v: np.ndarray, t: float, targets: sc.Targets) -> np.ndarray:
        com, dcom, ddcom = targets.com
        self.com_sample.value(com)
        self.com_sample.derivative(dcom)
        self.com_sample.second_derivative(ddcom)
        self.com_task.setReference(self.com_sample)
        for side, (task, sample) in self.hand_tasks.items():
            p, dp, ddp = targets.hands[side]
            value = sample.value()
            value[:3] = p
            sample.value(value)
            sample.derivative(np.concatenate([dp, np.zeros(3)]))
            sample.second_derivative(np.concatenate([ddp, np.zeros(3)]))
            task.setReference(sample)
        problem = self.formulation.computeProblemData(t, q, v)
        solution = self.solver.solve(problem)
        if solution.status != 0:
            raise RuntimeError(f"TSID QP failed (status {solution.status}) at t = {t:.3f} s")
        return self.formulation.getActuatorForces(solution)


if __name__ == "__main__":
    sys.exit(sc.main("tsid", version("tsid"), TsidController))
