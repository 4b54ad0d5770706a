"""A stale state stream in realtime mode (ROS time advances, the state does not), through the
controller node in process (DDS backend, sim time fed through its /clock callback, the 200 Hz timer
callback driven tick by tick, the simulator core applying the latest command at each physics step):
past stale_periods the node publishes the safe command and ERROR diagnostics, says so once, and
hands back to the QP without a torque jump when states flow again; the robot stays up."""

import numpy as np


from reliability_harness import Loop

PERIOD_NS = 5_000_000
OUTAGE = 30  # control periods without a state (150 ms)


HARNESS_ROS_ARGS = ("-p", "use_sim_time:=true")  # for the `harness` fixture (conftest.py)


def test_stale_state_in_realtime_gets_the_safe_command_then_a_bumpless_resume(harness, capfd):
    node = harness.controller(mode="realtime", stale_periods=4)
    loop = Loop(harness, node)
    applied = []

    def tick(with_state=True):
        stamp = loop.stamp
        loop.clock()
        if with_state:
            joints, odom = loop.messages()
            loop.on_joints(joints)
            loop.on_odom(odom)
        node._on_timer()
        tau = node.published[-1][1]  # realtime: the latest command, whatever state it answers
        applied.append((stamp, tau, node.published[-1][0]))
        loop.sim.step(tau, loop.steps)
        loop.heights.append(loop.sim.state().q[2])

    for _ in range(60):
        tick()
    assert node.safety.last_cmd.ok and node.safety.watch.trusted
    for _ in range(OUTAGE):
        tick(with_state=False)
    assert not node.safety.watch.trusted and "ms old" in node.safety.watch.reason
    diag = node._diagnostics(node.safety.last_cmd, loop.stamp).status[0]
    assert diag.level == diag.ERROR and diag.message.startswith("state untrusted: latest state")
    for _ in range(60):
        tick()
    assert node.safety.watch.trusted and node.safety.last_cmd.ok and not node.safety.last_cmd.safe

    # the safe command went out once the latest state was older than 4 periods, answering that state
    last_state = 59 * PERIOD_NS
    stale = [(s, tau, answered) for s, tau, answered in applied if 60 * PERIOD_NS <= s < (60 + OUTAGE) * PERIOD_NS]
    assert all(answered == last_state for _, _, answered in stale)
    assert node.safety.safe_commands >= 1
    # no torque jump into the safe command and back (bumpless hand-back: 0.3 % of the limits per tick)
    limits = node.safety.hold.limits
    taus = [tau for _, tau, _ in applied]
    steps = [np.max(np.abs(b - a) / limits) for a, b in zip(taus[50:], taus[51:])]
    assert max(steps) < 0.003, max(steps)
    assert min(loop.heights) > loop.desc.min_base_height and loop.heights[-1] > loop.heights[0] - 0.03
    err = capfd.readouterr().err
    assert err.count("state stream untrusted (latest state") == 1 and err.count("trusted again") == 1
    assert node.callback_errors == 0
