"""The realtime controller's 200 Hz tick against the order its inputs arrive in, through the
controller node in process (DDS backend, sim time fed through its /clock callback, the timer
callback driven tick by tick, the simulator core applying the latest command): a tick whose clock
message came in before the state of its stamp is owed, and that state is stepped on arrival, so no
state is skipped whichever comes first; the robot stays up."""

from reliability_harness import Loop

HARNESS_ROS_ARGS = ("-p", "use_sim_time:=true")  # for the `harness` fixture (conftest.py)


def test_a_tick_before_its_state_steps_the_state_on_arrival(harness):
    node = harness.controller(mode="realtime")
    loop = Loop(harness, node)

    def tick(clock_first: bool):
        stamp = loop.stamp
        joints, odom = loop.messages()
        sent = len(node.published)
        if clock_first:
            loop.clock()
            node._on_timer()  # the tick: no state of its stamp yet
            assert node.tick_owed and (not node.published or node.published[-1][0] < stamp)
            loop.on_joints(joints)
            loop.on_odom(odom)  # completes the state: stepped at once
        else:
            loop.on_joints(joints)
            loop.on_odom(odom)
            loop.clock()
            node._on_timer()
        assert not node.tick_owed
        assert len(node.published) == sent + 1 and node.published[-1][0] == stamp
        loop.sim.step(node.published[-1][1], loop.steps)
        loop.heights.append(loop.sim.state().q[2])

    for k in range(200):
        tick(clock_first=k % 3 != 0)
    assert node.safety.skipped_ticks == 0 and node.ctrl.ticks == 200
    assert node.safety.last_cmd.ok and not node.safety.last_cmd.safe
    assert min(loop.heights) > loop.desc.min_base_height and loop.heights[-1] > loop.heights[0] - 0.03
    assert node.callback_errors == 0
