"""Whole-body QP controller with integral gains (Cisneros et al., IROS 2018, sections II-III).

Every tick: pinocchio terms at the measured (q, alpha) (robot/dynamics.py) and the integral term
L s (controller/integral.py); the tasks' rows (controller/tasks.py, stacked by controller/task_stack.py); the QP
(22) over x = [alpha_dot_r; rho] with the constraints (32)-(34) (controller/qp/formulation.py, the contact
models and limits of controller/constraints.py), solved by controller/qp/solver.py; then the torque law (30)
(controller/torque.py)

    u = M alpha_dot_r + C alpha + g - D rho + L s,      tau = actuated rows of u, clipped,

and alpha_r <- alpha_r + T alpha_dot_r. D maps the contact variables rho (the pyramid coefficients,
or one wrench per sole: `contacts.model`) to generalized forces (D = sum over soles of
J_sole^T G_sole), so -D rho is -u_e,r of (30).

Safe command: if the QP fails (infeasible, iteration limit, non-finite data), `step` does not
raise. For the first `failure_hold_ticks` failures in a row (the config's, default 0) it returns ok=False,
safe=False and the previous feasible solution shifted to this tick: the torque law (30) with the
last solved (alpha_dot_r, rho) at the current state (M, C alpha + g, D of this tick). After that,
or without a previous solution, ok=False, safe=True and the last successfully computed joint
torques (a zero-order hold of the last good solution) or, before any success, the model's joint
gravity torques g_j. Either way the integral state is reset so that it does not wind up while the
QP is failing.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .constraints import Constraint, JointLimits
from .config import ControllerConfig, TaskConfig, check_constraint, check_task, task_from_config
from hrp_qp_control.robot.dynamics import RobotDynamics
from .qp.contact_rank import dependent_soles_note
from .qp.formulation import Formulation, contact_surfaces
from .integral import IntegralTerm
from hrp_qp_control.robot.model import build_controller_model, joint_map, start_configuration
from .qp.solver import make_solver
from .reference import Reference, Sample
from hrp_qp_control.robot.description import FRAME_ROLES, ConfigError, RobotDescription
from hrp_qp_control.robot.state import RobotState
from .task_stack import TaskStack, as_slice
from .tasks import PoseTask, Task
from .torque import TorqueLaw

# What `WholeBodyController.phase_s` times, in step order.
STEP_PHASES = ("dynamics", "assembly", "solve", "torque")


def _finite(x) -> bool:
    """No NaN or inf in x (x @ x overflows only for entries beyond 1e154, no state of a robot)."""
    x = np.asarray(x, dtype=float)
    return math.isfinite(x.dot(x))  # (the method: the @ operator's dispatch costs more than the product)


@dataclass
class Command:
    """What a tick answers (`WholeBodyController.step`).

    task_errors: per active task, the norm of its tracked error rows: a pose task's mixes its
    position (m) and orientation (rad) rows; read `WholeBodyController.tasks[name].error` for the
    rows themselves. rho: the soles' variables in the description's order, then the extra
    constraints' (`formulation.var_cols`). stamp: the answered state's (ns).
    """

    tau: np.ndarray  # (nj,) joint torques, description order, clipped to the limits
    tau_unclipped: np.ndarray
    alpha_dot_r: np.ndarray  # (nv,) QP reference acceleration
    rho: np.ndarray  # contact variables (pyramid coefficients or sole wrenches), soles in description order
    expected_wrenches: dict  # sole -> (6,) [force, torque] on the sole at its centre, sole frame
    predicted_acc: np.ndarray  # (nv,) eq. (31): alpha_dot_r + M^-1 L s
    u_unactuated: np.ndarray  # (b,) unactuated rows of u (30): ~0 when the QP is aware of L s
    integral_term: np.ndarray  # (nv,) L s as applied
    task_errors: Mapping[str, float]  # active task -> norm of its tracked error (computed when read)
    qp_status: str
    qp_iterations: int
    solve_time_s: float
    clipped: int  # joints clipped this tick
    ok: bool
    safe: bool
    stamp: int
    com: np.ndarray


class WholeBodyController:
    """The controller: its parts, each readable alone, put together for one tick (`step`).

    tasks (controller/tasks.py) write their rows into the task stack (controller/task_stack.py); the
    formulation (controller/qp/formulation.py) makes the QP (22), (32)-(34) from them, the contacts,
    the limits and the extra constraints; the solver (controller/qp/solver.py) solves it; the torque
    law (controller/torque.py) turns the solution and the integral term (controller/integral.py)
    into torques. Here: building them from a ControllerConfig, the setters, and the answer to a
    failed QP (the module docstring).

    Attributes:
        tasks: name -> Task, this controller's (the config's objects copied, its entries built).
        constraints: name -> Constraint, the config's extra constraints (copies).
        soles: name -> ContactSurface, every sole of the robot (in contact or released).
        dyn: the RobotDynamics of the tick (the model's terms at the last loaded state).
        integral: the integral term L s (alpha_r, s, anti-windup).
        formulation: the QP's arrays (problem(): this tick's QPProblem).
        qp: the solver (its status, iterations, time).
        skipped_tasks: task -> why it was left out (a frame role this robot does not map).
        contact_note: one line when the initial contacts' rows (34) are dependent at the robot's
            start posture (which soles, which directions), else None: a note, not an error.
    """

    def __init__(self, desc: RobotDescription, config: dict | ControllerConfig, model: pin.Model | None = None):
        """Build the controller for a robot.

        Args:
            desc: the robot description.
            config: a ControllerConfig (copied: setters reach only this controller) or the params
                file's mapping.
            model: the controller's pinocchio model; default the robot as described
                (`build_controller_model(desc)`, no mass errors).

        Raises:
            ConfigError: naming the parameter or task a problem is in (an unknown sole or frame,
                a task's bad setting, a constraint's bad sizes).
        """
        # Its own copy: setters (gains, weights) must not reach the caller's config or other controllers.
        cfg = copy.deepcopy(config) if isinstance(config, ControllerConfig) else ControllerConfig.from_dict(config)
        self.desc, self.config = desc, cfg
        self.period = cfg.period
        model = model if model is not None else build_controller_model(desc)
        self.dyn = dyn = RobotDynamics(model)
        jm = joint_map(desc, model)
        nv, nj = dyn.nv, desc.nj
        self.nv, self.nj = nv, nj
        self.act_q, self.act_v = jm.q_idx, jm.v_idx
        self.unact_v = np.setdiff1d(np.arange(nv), self.act_v)
        self._act_q, self._act_v, self._unact_v = as_slice(self.act_q), as_slice(self.act_v), as_slice(self.unact_v)
        self.floating = dyn.floating
        self._q = pin.neutral(model)
        self._v = np.zeros(nv)
        # A state's (q, v) (base first when floating, then the joints in description order) is
        # already the model's order when the joints' indices follow the base's in that order.
        nb_q, nb_v = (7, 6) if self.floating else (0, 0)
        self._state_in_model_order = (
            isinstance(self._act_q, slice)  # else an index array: == would compare elementwise
            and isinstance(self._act_v, slice)
            and self._act_q == slice(nb_q, dyn.nq)
            and self._act_v == slice(nb_v, nv)
            and dyn.nq == nb_q + nj
            and nv == nb_v + nj
        )

        # Contacts (only meaningful for a floating base).
        if not self.floating and cfg.contacts.soles:
            raise ConfigError("contacts.soles: a fixed-base robot has no contacts; give an empty list")
        for s in cfg.contacts.soles:
            if s not in desc.soles:
                raise ConfigError(
                    f"contacts.soles: '{s}' is not a sole of the robot description ({sorted(desc.soles)})"
                )
        dyn.update(self._q, self._v)
        self.soles = contact_surfaces(desc, jm, dyn, cfg.contacts) if self.floating else {}

        # Tasks: the params file's entries built by their type's class, one's own objects (the
        # config's copies) as they are; each set up for this robot, then bound to the stack's rows.
        self.tasks: dict[str, Task] = {}
        self._sole_task: dict[str, Task] = {}
        self.skipped_tasks: dict[str, str] = {}  # task -> why: its frame is a role this robot does not map
        for name, entry in cfg.tasks.items():
            frame = entry.frame if isinstance(entry, TaskConfig) else getattr(entry, "frame", None)
            if isinstance(frame, str) and frame in FRAME_ROLES and frame not in desc.frames:
                self.skipped_tasks[name] = f"robot {desc.name} maps no '{frame}' frame"
                continue
            if isinstance(entry, TaskConfig):
                task = task_from_config(entry)
            else:
                check_task(entry, cfg.source)
                if entry.name != name:
                    raise ConfigError(f"tasks.{name}: holds a task named '{entry.name}'")
                task = entry
            task.setup(dyn, desc)
            self.tasks[name] = task
            sole = task.sole if isinstance(task, PoseTask) else None
            if sole:
                if sole not in self.soles:
                    raise ConfigError(f"tasks.{name}.sole: '{sole}' is not a sole of the robot description")
                self._sole_task[sole] = task
        try:
            self.stack = TaskStack(self.tasks, nv, dyn)
        except ValueError as e:  # a mask whose length the task's setup decided
            raise ConfigError(f"tasks: {e}") from None

        # Constraints of one's own (the config's copies), beside the soles and the limits.
        self.constraints: dict[str, Constraint] = {}
        for name, c in cfg.extra_constraints.items():
            check_constraint(c, cfg.source)
            c.setup(dyn, desc)
            check_constraint(c, cfg.source)  # sizes setup may have set
            self.constraints[name] = c

        # The QP, the torque law and the integral term.
        lim = cfg.limits
        qlo = desc.position_limits[:, 0] + lim.position_margin
        qhi = desc.position_limits[:, 1] - lim.position_margin
        self.joint_limits = JointLimits(
            self._act_q, self._act_v, qlo, qhi, lim.velocity_limit, lim.position_horizon, lim.velocity_horizon
        )
        self.torque_limits = np.asarray(desc.torque_limits, dtype=float)
        self.formulation = form = Formulation(
            nv,
            self._act_v,
            self._unact_v,
            self.soles,
            self.joint_limits,
            lim.torque_limit_fraction * self.torque_limits,
            self.stack.n_dense,
            list(self.constraints.values()),
        )
        self.nx = form.nx
        self.qp = make_solver(self.nx, form.n_in, cfg.qp)
        self.torque_law = TorqueLaw(nv, self._act_v, self._unact_v, self.torque_limits)
        self.torque_law.warm_up(dyn, form.D)
        self.integral = IntegralTerm(nv, self.act_v, self.torque_limits, cfg.period, cfg.integral)
        self.integral.warm_up(dyn)
        self._zeros_nv = np.zeros(nv)
        self._last_tau: np.ndarray | None = None
        self._t = 0.0

        # Diagnostics, cumulative; phase_s: the last step's wall time per STEP_PHASES entry.
        self.phase_s = np.zeros(len(STEP_PHASES))
        self.ticks = 0
        self.qp_failures = 0
        self.clip_ticks = 0
        self.clipped_joints_total = 0
        self.reset_count = 0
        self.failure_hold_ticks = cfg.failure_hold_ticks  # QP failures in a row answered with the previous solution
        self.failure_streak = 0
        self.held_ticks = 0
        self._last_solution: tuple | None = None  # (alpha_dot_r, rho) of the last solved tick

        # Said once, not an error: the soles' rows (34) dependent at the robot's start (contact_rank.py).
        initial = {n: c.frame_id for n, c in self.soles.items() if n in cfg.contacts.soles}
        self.contact_note: str | None = None
        if initial:
            start = RobotDynamics(model)
            start.update(start_configuration(desc, model), np.zeros(nv))
            self.contact_note = dependent_soles_note(start, initial, form.rank_tolerance)

    def _load_state(self, state: RobotState) -> None:
        q, v = np.asarray(state.q, dtype=float), np.asarray(state.v, dtype=float)
        if self._state_in_model_order:  # the model's own order: one copy each
            self._q[:] = q
            self._v[:] = v
        elif self.floating:
            self._q[:7] = q[:7]
            self._v[:6] = v[:6]
            self._q[self._act_q] = q[7:]
            self._v[self._act_v] = v[6:]
        else:
            self._q[self._act_q] = q
            self._v[self._act_v] = v
        self.dyn.update(self._q, self._v)

    # -- public API -------------------------------------------------------------------------------
    def reset(self, state: RobotState) -> None:
        """Hold everything where it is: alpha_r <- alpha (s = 0), every task's reference <- its
        current value (`Task.hold`), the configuration's contacts anchored where the soles are."""
        self._load_state(state)
        self.integral.reset(self._v)
        for t in self.tasks.values():
            t.hold(self.dyn)
        initial = set(self.config.contacts.soles)
        for name, c in self.soles.items():
            if name in initial:
                c.activate(self.dyn)
            else:
                c.state = "released"
            task = self._sole_task.get(name)
            if task is not None:
                task.active = name not in initial
        self._last_tau = None
        self._last_solution = None
        self.reset_count += 1

    def set_reference(self, task: str, ref: Reference) -> None:
        """What a task tracks from now on: any object with `sample(t) -> Sample` (its desired value,
        rate and acceleration at the controller's time t: q_d, p_d, R_d of eqs. 24-26 and theirs).

        Raises:
            KeyError: no such task.
        """
        self._task(task).reference = ref

    def set_task_gains(self, task: str, kp: float, kv: float) -> None:
        """A task's PD gains (kp, kv of eqs. 24-26), both checked before either is set.

        Raises:
            KeyError: no such task.
            ValueError: a gain is not finite.
        """
        t = self._task(task)
        kp, kv = t._finite("kp", kp), t._finite("kv", kv)  # both checked before either is set
        t.kp, t.kv = kp, kv

    def set_task_weight(self, task: str, weight: float) -> None:
        """A task's weight in the cost (22): W = diag(mask) * weight.

        Raises:
            KeyError: no such task.
            ValueError: the weight is not finite.
        """
        self._task(task).weight = float(weight)

    def set_task_active(self, task: str, active: bool) -> None:
        """Put a task into the cost (22) or take it out (its rows then weigh nothing).

        Raises:
            KeyError: no such task.
        """
        self._task(task).active = bool(active)

    def set_contact(self, sole: str, active: bool, t: float | None = None) -> None:
        """Make a sole a contact (anchored where it is now) or release it: its force bound then
        ramps to zero over contacts.release_duration before its pose task takes over.

        Args:
            sole: a sole of the robot description.
            active: True to make contact, False to release.
            t: when the release starts (default: the last step's time).

        Raises:
            KeyError: no such sole.
        """
        if sole not in self.soles:
            raise KeyError(f"unknown sole '{sole}' (soles: {sorted(self.soles)})")
        c = self.soles[sole]
        task = self._sole_task.get(sole)
        if active:
            if c.state == "active":
                return
            c.activate(self.dyn)
            if task is not None:
                task.active = False
            self._contacts_changed()
        elif c.state == "active":
            t0 = self._t if t is None else t
            c.start_release(t0, self.qp.x[self.formulation.rho_cols[sole]], self.config.contacts.release_duration)
            if task is not None:
                task.hold(self.dyn)

    def contact_state(self, sole: str) -> str:
        """'active', 'releasing' (its force bound ramping to zero) or 'released'."""
        return self.soles[sole].state

    def soles_in_contact(self) -> list[str]:
        """The soles on the floor: active, or releasing (their force ramping down, not yet lifted)."""
        return [name for name, sole in self.soles.items() if sole.state != "released"]

    def set_mode(self, mode: str) -> None:
        """The integral term's mode: none (L = 0, eq. 2), decoupled (lambda diag(M) on the joints)
        or passivity (L = C + K, section II-B); alpha_r restarts from alpha.

        Raises:
            ValueError: an unknown mode.
        """
        self.integral.mode = mode
        self.integral.reset(self._v)

    def reset_integral(self, state: RobotState) -> None:
        """alpha_r <- alpha of `state`: L s restarts from zero (e.g. when a state outage ends)."""
        self._load_state(state)
        self.integral.reset(self._v)

    def set_integral_lambda(self, value: float, mode: str | None = None) -> None:
        """Change lambda of a mode (default: the current one), e.g. to derate it for a measured
        state-to-torque delay: with K = lambda M the discrete error decays as (1 - lambda T).

        Raises:
            ValueError: lambda not > 0, or a mode without an integral gain.
        """
        mode = mode or self.integral.mode
        if not value > 0:
            raise ValueError(f"lambda must be > 0, got {value}")
        if mode == "passivity":
            self.integral.settings.lambda_passivity = float(value)
        elif mode == "decoupled":
            self.integral.settings.lambda_decoupled = float(value)
        else:
            raise ValueError(f"mode '{mode}' has no integral gain")

    @property
    def mode(self) -> str:
        """The integral term's mode (none | decoupled | passivity)."""
        return self.integral.mode

    def current_value(self, task: str) -> Sample:
        """What a task tracks, at the last state loaded (by `reset` or `step`).

        Raises:
            KeyError: no such task.
        """
        return self._task(task).current_value(self.dyn)

    def _task(self, name: str) -> Task:
        try:
            return self.tasks[name]
        except KeyError:
            raise KeyError(f"unknown task '{name}' (tasks: {sorted(self.tasks)})") from None

    def _contacts_changed(self) -> None:
        if self.config.integral.reset_on_contact_change:
            self.integral.reset(self._v)

    # -- the tick ---------------------------------------------------------------------------------
    def step(self, state: RobotState, t: float) -> Command:
        """One tick: the QP (22) under (32)-(34) at this state, then the torque law (30).

        The model's terms at the measured (q, alpha); L s (s = alpha_r - alpha, with its
        anti-windup); every active task's rows at time t; the contacts', limits' and extra
        constraints' rows; the solve; u = M alpha_dot_r + C alpha + g - D rho + L s, its actuated rows
        clipped to the torque limits; alpha_r <- alpha_r + T alpha_dot_r. A failed QP never raises
        (the module docstring: the previous solution held, or the safe command).

        Args:
            state: the measured state (pinocchio convention, joints in the description's order).
            t: the controller's time (s), at which the references are sampled.

        Returns:
            the Command: torques, the QP's solution, diagnostics.
        """
        self._t = t
        clock, phase = time.perf_counter, self.phase_s
        t0 = clock()
        if not (_finite(state.q) and _finite(state.v)):
            self.qp.refuse("non-finite state")
            phase[:] = 0.0
            return self._command(state, False, self._zeros_nv, self._zeros_nv, False, loaded=False)
        self._load_state(state)
        dyn = self.dyn
        for name, c in self.soles.items():
            if c.state == "releasing" and c.advance_release(t):
                task = self._sole_task.get(name)
                if task is not None:
                    task.active = True
                self._contacts_changed()

        integral = self.integral
        Ls = integral.compute(dyn)
        use_L = integral.mode != "none"
        aware = integral.aware and use_L
        MinvLs = dyn.solve_mass(Ls) if use_L else self._zeros_nv
        t1 = clock()

        form, stack = self.formulation, self.stack
        stack.objective(dyn, t)
        refusal = self._refusal()
        if refusal is None:
            form.cost(stack, self.config.regularization)
            form.constraints(dyn, self._q, self._v, Ls, MinvLs, aware, t)
            form.regularise_forces(self.config.regularization)
            t2 = clock()
            ok = self.qp.solve(form.problem())
        else:  # refused on the objective alone: no cost, no solve; the constraints only for D when
            # the previous solution is held (the torque law at this tick's D)
            if self._holds_on_failure():
                form.constraints(dyn, self._q, self._v, Ls, MinvLs, aware, t)
            t2 = clock()
            ok = self.qp.refuse(refusal)
        t3 = clock()
        cmd = self._command(state, ok, Ls, MinvLs, use_L)
        phase[0], phase[1], phase[2], phase[3] = t1 - t0, t2 - t1, t3 - t2, clock() - t3
        return cmd

    def _refusal(self) -> str | None:
        """Why this tick's QP is not worth solving, from the task objectives alone (before the cost
        and the constraints are assembled): an objective beyond qp.max_task_acceleration (proxsuite
        cannot solve such a QP to tolerance and churns its active set to the caps) or a non-finite
        one in the cost (a NaN reference or gain)."""
        stack = self.stack
        limit = self.config.qp.max_task_acceleration
        beyond = stack.largest_objective(limit)
        if beyond is not None:
            name, value = beyond
            return f"task '{name}' objective {value:.3g} beyond qp.max_task_acceleration {limit:g}"
        finite = np.isfinite(stack.b)
        if not finite.all():  # every row: the cost takes W b, and 0 * NaN is NaN
            row = int(np.argmin(finite))
            name = list(stack.tasks)[int(np.searchsorted(stack.starts, row, side="right")) - 1]
            return f"task '{name}' objective not finite"
        return None

    def _holds_on_failure(self, loaded: bool = True) -> bool:
        """A failure of this tick is answered with the previous solution (else the safe command)."""
        return loaded and self._last_solution is not None and self.failure_streak < self.failure_hold_ticks

    def _command(self, state, ok, Ls, MinvLs, use_L, loaded: bool = True) -> Command:
        dyn, nv = self.dyn, self.nv
        self.ticks += 1
        held = not ok and self._holds_on_failure(loaded)
        self.failure_streak = 0 if ok else self.failure_streak + 1
        rho_in_rho = self.formulation.rho_in_rho
        if ok or held:
            if ok:
                x = self.qp.x.copy()  # alpha_dot_r and rho: views of one copy
                a, rho = x[:nv], x[nv:]
            else:  # the previous feasible solution, at this tick's state; L s is reset below
                self.qp_failures += 1
                self.held_ticks += 1
                a, rho = (z.copy() for z in self._last_solution)  # type: ignore[union-attr]  # held: one exists
                Ls = self._zeros_nv
            for c, cols in zip(self.soles.values(), rho_in_rho):
                if not c.in_qp:  # bounded to [0, 0]: drop the solver's tolerance-sized residue
                    rho[cols] = 0.0
            tau_unclipped, u_unact = self.torque_law(dyn, self.formulation.D, a, rho, Ls)
            if ok:
                predicted = a + MinvLs
                if use_L:
                    self.integral.advance(a)
                self._last_tau = tau_unclipped
                self._last_solution = (a, rho)
            else:
                predicted = a.copy()
                self.integral.reset(self._v)
        else:
            self.qp_failures += 1
            a, rho = np.zeros(nv), np.zeros(self.nx - nv)
            tau_unclipped = self._last_tau.copy() if self._last_tau is not None else dyn.g[self.act_v].copy()
            u_unact = np.zeros(len(self.unact_v))
            predicted = np.full(nv, np.nan)
            if _finite(self._v):
                self.integral.reset(self._v)
        tau, clipped = self.torque_law.clip(tau_unclipped)
        if clipped:
            self.clip_ticks += 1
            self.clipped_joints_total += clipped
        wrenches = {name: c.wrench(rho[cols]) for (name, c), cols in zip(self.soles.items(), rho_in_rho)}
        return Command(
            tau=tau,
            tau_unclipped=tau_unclipped,
            alpha_dot_r=a,
            rho=rho,
            expected_wrenches=wrenches,
            predicted_acc=predicted,
            u_unactuated=u_unact,
            integral_term=Ls.copy(),
            task_errors=self.stack.task_errors(),
            qp_status=self.qp.status,
            qp_iterations=self.qp.iterations,
            solve_time_s=self.qp.solve_time_s,
            clipped=clipped,
            ok=ok,
            safe=not ok and not held,
            stamp=state.stamp,
            com=dyn.com.copy(),
        )

    def diagnostics(self) -> dict:
        """Counters since construction: ticks, QP failures, clipped ticks and joints, windup ticks,
        the mode and the last QP status."""
        return {
            "ticks": self.ticks,
            "qp_failures": self.qp_failures,
            "clip_ticks": self.clip_ticks,
            "clipped_joints_total": self.clipped_joints_total,
            "windup_ticks": self.integral.windup_ticks,
            "mode": self.integral.mode,
            "qp_status": self.qp.status,
        }
