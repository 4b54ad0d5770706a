"""A goal flood in realtime mode, real processes over DDS: 3,000 CoM goals (nine in ten valid, on
a 5 mm ramp; one in ten NaN) while the 200 Hz loop runs, sent in bursts of half the task manager's
goal queue as fast as the publisher takes them, each burst once the task manager has counted the
one before. Every goal is counted (accepted or rejected with its reason), the goals keep their
arrival order (the CoM ends at the last one), the robot stands, every process is alive.

Nothing here depends on the machine's speed: the bursts wait on the task manager's count, not on
the clock (timeouts only bound a hung run). How many goals per second a machine sustains, and the
200 Hz loop's deadline misses meanwhile, are a benchmark figure: `hrpqp bench` ("goal_flood").
"""

import math

import numpy as np
import pytest

from hrp_qp_control.cli.launch import node_commands
from hrp_qp_control.ros.goal_input import GOAL_DEPTH

from launch_fixtures import Bringup

pytestmark = pytest.mark.integration
N_GOALS = 3_000  # six bursts of half the goal queue
BURST = GOAL_DEPTH // 2  # never more in flight than the reader's queue holds
RAMP = 0.005  # m: the valid goals' y offsets go from 0 to this, in sending order
HUNG_S = 120.0  # a burst not counted within this is a hung run, not a slow one


def test_goal_flood_realtime(robot):
    b = Bringup(node_commands(realtime=True))
    b.start()
    try:
        b.wait_sim_time(1.0, 90.0)
        Point = b.ros.msgs.get("geometry_msgs/msg/PointStamped")
        pub = b.node.create_publisher(
            Point, "/task_manager/com_goal", b.ros.qos_of(b.ros.QosSpec(reliable=True, depth=GOAL_DEPTH))
        )
        b.wait_until(lambda: pub.get_subscription_count() >= 1, 120.0, "the goal subscription")
        z0 = b.seen.odom[min(b.seen.odom)][0][2]
        com0 = b.com_at_latest()
        valid = bad = 0
        last_goal = None
        for start in range(0, N_GOALS, BURST):
            for k in range(start, min(N_GOALS, start + BURST)):
                m = Point()
                m.header.frame_id = "world"
                if k % 10 == 9:
                    m.point.x, m.point.y, m.point.z = math.nan, com0[1], com0[2]
                    bad += 1
                else:
                    last_goal = com0 + np.array([0.0, RAMP * k / (N_GOALS - 1), 0.0])
                    m.point.x, m.point.y, m.point.z = (float(v) for v in last_goal)
                    valid += 1
                pub.publish(m)
            counted = lambda valid=valid, bad=bad: (
                b.last_status().get("accepted_goals") == str(valid) and b.last_status().get("rejections") == str(bad)
            )
            b.wait_until(counted, HUNG_S, f"{valid} accepted and {bad} rejected goals (last status {b.last_status()})")
        # arrival order kept: the CoM settles at the last goal (2 s LSPB + 0.2 s lead)
        b.wait_sim_time(b.seen.latest_time() + 3.0, 60.0)
        com = b.com_at_latest()
        assert np.linalg.norm(com[:2] - last_goal[:2]) < 0.002, (com, last_goal)
        z = b.base_heights()
        assert z.min() > robot.min_base_height and z.min() > z0 - 0.05
        assert b.alive()
        assert "NaN or inf" in b.last_status()["last_rejection"]
    finally:
        codes = b.stop()
    assert codes == {"task_manager": 0, "controller": 0, "sim_bridge": 0}, b.log_text()
