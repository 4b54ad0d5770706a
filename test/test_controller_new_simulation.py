"""The controller node at a new simulation, realtime (in process, DDS backend, sim time fed through
its /clock callback, the 200 Hz timer driven tick by tick, the simulator core applying the latest
command): what was pending from the old timeline goes at the new one's first state, what the task
manager sends for the new timeline after that state (even before the timer steps it) is kept, and
the controller resets onto the new state."""

from reliability_harness import Loop


HARNESS_ROS_ARGS = ("-p", "use_sim_time:=true")  # for the `harness` fixture (conftest.py)


def test_a_new_simulation_drops_the_old_timelines_pending_items_only(harness):
    node = harness.controller(mode="realtime")
    loop = Loop(harness, node)
    clock = loop.clock

    def state():
        joints, odom = loop.messages()
        loop.on_joints(joints)
        loop.on_odom(odom)

    def tick():
        clock()
        state()
        node._on_timer()
        loop.sim.step(node.published[-1][1], loop.steps)

    for _ in range(60):
        tick()
    applied = []
    node.refs.pending.push(int(2.0e9), "old reference", lambda: applied.append("old"))
    node.refs._settings_seen[("gains", "com")] = int(1.0e9)
    node.refs.sync = object()  # a heartbeat of the old timeline

    loop.sim.reset()  # a new simulation: its time starts at 0 again
    resets = node.ctrl.reset_count
    clock()
    state()  # its first state arrives; the task manager, seeing it too, publishes for the new timeline
    assert len(node.refs.pending) == 0 and node.refs._settings_seen == {} and node.refs.sync is None
    node.refs.pending.push(int(0.2e9), "new reference", lambda: applied.append("new"))
    node._on_timer()  # only now the timer steps the new state
    assert node.ctrl.reset_count == resets + 1 and node.last_stamp == 0
    loop.sim.step(node.published[-1][1], loop.steps)
    for _ in range(50):
        tick()
    assert applied == ["new"]
