"""DDS backend timers on ROS time: like rcl, ROS time going back beyond a timer's last call (a new
simulation's /clock) restarts its period from the new time; a late timer runs once."""

import pytest

pytest.importorskip("cyclonedds")

from hrp_qp_control.ros.middleware.dds_backend import Clock, Timer  # noqa: E402

PERIOD_NS = 10_000_000


def _sim_clock_and_timer():
    clock = Clock()
    clock._enable_sim_time()
    fired = []
    timer = Timer(clock, PERIOD_NS / 1e9, lambda: fired.append(clock.now().nanoseconds))
    return clock, timer, fired


def _play(clock, timer, start_ns, stop_ns):
    for t in range(start_ns, stop_ns + 1, PERIOD_NS // 2):
        clock._set_sim_time(t)
        timer._fire_if_due()


def test_timer_restarts_when_ros_time_goes_back():
    clock, timer, fired = _sim_clock_and_timer()
    _play(clock, timer, 0, 5 * 10**9)
    assert fired[-1] == 5 * 10**9
    fired.clear()
    _play(clock, timer, 0, 5 * PERIOD_NS)  # a new simulation from t = 0
    assert fired == [k * PERIOD_NS for k in range(1, 6)]


def test_small_step_back_keeps_the_schedule_and_a_late_timer_runs_once():
    clock, timer, fired = _sim_clock_and_timer()
    _play(clock, timer, 0, 2 * PERIOD_NS)
    clock._set_sim_time(2 * PERIOD_NS + 1)  # after the last call, then back to it: not beyond it
    clock._set_sim_time(2 * PERIOD_NS)
    timer._fire_if_due()
    assert fired == [PERIOD_NS, 2 * PERIOD_NS]
    clock._set_sim_time(7 * PERIOD_NS + 1)  # five periods late: one call, next on the grid
    timer._fire_if_due()
    timer._fire_if_due()
    assert fired == [PERIOD_NS, 2 * PERIOD_NS, 7 * PERIOD_NS + 1]
    assert timer._next == 8 * PERIOD_NS
