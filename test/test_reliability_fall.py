"""A fall (base below the robot's min height or tilted beyond its max tilt) through the controller
node in process (DDS backend, lockstep with the simulator core): a shove topples the robot; the
controller switches to the safe command, says so once (not 200 times a second), reports ERROR
diagnostics and keeps answering every state without an exception."""

import mujoco
import numpy as np

from reliability_harness import Loop


def test_fall_switches_to_the_safe_command_and_says_it_once(harness, capfd):
    node = harness.controller()
    loop = Loop(harness, node)
    loop.run(0.2)
    assert not node.safety.fall.fallen and node.safety.last_cmd.ok
    # tip the robot 60 degrees forward about its waist (a shove would leave the QP failing, slowly,
    # for the 40 ticks of the fall: that part is the QP-failure test's)
    m, d = loop.sim.mj_model, loop.sim.mj_data
    rq = m.jnt_qposadr[m.body_jntadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, loop.desc.floating_base_body)]]
    tilt = np.radians(60.0)
    d.qpos[rq + 3 : rq + 7] = [np.cos(tilt / 2), 0.0, np.sin(tilt / 2), 0.0]
    mujoco.mj_forward(m, d)
    for _ in range(5):
        loop.tick()
        if node.safety.fall.fallen:
            break
    assert node.safety.fall.fallen
    fell_at = loop.stamp
    taus = loop.run(0.5)  # 100 more ticks on the floor
    hold = node.safety.hold
    s = loop.sim.state()
    # the safe command: the hold's law at the state it answered, within the torque limits
    assert node.safety.last_cmd.safe and hold.engaged
    assert all(np.all(np.abs(t) <= hold.limits) for t in taus)
    assert node.safety.safe_commands >= 100 and node.callback_errors == 0
    values = {kv.key: kv.value for kv in node._diagnostics(node.safety.last_cmd, loop.stamp).status[0].values}
    diag = node._diagnostics(node.safety.last_cmd, loop.stamp).status[0]
    assert values["fall_detected"] == "true" and values["safety"].startswith("fallen: base")
    assert diag.level == diag.ERROR and diag.message.startswith("fallen")
    err = capfd.readouterr().err
    assert err.count("fall detected") == 1, err
    assert f"fall detected at t = {(fell_at - 5_000_000) / 1e9:.3f} s" in err
    assert "base tilt 60.0 deg beyond the limit" in values["safety"]
    assert np.all(np.isfinite(s.q)) and s.q[2] < 0.6  # on the floor, in one piece
