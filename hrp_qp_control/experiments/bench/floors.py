"""The floors of a control step, measured on our own problem at the states of a benchmark run.

- pinocchio: the quantities our tick needs, each computed once: M (crba), the nonlinear effects,
  the Jacobians and classical drifts of the controller's contact and task frames, the CoM Jacobian,
  the Coriolis matrix in passivity mode (L = C + K), and with an integral term the Cholesky
  factorisation of M and one solve (M^-1 L s of (31) and (34));
- QP: one cold solve of the tick's QP (the very arrays our controller solved) by a fresh solver
  object of the configured backend (`qp.solver`), our settings.
Both are timed per tick; the floor of a tick is their sum.

Beside them, `OurPinocchioCalls` times the pinocchio calls our tick makes, as it makes them (the
same functions in the same order on a RobotDynamics of its own: its update, the Coriolis matrix,
the Cholesky solve, and without the compiled kernels each active frame task's log3 (with an
orientation), Jacobian and drift, each sole's force-map Jacobian and, in contact, its Jacobian,
log3 and drift): our own code minus that is the Python and numpy around the calls.
"""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin
from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.controller.qp.solver import make_solver
from hrp_qp_control.robot.dynamics import RobotDynamics
from hrp_qp_control.controller.tasks import FrameTask, OrientationTask, PoseTask, PositionTask

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
LOCAL = pin.ReferenceFrame.LOCAL


def controller_frames(ctrl: WholeBodyController) -> list[int]:
    """Frame ids of the contact soles and of the frame tasks (each once)."""
    fids = [c.frame_id for c in ctrl.soles.values()]
    fids += [t.frame_id for t in ctrl.tasks.values() if isinstance(t, FrameTask)]
    return list(dict.fromkeys(fids))


class PinocchioFloor:
    def __init__(self, model: pin.Model, frame_ids: list[int], coriolis: bool = False, mass_solve: bool = False):
        self.model, self.data = model, model.createData()
        self.frame_ids = frame_ids
        self.coriolis, self.mass_solve = coriolis, mass_solve
        self._zero = np.zeros(model.nv)

    def __call__(self, q: np.ndarray, v: np.ndarray) -> float:
        """Seconds to compute the quantities at (q, v)."""
        model, data = self.model, self.data
        t0 = time.perf_counter()
        pin.crba(model, data, q)
        pin.nonLinearEffects(model, data, q, v)
        pin.forwardKinematics(model, data, q, v, self._zero)  # a = 0: classical drifts
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        for fid in self.frame_ids:
            pin.getFrameJacobian(model, data, fid, LWA)
            pin.getFrameClassicalAcceleration(model, data, fid, LWA)
        pin.jacobianCenterOfMass(model, data, q)
        if self.coriolis:
            pin.computeCoriolisMatrix(model, data, q, v)
        if self.mass_solve:
            pin.cholesky.decompose(model, data)
            pin.cholesky.solve(model, data, v)
        return time.perf_counter() - t0


class OurPinocchioCalls:
    """Seconds of the pinocchio calls of our tick at (q, v), on a RobotDynamics of its own: the
    same functions in the tick's order, without the tick's own array work around them (placing
    the results in the task rows, the orientation error's product): the update; the Coriolis
    matrix (passivity) and the Cholesky solve (with an integral term); per active frame task (the
    stack's order) log3 for an orientation or pose task, then its Jacobian and drift
    (LOCAL_WORLD_ALIGNED), unless the stack's frame tasks are compiled (TaskStack.frame_tasks:
    their rows from the joint Jacobians in place, no call of their own); without the compiled
    formulation per sole its LOCAL Jacobian (the force map) and, in contact, its
    LOCAL_WORLD_ALIGNED Jacobian, log3 and drift (the compiled one, controller/qp/kernels.py, makes them
    from the joint Jacobians in place). The CoM and posture tasks make none."""

    def __init__(self, ctrl: WholeBodyController):
        self.ctrl = ctrl
        self.dyn = RobotDynamics(ctrl.dyn.model)
        self._R = np.eye(3)

    def _frame_tasks(self) -> list[tuple[int, bool]]:
        """(frame id, orientation) of each active frame task, in the stack's order."""
        calls: list[tuple[int, bool]] = []
        for t in self.ctrl.tasks.values():
            if t.active and isinstance(t, (PoseTask, OrientationTask)):
                calls.append((t.frame_id, True))
            elif t.active and isinstance(t, PositionTask) and t.frame_id is not None:
                calls.append((t.frame_id, False))
        return calls

    def __call__(self, q: np.ndarray, v: np.ndarray) -> float:
        ctrl, dyn, R = self.ctrl, self.dyn, self._R
        model, data = dyn.model, dyn.data
        tasks = self._frame_tasks() if ctrl.stack.frame_tasks is None else []
        soles = [(c.frame_id, c.in_qp) for c in ctrl.soles.values()]
        compiled = ctrl.formulation.compiled
        t0 = time.perf_counter()
        dyn.update(q, v)
        if ctrl.integral.mode == "passivity":
            dyn.C  # noqa: B018  # computed on read
        if ctrl.integral.mode != "none":
            dyn.solve_mass(v)
        for fid, orientation in tasks:
            if orientation:
                pin.log3(R)
            pin.getFrameJacobian(model, data, fid, LWA)
            pin.getFrameClassicalAcceleration(model, data, fid, LWA).vector  # noqa: B018
        # the soles through the constraint protocol: every force map, then each one's rows (34)
        for fid, _ in soles if not compiled else ():
            pin.getFrameJacobian(model, data, fid, LOCAL)
        for fid, in_qp in soles if not compiled else ():
            if in_qp:
                pin.log3(R)
                pin.getFrameJacobian(model, data, fid, LWA)
                pin.getFrameClassicalAcceleration(model, data, fid, LWA).vector  # noqa: B018
        return time.perf_counter() - t0


def cold_qp_solve(problem, settings) -> tuple[float, bool]:
    """(seconds, solved) for one solve of `problem` (a QPProblem) by a new solver of the configured
    backend (`settings.solver`, controller/qp/solver.py; its construction outside the timed region)."""
    qp = make_solver(problem.H.shape[0], problem.C.shape[0], settings)
    t0 = time.perf_counter()
    ok = qp.solve(problem)
    return time.perf_counter() - t0, ok


class FloorProbe:
    """`on_tick` of a benchmark run: times both floors right after each controller step."""

    def __init__(self, ctrl: WholeBodyController, steps: int):
        self.ctrl = ctrl
        mode = ctrl.integral.mode
        self.pinocchio = PinocchioFloor(
            ctrl.dyn.model, controller_frames(ctrl), coriolis=mode == "passivity", mass_solve=mode != "none"
        )
        self.calls = OurPinocchioCalls(ctrl)
        self.pin_s = np.zeros(steps)
        self.calls_s = np.zeros(steps)
        self.qp_s = np.zeros(steps)
        self.unsolved = 0
        self.n = 0

    def __call__(self, k: int, state) -> None:
        dyn, qp = self.ctrl.dyn, self.ctrl.qp
        self.pin_s[k] = self.pinocchio(dyn.q, dyn.v)
        self.calls_s[k] = self.calls(dyn.q, dyn.v)
        self.qp_s[k], solved = cold_qp_solve(qp.problem, qp.settings)
        self.unsolved += not solved
        self.n = k + 1
