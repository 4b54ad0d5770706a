"""The controller's parameters, each defined once (CONTROLLER_PARAMS): ControllerConfig and its
checks (controller/config.py), the defaults of QPSettings and IntegralSettings, the controller
node's `--help` and config/controller.yaml come from here.

The named tasks are a section (`tasks.<name>.<field>`): each field is defined once in TASK_FIELDS
(type, bounds, description; the mask's length follows the task type), and the packaged tasks
(PACKAGED_TASKS, the paper's Table III) are written into the params file from there.
No heavy imports: the node's --help reads it without loading the robot libraries.
"""

from __future__ import annotations

from dataclasses import replace

from .common import PRIORITY_HELP, STATE_CHECKS, shared
from .schema import Param, Schema

STATE_SOURCES = ("ground_truth", "estimated")  # the floating base the controller reads (estimation/)
MODES = ("none", "decoupled", "passivity")  # integral-term modes (controller/integral.py)
GAINS = ("mass", "identity")  # the passivity term's K
ANTI_WINDUPS = ("none", "vector", "per_joint")  # how |L s| is bounded (controller/integral.py)
CONTACT_MODELS = ("pyramid", "wrench")  # each a ContactSurface model, controller/constraints.py
# QP backends (controller/qp/solver.py, backends.py): proxsuite's two dense factorisations, DAQP,
# Goldfarb-Idnani (quadprog), PIQP
SOLVERS = ("proxsuite", "proxsuite_primal", "daqp", "quadprog", "piqp")
TASK_DIMS = {"position": 3, "com": 3, "orientation": 3, "pose": 6}
TASK_TYPES = ("posture", *TASK_DIMS)
FRAME_TASKS = ("position", "orientation", "pose")

# One `tasks.<name>` entry's fields; weight, kp and kv have no default (REQUIRED_TASK_FIELDS).
TASK_FIELDS = (
    Param("type", "posture", "what the task tracks", choices=TASK_TYPES),
    Param("weight", 1.0, "the task's weight in the cost (22), times its mask", low=0.0),
    Param("kp", 1.0, "stiffness of the task's PD objective (eqs. 24-26)", low=0.0),
    Param("kv", 1.0, "damping of the task's PD objective", low=0.0),
    Param("frame", "", "position, orientation and pose tasks: a robot-description frame, or an MJCF body/site"),
    Param(
        "mask",
        (1.0, 1.0, 1.0),
        "com, position, orientation, pose tasks: per-row weights, 3 numbers (pose: 6, [x y z roll pitch yaw])",
        low=0.0,
    ),
    Param("active", True, "in the cost from the start"),
    Param("sole", "", "a pose task that replaces this sole's contact while the sole is released"),
)
REQUIRED_TASK_FIELDS = ("type", "weight", "kp", "kv")
_GAINS = {"kp": 50.0, "kv": 15.0}  # the bowing scenario's; scenarios set theirs at run time
PACKAGED_TASKS = {
    "posture": {"type": "posture", "weight": 10.0, **_GAINS},
    "com": {"type": "com", "weight": 1000.0, "mask": [1.0, 1.0, 0.0], **_GAINS},
    "base": {"type": "pose", "frame": "base", "weight": 200.0, "mask": [0.0, 0.0, 5.0, 2.0, 2.0, 2.0], **_GAINS},
    "chest": {"type": "pose", "frame": "chest", "weight": 500.0, "mask": [0.0, 0.0, 0.0, 1.0, 1.0, 1.0], **_GAINS},
    "right_hand": {"type": "pose", "frame": "right_hand", "weight": 100.0, **_GAINS},
    "left_hand": {"type": "pose", "frame": "left_hand", "weight": 100.0, **_GAINS},
    "right_foot": {"type": "pose", "frame": "right_foot", "weight": 500.0, "sole": "right", **_GAINS},
    "left_foot": {"type": "pose", "frame": "left_foot", "weight": 500.0, "sole": "left", **_GAINS},
}

