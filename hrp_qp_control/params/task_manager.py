"""The task manager's parameters, each defined once (TASK_MANAGER_PARAMS): the node's
`--help`, its checks, config/task_manager.yaml and the core's TaskManagerParams come from it.
No heavy imports: the node's --help reads it without loading the robot libraries."""

from __future__ import annotations

from dataclasses import dataclass, field

from .schema import Param, Schema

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
    params=(
        Param("robot", "hrp5p_like", "a packaged robot (hrp5p_like, talos, h1) or a robot file"),
        Param(
            "reference_period", 0.005, "the controller's tick: references are sampled on this grid", "s", positive=True
        ),
        Param(
            "update_period",
            0.02,
            "sim time between task-manager updates (a multiple of reference_period)",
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
    ),
)


def _default(name: str) -> float:
    return float(TASK_MANAGER_PARAMS[name].value)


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
class TaskManagerParams:
    """The core's part of TASK_MANAGER_PARAMS (defaults from there)."""

    limits: dict[str, MotionLimits] = field(default_factory=default_limits)  # per task kind
    com_margin: float = _default("support.com_margin")
    quaternion_tolerance: float = _default("quaternion_tolerance")
    ground_height: float = _default("support.ground_height")
    lift_threshold: float = _default("support.lift_threshold")
    touchdown_tolerance: float = _default("support.touchdown_tolerance")
    release_timeout: float = _default("support.release_timeout")
    release_delay: float = _default("support.release_delay")

    @classmethod
    def from_values(cls, values: dict, where: str = "") -> "TaskManagerParams":
        """From flat dotted parameters (any of TASK_MANAGER_PARAMS), checked (ConfigError naming the key)."""
        v = TASK_MANAGER_PARAMS.read(values, where)
        return cls(
            limits=_limits(v),
            quaternion_tolerance=float(v["quaternion_tolerance"]),
            **{p.name.split(".", 1)[1]: float(v[p.name]) for p in _SUPPORT},
        )
