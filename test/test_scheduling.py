"""The real-time process settings (hrp_qp_control/runtime/scheduling.py), each in a fresh process: the
priority reaches every thread the process has (or the reason it cannot is returned), and start-up
objects leave the garbage collector's sight."""

import json
import subprocess
import sys
import textwrap

import pytest

from hrp_qp_control.runtime.scheduling import checked_priority, use_realtime_priority

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="SCHED_FIFO and /proc are Linux's")


def _run(code: str) -> dict:
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


@pytest.mark.parametrize("bad", [-1, 100, 2.5, True, "50"])
def test_priority_out_of_range_or_ill_typed_is_refused(bad):
    with pytest.raises(ValueError, match="thread_priority must be 0"):
        checked_priority(bad)


def test_priority_zero_leaves_the_scheduling_alone():
    assert checked_priority(0) == 0 and use_realtime_priority(0) is None


@linux_only
def test_fifo_on_every_thread_or_the_reason_why_not():
    r = _run("""
        import json, os, threading
        from hrp_qp_control.runtime.scheduling import use_realtime_priority
        done = threading.Event()
        worker = threading.Thread(target=done.wait)  # a thread made before the call, like a DDS receive thread
        worker.start()
        why_not = use_realtime_priority(10)
        policies = [os.sched_getscheduler(int(t)) for t in os.listdir("/proc/self/task")]
        done.set()
        worker.join()
        print(json.dumps({"why_not": why_not, "policies": policies, "fifo": os.SCHED_FIFO,
                          "priority": os.sched_getparam(0).sched_priority}))
    """)
    if r["why_not"] is not None:  # an unprivileged machine: said, and nothing changed
        assert "permission" in r["why_not"] and r["fifo"] not in r["policies"]
    else:
        assert len(r["policies"]) >= 2 and set(r["policies"]) == {r["fifo"]} and r["priority"] == 10


def test_freeze_exempts_startup_objects_from_collection():
    r = _run("""
        import gc, json
        from hrp_qp_control.runtime.scheduling import freeze_startup_objects
        kept = [[i] for i in range(10000)]  # container objects the collector would traverse
        before = gc.get_freeze_count()
        freeze_startup_objects()
        print(json.dumps({"before": before, "after": gc.get_freeze_count(), "kept": len(kept)}))
    """)
    assert r["before"] == 0 and r["after"] >= r["kept"]