CONTROLLER_PARAMS = Schema(
    node="controller",
    header="Whole-body QP controller (Cisneros et al., IROS 2018), ROS 2 params-file shape.\n"
    "Nested keys become dotted parameter names (integral.mode, tasks.com.weight, ...).\n"
    "Task and constraint defaults are the paper's Tables III and IV; PD gains are the bowing\n"
    "scenario's (kp 50, kv 15); scenarios override gains and references at run time.\n"
    "Generated from CONTROLLER_PARAMS (hrp_qp_control/params/controller.py): edit there, then run\n"
    "python -m hrp_qp_control.params.files",
    notes={
        "integral.passivity": "L = C + K (section II-B)",
        "integral.decoupled": "L = lambda diag(M) on the joints (the DRC-style baseline)",
        "contacts": "the soles, their contact model; kp, kv: Table IV (eq. 34)",
        "tasks": "Table III; each entry: " + ", ".join(p.name for p in TASK_FIELDS) + " (--help)",
        "tasks.right_foot.sole": "active only while the right sole is released",
    },
    sections={"tasks": PACKAGED_TASKS},
    renamed={"period": "control_period", "qp_hold_ticks": "failure_hold_ticks"},  # in 0.2.0
    params=(
        *shared("robot", "control_period"),
        Param(
            "failure_hold_ticks",
            5,
            "QP failures in a row answered with the previous feasible solution shifted to the tick, "
            "then the safe command",
            low=0,
        ),
        Param(
            "state_source",
            "ground_truth",
            "the floating base the controller reads: ground_truth (the simulator's, /floating_base/odom) | "
            "estimated (IMU and leg kinematics, estimation/kinematic_inertial.py; docs/estimation.md)",
            choices=STATE_SOURCES,
        ),
        Param(
            "estimator.velocity_gain",
            10.0,
            "alpha: the base velocity's correction towards the legs' (eq. E2)",
            "1/s",
            positive=True,
        ),
        Param(
            "estimator.tilt_gain",
            25.0,
            "beta: the tilt's correction from the velocity error (eq. E3); alpha = 2 sqrt(beta): critically damped",
            "1/s^2",
            positive=True,
        ),
        Param(
            "estimator.attitude_gain",
            10.0,
            "the orientation's up axis pulled to the estimated tilt (eq. E5)",
            "1/s",
            positive=True,
        ),
        Param("estimator.yaw_gain", 1.0, "the heading pulled to the soles' in contact (eq. E5)", "1/s", low=0.0),
        Param("estimator.gyro_bias_gain", 0.1, "the gyro bias's integral correction (eq. E6)", "1/s", low=0.0),
        Param(
            "estimator.position_gain",
            20.0,
            "the base position's correction towards the legs' (eq. E7)",
            "1/s",
            positive=True,
        ),
        Param(
            "qp.regularization",
            1.0e-6,
            "gamma of eq. (22), on the cost divided by its largest curvature: on the accelerations "
            "and the contact forces' internal part (docs/architecture.md)",
            positive=True,
        ),
        Param(
            "qp.solver",
            "daqp",
            "the QP backend (docs/solvers.md: each measured on our recorded QPs); quadprog and piqp are the "
            "solvers extra",
            choices=SOLVERS,
        ),
        Param(
            "qp.eliminate_equalities",
            False,
            "solve the reduced QP: the equality rows (32), (34) eliminated (controller/qp/reduced.py)",
        ),
        Param("qp.eps_abs", 1.0e-6, "the solver's absolute tolerance", positive=True),
        Param("qp.eps_rel", 0.0, "the solver's relative tolerance", low=0.0),
        Param(
            "qp.max_iter", 12, "proxsuite: outer iterations; with max_iter_in they bound a tick's solve", positive=True
        ),
        Param("qp.max_iter_in", 6, "proxsuite: inner (Newton) iterations per outer one", positive=True),
        Param(
            "qp.active_set_max_iter",
            100,
            "daqp: iterations (one working-set change each) that bound a tick's solve; the recorded "
            "legitimate QPs took at most 17 from a cold start (docs/solvers.md)",
            positive=True,
        ),
        Param(
            "qp.eps_primal_inf",
            1.0e-7,
            "proxsuite: infeasibility test, checked at every Newton step (1e-4, the solver's, and 1e-6 called "
            "feasible wrench-model QPs infeasible)",
            positive=True,
        ),
        Param(
            "qp.max_task_acceleration",
            1.0e4,
            "a task objective beyond it fails the tick unsolved",
            "m/s^2, rad/s^2",
            positive=True,
        ),
        Param("integral.mode", "passivity", "the integral term L s of (30)", choices=MODES),
        Param(
            "integral.gain",
            "mass",
            "passivity K: mass (K = lambda M, Remark 2) | identity (K = lambda I)",
            choices=GAINS,
        ),
        Param(
            "integral.anti_windup",
            "vector",
            "none (the paper's: L s unbounded) | vector (s scaled as a whole until the worst joint's "
            "|(L s)_j| is windup_fraction of its limit) | per_joint (each joint's (L s)_j clamped on its own)",
            choices=ANTI_WINDUPS,
        ),
        Param(
            "integral.windup_fraction",
            0.5,
            "the anti-windup's bound on |(L s)_j|, as a fraction of joint j's torque limit",
            positive=True,
        ),
        Param("integral.reset_on_contact_change", True, "alpha_r <- alpha when a sole makes or breaks contact"),
        Param("integral.passivity.lambda", 200.0, "lambda of the passivity term", "1/s", positive=True),
        Param("integral.passivity.aware", True, "L s inside (32)-(34)"),
        Param("integral.decoupled.lambda", 30.0, "lambda of the decoupled term", "1/s", positive=True),
        Param("integral.decoupled.aware", False, "L s inside (32)-(34) (the baseline: torque only)"),
        Param(
            "contacts.soles",
            ("left", "right"),
            "soles in contact at start (names of the robot description's soles)",
        ),
        Param(
            "contacts.model",
            "pyramid",
            "pyramid (the paper's: 4 generators x 4 vertices per sole) | wrench (a 6D wrench per sole)",
            choices=CONTACT_MODELS,
        ),
        Param("contacts.friction_coefficient", 0.3, "pyramid mu, below the simulated floor's 0.4", positive=True),
        Param("contacts.release_duration", 0.2, "force bound ramp to zero when a sole is released", "s", positive=True),
        Param(
            "contacts.kp",
            (0.0, 0.0, 0.0, 100.0, 100.0, 0.0),
            "surface-frame stiffness [x y z roll pitch yaw]",
            low=0.0,
            length=6,
        ),
        Param("contacts.kv", (200.0,) * 6, "surface-frame damping [x y z roll pitch yaw]", low=0.0, length=6),
        Param(
            "constraints.torque_limit_fraction",
            0.99,
            "QP torque bounds as a fraction of the limits (margin for tolerance)",
            positive=True,
            high=1.0,
        ),
        Param("constraints.position_horizon", 0.05, "joint range bound: q + qdot h + a h^2 / 2", "s", positive=True),
        Param("constraints.velocity_horizon", 0.005, "joint speed bound: qdot + a h", "s", positive=True),
        Param("constraints.velocity_limit", 6.0, "every joint", "rad/s", positive=True),
        Param("constraints.position_margin", 0.0, "kept away from each range end", "rad"),
    ),
)

