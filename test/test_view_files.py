"""The ready views (rviz/hrp_qp_control.rviz, foxglove/hrp_qp_control.json) name the topics, QoS
and frames the nodes and the MCAP logs publish (test_colcon_build: installed to
share/hrp_qp_control/)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import yaml

from hrp_qp_control.ros import state_topics as st
from hrp_qp_control.ros.view import markers as mk
from hrp_qp_control.ros.view import robot_model as rm

REPO = Path(__file__).resolve().parents[1]
# what the nodes publish, and what the MCAP logs add (ros/mcap_log.py)
PUBLISHED = {
    rm.ROBOT_DESCRIPTION,
    mk.MARKERS,
    st.COM,
    "/diagnostics",
    *(st.foot_wrench_topic(s) for s in ("left", "right")),
}
LOGGED = {f"/controller/expected_wrenches/{s}" for s in ("left", "right")} | {"/controller/desired/com"}


def test_the_rviz_view_shows_the_robot_and_the_markers():
    view = yaml.safe_load((REPO / "rviz" / "hrp_qp_control.rviz").read_text())["Visualization Manager"]
    assert view["Global Options"]["Fixed Frame"] == st.WORLD_FRAME
    displays = {d["Class"].split("/")[-1]: d for d in view["Displays"]}
    model = displays["RobotModel"]
    assert model["Enabled"] and model["Description Source"] == "Topic"
    assert model["Description Topic"]["Value"] == rm.ROBOT_DESCRIPTION
    assert (
        model["Description Topic"]["Durability Policy"] == "Transient Local"
        and rm.ROBOT_DESCRIPTION_QOS.transient_local
    )
    markers = displays["MarkerArray"]
    assert markers["Enabled"] and markers["Topic"]["Value"] == mk.MARKERS
    assert markers["Topic"]["Reliability Policy"] == "Reliable" and mk.MARKERS_QOS.reliable
    topics = {d["Topic"]["Value"] for d in view["Displays"] if "Topic" in d}
    assert topics <= PUBLISHED and view["Views"]["Current"]["Target Frame"] == st.BASE_FRAME


def test_the_foxglove_layout_shows_the_robot_and_plots_published_or_logged_topics():
    layout = json.loads((REPO / "foxglove" / "hrp_qp_control.json").read_text())
    panels = layout["configById"]
    three_d = panels["3D!robot"]
    assert three_d["layers"]["robot"]["topic"] == rm.ROBOT_DESCRIPTION and three_d["followTf"] == st.BASE_FRAME
    assert three_d["topics"][mk.MARKERS]["visible"]
    plotted = {p["value"].split(".")[0] for panel in panels.values() for p in panel.get("paths", [])}
    assert plotted and plotted <= PUBLISHED | LOGGED, plotted - PUBLISHED - LOGGED
    assert panels["DiagnosticSummary!controller"]["topicToRender"] == "/diagnostics"
    used = set(re.findall(r'"([A-Za-z0-9]+![a-z_]+)"', json.dumps(layout["layout"])))
    assert used == set(panels)  # every panel placed, none missing
