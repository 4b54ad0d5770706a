"""Process settings for a node's real-time loop: the garbage collector, and real-time scheduling
(Linux) as ros2_control's `thread_priority`.

Python's cyclic garbage collector, when a generation fills, traverses every tracked object of the
generations it collects: once the node holds its model, solver, middleware and message types, a
full collection took several milliseconds, in the middle of a tick (a goal flood, allocating
message objects at 1 kHz, set it off every few seconds: 7.5 ms ticks). Freezing what start-up
built moves it out of the collector's sight; collections then look only at objects made since.

The 200 Hz loop shares the machine with the task manager, goal senders, loggers: under the normal
(fair) scheduler a burst of their work delays a tick past its deadline. SCHED_FIFO lets the loop's
process run as soon as it is ready. It is set on every thread the process has at the call, the
middleware's receive threads included (a command stuck in a queue misses the deadline as surely
as a late tick); threads made later inherit it. The controller blocks between ticks. The
simulator does too while it keeps up with the wall clock, but one that cannot (a `rate_factor` the
machine does not sustain) runs without pause: its default priority is below the controller's, so
that it never holds the controller off a core, and the kernel's real-time throttling
(sched_rt_runtime_us) keeps a share of each core for the normally scheduled processes.
"""

from __future__ import annotations

import gc
import os
from contextlib import contextmanager

PRIORITY_RANGE = (1, 99)  # the `thread_priority` parameter's (params/common.py), 0 being off


def freeze_startup_objects() -> None:
    """Collect, then exempt every object alive now from future collections (call when ready to run)."""
    gc.collect()
    gc.freeze()


def _threads() -> list[int]:
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]  # the calling thread


def checked_priority(priority) -> int:
    lo, hi = PRIORITY_RANGE
    if isinstance(priority, bool) or not isinstance(priority, int) or not (priority == 0 or lo <= priority <= hi):
        raise ValueError(f"thread_priority must be 0 (off) or an integer in [{lo}, {hi}], got {priority!r}")
    return priority


def use_realtime_priority(priority: int) -> str | None:
    """SCHED_FIFO at `priority` (checked_priority) for all of this process's threads; None, or why not
    (the process then keeps its normal scheduling). 0: leave the scheduling alone (None)."""
    if priority == 0:
        return None
    if not hasattr(os, "sched_setscheduler"):
        return "SCHED_FIFO is not available on this platform"
    param = os.sched_param(priority)
    for tid in _threads():
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
        except PermissionError:
            return (
                "no permission for SCHED_FIFO (needs CAP_SYS_NICE or an rtprio limit, e.g. "
                "'@realtime - rtprio 99' in /etc/security/limits.conf)"
            )
        except ProcessLookupError:  # the thread ended meanwhile
            pass
    return None


@contextmanager
def node_loop(warn, realtime: bool, priority: int):
    """Around a node's loop, once it is ready: the real-time priority in realtime mode (`warn` told
    why not, if it cannot be had) and the start-up objects frozen; thawed at the end, so that the
    interpreter's exit finalises them (frozen, the extension objects among them are reported leaked)."""
    if realtime:
        why_not = use_realtime_priority(priority)
        if why_not:
            warn(f"normal scheduling: {why_not}")
    freeze_startup_objects()
    try:
        yield
    finally:
        gc.unfreeze()
