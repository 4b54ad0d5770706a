"""What several nodes share, defined once."""

from __future__ import annotations

from .schema import Param

PRIORITY_HELP = (
    "realtime: SCHED_FIFO priority of the node's threads (1-99; 0: normal scheduling); "
    "without the privilege, a warning and normal scheduling"
)
# The checks of every state a node reads (ros/state_input.py): the controller's and the task manager's.
STATE_CHECKS = (
    Param("max_joint_speed", 50.0, "states with a faster joint are rejected", "rad/s", positive=True, in_file=False),
    Param(
        "joint_range_tolerance",
        0.2,
        "states with a joint this far outside its range are rejected",
        "rad",
        low=0.0,
        in_file=False,
    ),
)
