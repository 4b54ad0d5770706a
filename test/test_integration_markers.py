"""/controller/markers from the three nodes over DDS: every `markers_period` of sim time an array with
the CoM (the controller's /controller/com of that stamp), its target, the support polygon of both
soles standing, and each sole's calculated and measured force arrow (the measured one a
/foot_wrenches value the simulator sent); and with `markers_period:=0` nothing is built or
subscribed."""

from __future__ import annotations

from types import SimpleNamespace as NS

import numpy as np
import pytest

from hrp_qp_control.ros.conversions import time_to_ns
from hrp_qp_control.ros.launch_support import node_commands
from hrp_qp_control.ros.view import markers as mk

from launch_fixtures import Bringup, here_or_on_dds

pytestmark = pytest.mark.integration
PERIOD_NS = 200_000_000  # the default markers_period


def test_the_nodes_markers_show_the_com_the_polygon_and_the_forces(request):
    if not here_or_on_dds(request):  # the sourced ROS 2 lacks the viewers' messages
        return
    b = Bringup(node_commands(extra={"sim_bridge": ["-p", "max_sim_time:=1.0"]})).start()
    arrays = {}
    b.node.create_subscription(
        b.ros.msgs.get("visualization_msgs/msg/MarkerArray"),
        mk.MARKERS,
        lambda m: arrays.__setitem__(time_to_ns(m.markers[0].header.stamp), {x.ns: x for x in m.markers}),
        b.ros.qos_of(mk.MARKERS_QOS),
    )
    codes = b.run_to_end("sim_bridge", 180.0)
    assert codes["sim_bridge"] == 0, b.log_text()
    stamps = sorted(arrays)
    # one every period of sim time from the first after this reader matched
    assert len(stamps) >= 4 and stamps == [stamps[0] + k * PERIOD_NS for k in range(len(stamps))], stamps
    for stamp in stamps:
        by = arrays[stamp]
        assert set(by) >= {"com", "com_target", "support_polygon"}
        p = by["com"].pose.position
        if stamp in b.seen.com:
            assert np.array_equal([p.x, p.y, p.z], b.seen.com[stamp])  # the controller's CoM of that state
        poly = by["support_polygon"]
        xy = np.array([(pt.x, pt.y) for pt in poly.points])
        area = 0.5 * np.sum(xy[:-1, 0] * xy[1:, 1] - xy[1:, 0] * xy[:-1, 1])
        # both soles: at least the 4 outer corners, closed, counter-clockwise, wider than one sole
        assert poly.action == poly.ADD and len(xy) >= 5 and np.array_equal(xy[0], xy[-1]) and area > 0
        assert np.ptp(xy[:, 1]) > 0.15
        for sole in ("left", "right"):
            calc, meas = by[f"force_calculated/{sole}"], by[f"force_measured/{sole}"]
            assert calc.header.frame_id == meas.header.frame_id != "world"  # the sole's centre frame
            assert calc.points[1].z > 0.2  # standing: over 200 N on each sole (FORCE_SCALE m per N)
            if meas.action == meas.ADD:
                heard = [w[2] * mk.FORCE_SCALE for s, w in b.seen.wrenches[sole].items() if s <= stamp]
                assert meas.points[1].z in heard
    assert sum(by["force_measured/left"].action == by["force_measured/left"].ADD for by in arrays.values()) > 1


def test_markers_off_or_unread_build_and_subscribe_nothing(request):
    """markers_period 0: no publisher, no subscription; on but with no reader: the publisher only,
    no array built, the sole wrenches not subscribed."""
    if not here_or_on_dds(request):  # the sourced ROS 2 lacks the viewers' messages
        return
    made = []

    class Publisher:
        readers = 0

        def get_subscription_count(self):
            return self.readers

        def publish(self, msg):
            made.append(("published", msg))

    pub = Publisher()
    node = NS(
        create_publisher=lambda *a: made.append(("publisher", a[1])) or pub,
        create_subscription=lambda *a: made.append(("subscription", a[1])),
    )
    out = mk.MarkerOutput(NS(), node, ctrl=None, period_s=0.0, log=None)
    out.publish(None, 0)
    assert not out.on and made == []
    from hrp_qp_control.controller.config import ControllerConfig
    from hrp_qp_control.controller.controller import WholeBodyController
    from hrp_qp_control.robot.description import RobotDescription
    from hrp_qp_control.ros.mcap_log import _factory

    ctrl = WholeBodyController(RobotDescription.load(), ControllerConfig.load())
    out = mk.MarkerOutput(NS(msgs=NS(get=_factory), qos_of=lambda q: q), node, ctrl, 0.2, log=None)
    out.publish(None, 0)  # due, unread: cmd is never looked at
    assert made == [("publisher", mk.MARKERS)] and out.measured is None
