"""Whole-body QP controller with integral gains (Cisneros et al., IROS 2018, sections II-III).

Every tick: pinocchio terms at the measured (q, alpha); the QP (22) over x = [alpha_dot_r; rho]
with the weighted tasks and the constraints of core/constraints.py; then the torque law (30)

    u = M alpha_dot_r + C alpha + g - D rho + L s,      tau = actuated rows of u, clipped,

and alpha_r <- alpha_r + T alpha_dot_r. D maps the contact variables rho (the pyramid coefficients,
or one wrench per sole: `contacts.model`) to generalized forces (D = sum over soles of
J_sole^T G_sole), so -D rho is -u_e,r of (30).

Safe command: if the QP fails (infeasible, iteration limit, non-finite data), `step` does not
raise. For the first `failure_hold_ticks` failures in a row (0 unless set) it returns ok=False,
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
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .constraints import ContactSurface, JointLimits
from .controller_config import ControllerConfig, TaskConfig
from .dynamics import RobotDynamics
from .integral import IntegralTerm
from .model import joint_map
from .qp import DenseQP
from .reference import Sample
from .robot import FRAME_ROLES, ConfigError, RobotDescription
from .state import RobotState
from .tasks import FRAME_TASK_TYPES, PostureTask, PositionTask, Task, TaskRows

# What `WholeBodyController.phase_s` times, in step order.
STEP_PHASES = ("dynamics", "assembly", "solve", "torque")


def _as_slice(idx: np.ndarray):
    """A slice for consecutive indices (a view instead of a copy), else the index array."""
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


def _finite(x) -> bool:
    """No NaN or inf in x (x @ x overflows only for entries beyond 1e154, no state of a robot)."""
    x = np.asarray(x, dtype=float)
    return math.isfinite(x @ x)


@dataclass
class Command:
    tau: np.ndarray  # (nj,) joint torques, description order, clipped to the limits
    tau_unclipped: np.ndarray
    alpha_dot_r: np.ndarray  # (nv,) QP reference acceleration
    rho: np.ndarray  # contact variables (pyramid coefficients or sole wrenches), soles in description order
    expected_wrenches: dict  # sole -> (6,) [force, torque] on the sole at its centre, sole frame
    predicted_acc: np.ndarray  # (nv,) eq. (31): alpha_dot_r + M^-1 L s
    u_unactuated: np.ndarray  # (b,) unactuated rows of u (30): ~0 when the QP is aware of L s
    integral_term: np.ndarray  # (nv,) L s as applied
    task_errors: dict  # task -> norm of its tracked error
    qp_status: str
    qp_iterations: int
    solve_time_s: float
    clipped: int  # joints clipped this tick
    ok: bool
    safe: bool
    stamp: int
    com: np.ndarray


class WholeBodyController:
    def __init__(self, desc: RobotDescription, config: dict | ControllerConfig, model: pin.Model | None = None):
        # Its own copy: setters (gains, weights) must not reach the caller's config or other controllers.
        cfg = copy.deepcopy(config) if isinstance(config, ControllerConfig) else ControllerConfig.from_dict(config)
        self.desc, self.config = desc, cfg
        self.period = cfg.period
        model = model if model is not None else pin.buildModelFromMJCF(str(desc.model_path))
        self.dyn = dyn = RobotDynamics(model)
        jm = joint_map(desc, model)
        nv, nj = dyn.nv, desc.nj
        self.nv, self.nj = nv, nj
        self.act_q, self.act_v = jm.q_idx, jm.v_idx
        self.unact_v = np.setdiff1d(np.arange(nv), self.act_v)
        self._act_q, self._act_v, self._unact_v = _as_slice(self.act_q), _as_slice(self.act_v), _as_slice(self.unact_v)
        self.floating = dyn.floating
        self._q = pin.neutral(model)
        self._v = np.zeros(nv)

        # Contacts (only meaningful for a floating base).
        if not self.floating and cfg.contacts.soles:
            raise ConfigError("contacts.soles: a fixed-base robot has no contacts; give an empty list")
        for s in cfg.contacts.soles:
            if s not in desc.soles:
                raise ConfigError(
                    f"contacts.soles: '{s}' is not a sole of the robot description ({sorted(desc.soles)})"
                )
        dyn.update(self._q, self._v)
        self.soles: dict[str, ContactSurface] = {}
        self._rho_cols: dict[str, slice] = {}
        col = nv
        if self.floating:
            for name, sole in desc.soles.items():
                fid = jm.sole_frame_ids[name]
                oMc = dyn.placement(fid)
                verts = np.array([(oMc.actInv(dyn.placement(v))).translation for v in jm.sole_vertex_frame_ids[name]])
                c = ContactSurface(
                    name,
                    fid,
                    verts,
                    cfg.contacts.friction_coefficient,
                    cfg.contacts.kp,
                    cfg.contacts.kv,
                    cfg.contacts.model,
                )
                self.soles[name] = c
                self._rho_cols[name] = slice(col, col + c.n_rho)
                col += c.n_rho
        self.nx = col
        self._rho_in_rho = [slice(c.start - nv, c.stop - nv) for c in self._rho_cols.values()]  # within rho

        # Tasks.
        self.tasks: dict[str, Task] = {}
        self._sole_task: dict[str, Task] = {}
        self.skipped_tasks: dict[str, str] = {}  # task -> why: its frame is a role this robot does not map
        for name, tc in cfg.tasks.items():
            if tc.frame in FRAME_ROLES and tc.frame not in desc.frames:
                self.skipped_tasks[name] = f"robot {desc.name} maps no '{tc.frame}' frame"
                continue
            self.tasks[name] = self._make_task(tc, jm)
            if tc.sole:
                if tc.sole not in self.soles:
                    raise ConfigError(f"tasks.{name}.sole: '{tc.sole}' is not a sole of the robot description")
                self._sole_task[tc.sole] = self.tasks[name]
        # All tasks' rows stacked: A (their Jacobians) and the pieces of b, with per-row W, kp, kv.
        m = sum(t.dim for t in self.tasks.values())
        self._A_task = np.zeros((m, nv))
        self._b_task = np.zeros(m)
        self._w_task, self._kp_task, self._kv_task = np.zeros(m), np.zeros(m), np.zeros(m)
        self._task_error, self._task_rate_d, self._task_ff, self._task_drift = (np.zeros(m) for _ in range(4))
        # A posture task's A is a selection S: its part of A^T W^2 A is diagonal, kept out of the
        # dense product (unless another posture task already covers one of its joints).
        m = 0
        dense_rows: list[int] = []
        diag_rows: list[int] = []
        diag_cols: list[int] = []
        for t in self.tasks.values():
            rows = slice(m, m + t.dim)
            t.bind(
                TaskRows(
                    self._A_task[rows],
                    self._task_error[rows],
                    self._task_rate_d[rows],
                    self._task_ff[rows],
                    self._task_drift[rows],
                    self._w_task[rows],
                    self._kp_task[rows],
                    self._kv_task[rows],
                )
            )
            if isinstance(t, PostureTask) and not set(t.v_idx) & set(diag_cols):
                diag_rows += range(rows.start, rows.stop)
                diag_cols += list(t.v_idx)
            else:
                dense_rows += range(rows.start, rows.stop)
            m += t.dim
        self._dense_rows = _as_slice(np.array(dense_rows, dtype=int))
        self._diag_rows, self._diag_cols = _as_slice(np.array(diag_rows, dtype=int)), np.array(diag_cols, dtype=int)
        self._diag_flat = self._diag_cols * (nv + 1)  # their entries in a flattened nv x nv matrix
        self._Aw = np.zeros((len(dense_rows), nv))
        self._H_aa = np.zeros((nv, nv))
        self._g_a = np.zeros(nv)
        self._work_m = np.zeros(m)
        # Command.task_errors: per task, the norm of its tracked (unmasked) error rows.
        self._tracked_rows = np.concatenate([t.mask != 0 for t in self.tasks.values()] + [np.zeros(0)]).astype(float)
        self._task_starts = np.cumsum([0] + [t.dim for t in self.tasks.values()])[:-1]

        # Constraints.
        lim = cfg.limits
        qlo = desc.position_limits[:, 0] + lim.position_margin
        qhi = desc.position_limits[:, 1] - lim.position_margin
        self.joint_limits = JointLimits(
            self._act_q, self._act_v, qlo, qhi, lim.velocity_limit, lim.position_horizon, lim.velocity_horizon
        )
        self.torque_limits = np.asarray(desc.torque_limits, dtype=float)
        self._tau_qp = lim.torque_limit_fraction * self.torque_limits
        self.integral = IntegralTerm(nv, self.act_v, self.torque_limits, cfg.period, cfg.integral)

        # QP data, allocated once.
        nb = len(self.unact_v)
        self._n_b = nb
        self._H = np.zeros((self.nx, self.nx))
        self._H_diag = self._H.reshape(-1)[:: self.nx + 1]  # a view of H's diagonal
        self._g = np.zeros(self.nx)
        self._A_eq = np.zeros((nb + 6 * len(self.soles), self.nx))
        self._b_eq = np.zeros(nb + 6 * len(self.soles))
        # Inequalities: torque limits (33) on the first nj rows, then each sole's contact-model
        # rows (constant in the sole frame: written once), C rho <= the sole's inequality_upper.
        n_in = nj + sum(c.inequalities.shape[0] for c in self.soles.values())
        self._C_in = np.zeros((n_in, self.nx))
        self._l_in = np.full(n_in, -np.inf)
        self._u_in = np.zeros(n_in)
        self._in_rows: dict[str, slice] = {}
        row = nj
        for name, c in self.soles.items():
            k = c.inequalities.shape[0]
            self._C_in[row : row + k, self._rho_cols[name]] = c.inequalities
            self._in_rows[name] = slice(row, row + k)
            row += k
        self._l_box = np.full(self.nx, -np.inf)
        self._u_box = np.full(self.nx, np.inf)
        self._lo_j = np.zeros(nj)
        self._hi_j = np.zeros(nj)
        self._D = np.zeros((nv, self.nx - nv))
        self._zeros_nv = np.zeros(nv)
        self._u, self._u_work = np.zeros(nv), np.zeros(nv)
        self.qp = DenseQP(self.nx, n_in, cfg.qp)
        self._last_tau: np.ndarray | None = None
        self._t = 0.0

        # Diagnostics, cumulative; phase_s: the last step's wall time per STEP_PHASES entry.
        self.phase_s = np.zeros(len(STEP_PHASES))
        self.ticks = 0
        self.qp_failures = 0
        self.clip_ticks = 0
        self.clipped_joints_total = 0
        self.reset_count = 0
        self.failure_hold_ticks = 0  # QP failures in a row answered with the previous feasible solution
        self.failure_streak = 0
        self.held_ticks = 0
        self._last_solution: tuple | None = None  # (alpha_dot_r, rho) of the last solved tick

    # -- construction helpers ---------------------------------------------------------------------
    def _make_task(self, tc: TaskConfig, jm) -> Task:
        common = dict(weight=tc.weight, kp=tc.kp, kv=tc.kv, active=tc.active)
        if tc.type == "posture":
            return PostureTask(tc.name, jm.q_idx, jm.v_idx, self.dyn.nv, **common)
        if tc.type == "com":
            return PositionTask(tc.name, None, mask=tc.mask, **common)
        assert tc.frame is not None  # frame tasks have one (ControllerConfig checks it)
        target = self.desc.frames.get(tc.frame, tc.frame)
        try:
            fid = self.dyn.frame_id(target)
        except KeyError:
            raise ConfigError(
                f"tasks.{tc.name}.frame: '{tc.frame}' is neither a robot-description frame "
                f"({sorted(self.desc.frames)}) nor a body/site of the model"
            ) from None
        return FRAME_TASK_TYPES[tc.type](tc.name, fid, mask=tc.mask, **common)

    def _load_state(self, state: RobotState) -> None:
        q, v = np.asarray(state.q, dtype=float), np.asarray(state.v, dtype=float)
        if self.floating:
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
        """Hold everything where it is: alpha_r <- alpha, references <- current values, contacts
        of the configuration anchored where the soles are."""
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

    def set_reference(self, task: str, ref) -> None:
        self._task(task).reference = ref

    def set_task_gains(self, task: str, kp: float, kv: float) -> None:
        t = self._task(task)
        t.kp, t.kv = float(kp), float(kv)

    def set_task_weight(self, task: str, weight: float) -> None:
        self._task(task).weight = float(weight)

    def set_task_active(self, task: str, active: bool) -> None:
        self._task(task).active = bool(active)

    def set_contact(self, sole: str, active: bool, t: float | None = None) -> None:
        """Make a sole a contact (anchored where it is now) or release it: its force bound then
        ramps to zero over contacts.release_duration before its pose task takes over."""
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
            c.start_release(t0, self.qp.x[self._rho_cols[sole]], self.config.contacts.release_duration)
            if task is not None:
                task.hold(self.dyn)

    def contact_state(self, sole: str) -> str:
        return self.soles[sole].state

    def set_mode(self, mode: str) -> None:
        self.integral.mode = mode
        self.integral.reset(self._v)

    def reset_integral(self, state: RobotState) -> None:
        """alpha_r <- alpha of `state`: L s restarts from zero (e.g. when a state outage ends)."""
        self._load_state(state)
        self.integral.reset(self._v)

    def set_integral_lambda(self, value: float, mode: str | None = None) -> None:
        """Change lambda of a mode (default: the current one), e.g. to derate it for a measured
        state-to-torque delay: with K = lambda M the discrete error decays as (1 - lambda T)."""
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
        return self.integral.mode

    def current_value(self, task: str) -> Sample:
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
        self._t = t
        clock, phase = time.perf_counter, self.phase_s
        t0 = clock()
        if not (_finite(state.q) and _finite(state.v)):
            self.qp.refuse("non-finite state")
            phase[:] = 0.0
            return self._command(state, False, self._zeros_nv, self._zeros_nv, False, loaded=False)
        self._load_state(state)
        dyn, nv = self.dyn, self.nv
        M, nle = dyn.M, dyn.nle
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

        # Cost: 1/2 s ||W (A a - b)||^2 + gamma/2 ||x||^2, with b = kp e + kv (rate_d - A alpha) + ff - drift
        # and s = 1 / max(1, largest diagonal entry of A^T W^2 A).
        A_t, b_t, w, kp, kv = self._A_task, self._b_task, self._w_task, self._kp_task, self._kv_task
        for task in self.tasks.values():
            if task.active:
                task.fill(dyn, t)
        work = self._work_m
        np.dot(A_t, dyn.v, out=b_t)  # the tasks' measured rates
        np.subtract(self._task_rate_d, b_t, out=b_t)
        b_t *= kv
        np.multiply(kp, self._task_error, out=work)
        b_t += work
        b_t += self._task_ff
        b_t -= self._task_drift
        # The task cost is divided by its largest curvature (same minimiser; proxsuite's absolute
        # dual tolerance then means the same thing whatever the task weights, squared up to 1e6),
        # and gamma regularises that normalised cost: relative to the heaviest task, so that a
        # common factor on the weights does not change the solution (docs/architecture.md).
        Aw, H_aa, g_a, gamma = self._Aw, self._H_aa, self._g_a, self.config.regularization
        dense, diag_rows, diag_cols = self._dense_rows, self._diag_rows, self._diag_cols
        np.multiply(A_t[dense], w[dense, None], out=Aw)
        np.dot(Aw.T, Aw, out=H_aa)
        w_diag = w[diag_rows]
        H_flat = H_aa.reshape(-1)
        H_flat[self._diag_flat] += w_diag * w_diag
        scale = 1.0 / max(1.0, float(H_flat[:: nv + 1].max()))
        np.multiply(H_aa, scale, out=self._H[:nv, :nv])
        self._H_diag[:nv] += gamma
        np.multiply(w, b_t, out=work)  # g = -A^T W^2 b
        np.dot(Aw.T, work[dense], out=g_a)
        g_a[diag_cols] += w_diag * work[diag_rows]
        np.multiply(g_a, -scale, out=self._g[:nv])
        H = self._H

        # Contact force map D and the surface constraints (29)/(34).
        A_eq, b_eq, D = self._A_eq, self._b_eq, self._D
        nb = self._n_b
        row = nb
        for name, c in self.soles.items():
            cols = self._rho_cols[name]
            D[:, cols.start - nv : cols.stop - nv] = c.force_map(dyn)
            c.bounds(self._l_box[cols], self._u_box[cols])
            self._u_in[self._in_rows[name]] = c.inequality_upper
            if c.in_qp:
                J = dyn.jacobian(c.frame_id)
                c.fill(dyn, J, A_eq[row : row + 6, :nv], b_eq[row : row + 6])  # the rho columns stay 0
                if aware:
                    b_eq[row : row + 6] -= J @ MinvLs
                row += 6
        act, unact = self._act_v, self._unact_v
        self._regularise_forces(gamma)
        # Underactuation (32).
        if nb:
            A_eq[:nb, :nv] = M[unact]
            np.negative(D[unact], out=A_eq[:nb, nv:])
            np.negative(nle[unact], out=b_eq[:nb])
            if aware:
                b_eq[:nb] -= Ls[unact]
        # Torque limits (33).
        C_in, nj = self._C_in, self.nj
        C_in[:nj, :nv] = M[act]
        np.negative(D[act], out=C_in[:nj, nv:])
        bias = nle[act] + Ls[act] if aware else nle[act]
        np.subtract(-self._tau_qp, bias, out=self._l_in[:nj])
        np.subtract(self._tau_qp, bias, out=self._u_in[:nj])
        # Joint range and speed limits as bounds on the joint accelerations.
        self.joint_limits.bounds(self._q, self._v, self._lo_j, self._hi_j)
        self._l_box[act] = self._lo_j
        self._u_box[act] = self._hi_j
        t2 = clock()

        unsolvable = self._unsolvable_objective()
        if unsolvable:
            ok = self.qp.refuse(unsolvable)
        else:
            ok = self.qp.solve(
                H, self._g, A_eq[:row], b_eq[:row], C_in, self._l_in, self._u_in, self._l_box, self._u_box
            )
        t3 = clock()
        cmd = self._command(state, ok, Ls, MinvLs, use_L)
        phase[0], phase[1], phase[2], phase[3] = t1 - t0, t2 - t1, t3 - t2, clock() - t3
        return cmd

    def _regularise_forces(self, gamma: float) -> None:
        """The rho block of H: gamma P, P the projector onto the contact forces' internal part
        (the null space of D_B, the net contact wrench on the floating base). The net wrench is
        set by the tasks through (32), so regularising it towards zero would bias every task
        (measured: 6.6 mrad of posture error standing with passivity at gamma 1e-6); the internal
        part is what only gamma determines (docs/architecture.md)."""
        H_rho = self._H[self.nv :, self.nv :]
        if not self._n_b or not self.soles:
            H_rho[:] = 0.0
            H_rho[np.diag_indices_from(H_rho)] = gamma
            return
        D_b = self._D[self._unact_v]
        # P = I - D_B^T (D_B D_B^T)^-1 D_B; D_B D_B^T is 6 x 6 and positive definite while any
        # sole's map spans the wrenches (the released soles' columns stay in: bounded to 0).
        K = D_b @ D_b.T
        H_rho[:] = D_b.T @ np.linalg.solve(K, D_b)
        H_rho *= -gamma
        H_rho[np.diag_indices_from(H_rho)] += gamma

    def _unsolvable_objective(self) -> str:
        """Why this tick's task objectives are not worth a solve ('' when they are): an active row
        asking beyond qp.max_task_acceleration (a reference kilometres away, gains of 1e12) makes a
        QP that proxsuite cannot solve to tolerance and that churns its active set to the cap."""
        work = np.abs(self._b_task, out=self._work_m)
        work *= self._w_task != 0.0
        limit = self.config.qp.max_task_acceleration
        if not (work.size and work.max() > limit):  # a NaN is left to proxsuite's data check
            return ""
        row = int(np.argmax(work))
        task = list(self.tasks)[int(np.searchsorted(self._task_starts, row, side="right")) - 1]
        return f"task '{task}' objective {work[row]:.3g} beyond qp.max_task_acceleration {limit:g}"

    def _command(self, state, ok, Ls, MinvLs, use_L, loaded: bool = True) -> Command:
        dyn, nv = self.dyn, self.nv
        self.ticks += 1
        held = not ok and loaded and self._last_solution is not None and self.failure_streak < self.failure_hold_ticks
        self.failure_streak = 0 if ok else self.failure_streak + 1
        if ok or held:
            if ok:
                a, rho = self.qp.x[:nv].copy(), self.qp.x[nv:].copy()
            else:  # the previous feasible solution, at this tick's state; L s is reset below
                self.qp_failures += 1
                self.held_ticks += 1
                a, rho = (z.copy() for z in self._last_solution)  # type: ignore[union-attr]  # held: one exists
                Ls = self._zeros_nv
            for c, cols in zip(self.soles.values(), self._rho_in_rho):
                if not c.in_qp:  # bounded to [0, 0]: drop the solver's tolerance-sized residue
                    rho[cols] = 0.0
            # u (30) = M a + (C alpha + g) - D rho + L s
            u = self._u
            np.dot(dyn.M, a, out=u)
            u += dyn.nle
            u -= np.dot(self._D, rho, out=self._u_work)
            u += Ls
            tau_unclipped = u[self._act_v].copy()
            u_unact = u[self._unact_v].copy()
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
        lim = self.torque_limits
        tau = np.minimum(np.maximum(tau_unclipped, -lim), lim)
        clipped = int(np.count_nonzero(np.abs(tau_unclipped) > lim))
        if clipped:
            self.clip_ticks += 1
            self.clipped_joints_total += clipped
        wrenches = {name: c.wrench(rho[cols]) for (name, c), cols in zip(self.soles.items(), self._rho_in_rho)}
        tracked = np.multiply(self._task_error, self._tracked_rows)
        tracked *= tracked
        norms = np.sqrt(np.add.reduceat(tracked, self._task_starts)).tolist() if self.tasks else []
        return Command(
            tau=tau,
            tau_unclipped=tau_unclipped,
            alpha_dot_r=a,
            rho=rho,
            expected_wrenches=wrenches,
            predicted_acc=predicted,
            u_unactuated=u_unact,
            integral_term=Ls.copy(),
            task_errors={t.name: e for t, e in zip(self.tasks.values(), norms) if t.active},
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
        return {
            "ticks": self.ticks,
            "qp_failures": self.qp_failures,
            "clip_ticks": self.clip_ticks,
            "clipped_joints_total": self.clipped_joints_total,
            "windup_ticks": self.integral.windup_ticks,
            "mode": self.integral.mode,
            "qp_status": self.qp.status,
        }
