"""QP failure through the controller node (in process, DDS backend, lockstep with the simulator
core): the previous feasible solution shifted in time for failure_hold_ticks ticks, then the safe command
until the QP solves again; counted in the diagnostics, said once, never an exception; the robot
stays up."""

import numpy as np

from reliability_harness import Loop

HOLD = 5
FAILING = 12  # ticks of solver failure: HOLD held, then the safe command


def test_qp_failure_holds_the_previous_solution_then_the_safe_command(harness, capfd):
    node = harness.controller(failure_hold_ticks=HOLD)
    loop = Loop(harness, node)
    loop.run(0.3)
    ctrl = node.ctrl
    solve = ctrl.qp.solve
    failing = {"on": False}

    def failing_solve(*args):  # a solver error, as proxsuite reports one: no solution this tick
        if failing["on"]:
            ctrl.qp.status = "solver error (injected)"
            return False
        return solve(*args)

    ctrl.qp.solve = failing_solve

    before = loop.run(0.005)[0]
    failing["on"] = True
    held = []
    for _ in range(FAILING):
        s = loop.sim.state()
        tau = loop.tick()
        held.append((tau, node.safety.last_cmd, s))
    failing["on"] = False
    loop.run(1.0)

    cmds = [c for _, c, _ in held]
    assert [c.safe for c in cmds] == [False] * HOLD + [True] * (FAILING - HOLD)
    assert not any(c.ok for c in cmds) and ctrl.held_ticks == HOLD
    # shifted in time: the last solution's torque law at each new state, close to but not the last torque
    for tau, _, _ in held[:HOLD]:
        assert not np.array_equal(tau, before)
        assert np.max(np.abs(tau - before)) < 0.05 * np.max(ctrl.torque_limits)
    # then the safe command: impedance around the posture where it engaged, on the last command
    hold = node.safety.hold
    kp, kd = hold.kp, hold.kd
    q_hold = held[HOLD][2].q[7:]
    tau_ff = held[HOLD - 1][0]
    for tau, _, s in held[HOLD:]:
        expect = np.clip(tau_ff + kp * (q_hold - s.q[7:]) - kd * s.v[6:], -ctrl.torque_limits, ctrl.torque_limits)
        np.testing.assert_allclose(tau, expect, atol=1e-9)
    # the QP drives again and the robot is up
    assert node.safety.last_cmd.ok and not node.safety.last_cmd.safe
    assert min(loop.heights) > loop.desc.min_base_height and loop.heights[-1] > loop.heights[0] - 0.03
    values = {kv.key: kv.value for kv in node._diagnostics(node.safety.last_cmd, loop.stamp).status[0].values}
    assert values["qp_safe_episodes"] == "1" and values["qp_held_ticks"] == str(HOLD)
    assert int(values["qp_failures"]) == FAILING and values["safety"] == "ok"
    assert node.callback_errors == 0
    err = capfd.readouterr().err
    assert err.count("QP failed") == 1 and f"QP failed {HOLD + 1} ticks in a row (solver error (injected))" in err
    assert err.count("QP solves again") == 1
