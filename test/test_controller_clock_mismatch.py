"""A realtime controller on another clock than its simulator (use_sim_time set on one side only):
its first states are hours old by its ROS time, none is ever fresh; it says why, in the log, and
commands nothing (in process, DDS backend)."""

from reliability_harness import Loop


def test_a_clock_mismatch_is_named(harness, capfd):
    node = harness.controller(mode="realtime")
    loop = Loop(harness, node)
    for _ in range(3):
        joints, odom = loop.messages()  # stamped in sim time, seconds after 1970
        loop.on_joints(joints)
        loop.on_odom(odom)
        node._on_timer()
    assert node.published == [] and not node.safety.watch.trusted
    err = capfd.readouterr().err
    assert "no state was ever fresh: is use_sim_time the same here and in the simulator?" in err
