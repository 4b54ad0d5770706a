"""The task manager reads the state only on its update grid (the node in process on the DDS
backend, fed through its own subscription callbacks as the middleware hands over the bytes): the
states between two updates are left undecoded, both halves of a due stamp are read, and a state
stamped back (a new simulation) is read and followed, the grid starting again on the new timeline."""

from hrp_qp_control.ros import state_topics as st

from reliability_harness import Loop, callbacks

PERIOD_NS = 5_000_000


def test_states_are_read_on_the_update_grid_and_a_new_simulation_is_followed(harness):
    tm = harness.task_manager()
    tm.subscribe_state()
    cb = callbacks(tm)
    loop = Loop(harness, harness.controller())  # its simulator's messages
    per_update = tm.update_ns // PERIOD_NS  # states per update (4 at the defaults)
    updates = []

    def feed(stamp):
        joints, odom = loop.messages()
        for msg in (joints, odom):
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        before = tm.next_update
        cb[st.JOINT_STATES](joints)
        cb[st.ODOM](odom)
        if tm.next_update != before:
            updates.append(stamp)

    for k in range(3 * per_update):
        feed(k * PERIOD_NS)
    assert updates == [k * tm.update_ns for k in range(3)]
    assert tm.unread_states == 2 * 3 * (per_update - 1)  # both halves of the states between
    assert tm.restarts == 0 and tm.states.rejects.total == 0
    # the simulator restarts: its first state, then the grid again from there
    for k in range(2 * per_update):
        feed(k * PERIOD_NS)
    assert tm.restarts == 1
    assert updates[3:] == [0, tm.update_ns]
