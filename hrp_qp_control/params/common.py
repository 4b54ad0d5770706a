"""What several nodes share, defined once: the robot, the control period, the mode, the safe hold's
gains, the staleness of a state or command, the checks of every state read.

Each node's schema (params/controller.py, params/task_manager.py, sim_bridge/param_defs.py) takes
these by name (`shared`); only whether a parameter is in the node's params file is the node's.
"""

from __future__ import annotations

from dataclasses import replace

from .schema import Check, Param

PRIORITY_HELP = (
    "realtime: SCHED_FIFO priority of the node's threads (1-99; 0: normal scheduling); "
    "without the privilege, a warning and normal scheduling"
)
COMMON = {
    p.name: p
    for p in (
        Param("robot", "hrp5p_like", "a packaged robot (hrp5p_like, talos, h1) or a robot file"),
        Param(
            "control_period", 0.005, "the control tick T: a state, a command, a reference sample", "s", positive=True
        ),
        Param(
            "mode",
            "lockstep",
            "lockstep (the simulator waits for each tick's command; one controller step per state) | "
            "realtime (the wall clock paces the simulator; the controller steps on a timer on ROS time)",
            choices=("lockstep", "realtime"),
            in_file=False,
        ),
        Param(
            "stale_periods",
            4,
            "realtime: a state (controller) or the state a command answers (simulator) older than this "
            "many control periods is stale",
            low=1,
            in_file=False,
        ),
        Param(
            "safe_full_torque_error",
            0.1,
            "the safe hold (controller/safety.py): posture error that gives a joint its full torque",
            "rad",
            positive=True,
            in_file=False,
        ),
        Param("safe_damping_time", 0.01, "the safe hold: damping gain / stiffness", "s", low=0.0, in_file=False),
        Param(
            "max_joint_speed", 50.0, "states with a faster joint are rejected", "rad/s", positive=True, in_file=False
        ),
        Param(
            "joint_range_tolerance",
            0.2,
            "states with a joint this far outside its range are rejected",
            "rad",
            low=0.0,
            in_file=False,
        ),
    )
}
STATE_CHECKS = ("max_joint_speed", "joint_range_tolerance")  # of every state a node reads (ros/state_input.py)


def shared(*names: str, in_file: bool | None = None) -> tuple[Param, ...]:
    """The common parameters `names`; `in_file` (if given): whether they are in the node's params file."""
    return tuple(COMMON[n] if in_file is None else replace(COMMON[n], in_file=in_file) for n in names)


def state_check_defaults() -> dict:
    """max_joint_speed and joint_range_tolerance's defaults (for a reader with no parameters)."""
    return {n: COMMON[n].default for n in STATE_CHECKS}


def multiple_of(name: str, period: str) -> Check:
    """`name` (s) a positive whole number of `period`s (s), to the nanosecond."""
    ns = lambda v, n: int(round(float(v[n]) * 1e9))
    return Check(
        name,
        lambda v: ns(v, period) > 0 and ns(v, name) > 0 and ns(v, name) % ns(v, period) == 0,
        lambda v: f"must be a positive multiple of {period} ({v[period]:g} s), got {v[name]:g}",
    )