CONTROLLER_NODE_PARAMS = Schema(  # the controller node's own (command line only: not in the params file)
    node="controller",
    header="",
    params=(
        *shared("mode"),
        *(
            replace(p, in_file=False)
            for p in (
                Param(
                    "mass_error",
                    0.10,
                    "link-mass error of the controller's model (fraction, seeded)",
                    low=0.0,
                    below=1.0,
                ),
                Param("seed", 0, "seed of the link-mass error", low=0),
                Param("diagnostics_period", 0.1, "sim time between /diagnostics messages", "s", positive=True),
                Param(
                    "markers_period",
                    0.2,
                    "sim time between /controller/markers arrays (CoM, support polygon, forces, targets), sent while read; 0: off",
                    "s",
                    low=0.0,
                ),
                Param(
                    "velocity",
                    "measured",
                    "the controller's alpha: measured (the state's velocity) | finite_difference "
                    "(backward difference of the measured configuration over the time since the "
                    "previous state, as the paper)",
                ),
                Param("derate_lambda", True, "realtime: lower lambda to what the measured delay tolerates"),
                Param("thread_priority", 50, PRIORITY_HELP),
            )
        ),
        # the safety supervisor's (controller/safety.py SafetySettings)
        *shared("stale_periods"),
        *(
            replace(p, in_file=False)
            for p in (
                Param("resume_states", 3, "valid fresh states in a row before the QP drives again", low=1),
                Param(
                    "stream_timeout",
                    0.5,
                    "wall s without a valid state message before the state stream is reported lost "
                    "(realtime: also untrusted)",
                    "s",
                    positive=True,
                ),
                Param(
                    "resume_blend_ticks", 10, "ticks over which the safe command's torque fades into the QP's", low=0
                ),
            )
        ),
        *shared("safe_full_torque_error", "safe_damping_time", *STATE_CHECKS),
        Param(
            "task_manager_timeout",
            0.5,
            "lockstep: wall s to wait for a matched task manager's sync before stepping without it (logged, counted)",
            "s",
            positive=True,
            in_file=False,
        ),
    ),
)


def descriptions() -> dict[str, str]:
    """Dotted name -> one line, for --help: every parameter, and every field of the packaged tasks."""
    out = {p.name: p.help() for p in CONTROLLER_PARAMS.params}
    fields = {p.name: p.help() for p in TASK_FIELDS}
    for name, task in PACKAGED_TASKS.items():
        out.update({f"tasks.{name}.{f}": fields[f] for f in task})
    return out


def task_fields_help() -> str:
    """--help's lines on the fields of a `tasks.<name>` entry (a task of one's own takes them too)."""
    lines = ["fields of each tasks.<name> entry (type, weight, kp, kv required):"]
    defaults = {"mask": "all ones", "active": "true"}
    lines += [
        f"  {p.name:<8}  {p.help()}" + (f" (default {defaults[p.name]})" if p.name in defaults else "")
        for p in TASK_FIELDS
    ]
    return "\n".join(lines)
