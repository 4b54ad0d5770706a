"""The task manager's parameters, each defined once (TASK_MANAGER_PARAMS): the node's
`--help`, its checks, config/task_manager.yaml and the core's TaskManagerParams come from it.
No heavy imports: the node's --help reads it without loading the robot libraries."""

from __future__ import annotations

from dataclasses import dataclass, field

from .common import STATE_CHECKS, multiple_of, shared
from .schema import FROM_SCHEMA, Check, Param, Schema, build

_LIMITS = {  # per task kind: default move duration, max rate, max acceleration, and their units
    "com": ((2.0, 0.2, 0.5), ("m/s", "m/s^2"), "the CoM"),
    "position": ((2.0, 0.5, 1.0), ("m/s", "m/s^2"), "hands, feet, ..."),
    "orientation": ((2.0, 1.0, 2.0), ("rad/s", "rad/s^2"), "frame orientations"),
    "posture": ((2.0, 1.0, 2.0), ("rad/s", "rad/s^2"), "per joint"),
}
_SUPPORT = (
    Param(
        "support.com_margin",
        0.02,
        "a CoM goal (or a lift) keeps the CoM this far inside the support polygon's edges",
        "m",
    ),
    Param("support.ground_height", 0.0, "world z of the floor", "m"),
    Param(
        "support.lift_threshold",
        0.005,
        "a foot goal higher than this above the ground lifts the sole",
        "m",
        positive=True,
    ),
    Param(
        "support.touchdown_tolerance",
        0.003,
        "a landing sole this close to the ground is in contact again",
        "m",
        positive=True,
    ),
    Param(
        "support.release_timeout",
        10.0,
        "a lift waits this long at most for the CoM to come over the other sole",
        "s",
        positive=True,
    ),
    Param(
        "support.release_delay",
        0.2,
        "from releasing a sole to starting its foot trajectory (the controller's force ramp)",
        "s",
        low=0.0,
    ),
)
TASK_MANAGER_PARAMS = Schema(
    node="task_manager",
    header="Task manager node (goal topics -> LSPB references and contact switches), ROS 2 params-file shape.\n"
    "Nested keys become dotted parameter names (limits.com.duration, support.com_margin, ...).\n"
    "Generated from TASK_MANAGER_PARAMS (hrp_qp_control/params/task_manager.py): edit there, then run\n"
    "python -m hrp_qp_control.params.files",
    renamed={"reference_period": "control_period"},  # in 0.2.0
    checks=(
        multiple_of("update_period", "control_period"),
        multiple_of("reference_lead", "control_period"),
        Check(
            "min_reference_interval",
            lambda v: 0 <= v["min_reference_interval"] <= v["reference_lead"] - v["update_period"] + 1e-12,
            lambda v: (
                f"must be in [0, reference_lead - update_period] = [0, {v['reference_lead'] - v['update_period']:g}] s, "
                f"got {v['min_reference_interval']:g}"
            ),
        ),
    ),
    params=(
        *shared("robot", "control_period"),
        Param(
            "update_period",
            0.02,
            "sim time between task-manager updates (a multiple of control_period; references are sampled "
            "on the control_period grid)",
            "s",
            positive=True,
        ),
        Param(
            "reference_lead",
            0.2,
            "references and contact switches computed from the state at t take effect at t + lead",
            "s",
            positive=True,
        ),
        Param("wait_for_controller", True, "read the state only once the controller subscribes to our references"),
        Param("scenario", "", "a scenario of config/scenarios to start with (empty: hold half-sitting)"),
        Param("gain_set", "", "the scenario's gain set (empty: the scenario's default)"),
        *(
            Param(f"limits.{kind}.{name}", value, f"{what}, {text}", unit, positive=True)
            for kind, (values, (v_unit, a_unit), text) in _LIMITS.items()
            for name, value, what, unit in zip(
                ("duration", "max_velocity", "max_acceleration"),
                values,
                ("default move duration", "max rate", "max acceleration"),
                ("s", v_unit, a_unit),
            )
        ),
        *_SUPPORT,
        Param(
            "quaternion_tolerance", 1e-3, "accepted | |q| - 1 | of goal orientations (then normalised)", positive=True
        ),
        Param(
            "min_reference_interval",
            0.1,
            "sim s between two references of one task: a faster goal stream is "
            "coalesced to its latest goal (at most reference_lead - update_period)",
            "s",
            low=0.0,
            in_file=False,
        ),
        *shared(*STATE_CHECKS),
    ),
)


@dataclass(frozen=True)
class MotionLimits:
    duration: float  # default duration of a move, s (stretched if the limits need longer)
    vmax: float  # bound on the rate's norm (m/s, rad/s)
    amax: float  # bound on the acceleration's norm (m/s^2, rad/s^2)


def _limits(values: dict) -> dict[str, MotionLimits]:
    return {
        kind: MotionLimits(
            *(float(values[f"limits.{kind}.{f}"]) for f in ("duration", "max_velocity", "max_acceleration"))
        )
        for kind in _LIMITS
    }


def default_limits() -> dict[str, MotionLimits]:
    return _limits(TASK_MANAGER_PARAMS.defaults())


@dataclass
@TASK_MANAGER_PARAMS.fill("support.", names={"quaternion_tolerance": "quaternion_tolerance"})
class TaskManagerParams:
    """The core's part of TASK_MANAGER_PARAMS: support.* and the goals' quaternion tolerance."""

    limits: dict[str, MotionLimits] = field(default_factory=default_limits)  # per task kind
    com_margin: float = FROM_SCHEMA
    quaternion_tolerance: float = FROM_SCHEMA
    ground_height: float = FROM_SCHEMA
    lift_threshold: float = FROM_SCHEMA
    touchdown_tolerance: float = FROM_SCHEMA
    release_timeout: float = FROM_SCHEMA
    release_delay: float = FROM_SCHEMA

    @classmethod
    def from_values(cls, values: dict, where: str = "") -> "TaskManagerParams":
        """From flat dotted parameters (any of TASK_MANAGER_PARAMS), checked (ConfigError naming the key)."""
        v = TASK_MANAGER_PARAMS.read(values, where)
        return build(cls, v, limits=_limits(v))
