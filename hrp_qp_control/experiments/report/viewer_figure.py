"""docs/figures/viewer.png: what RViz or Foxglove show with the package's view, drawn offscreen with
matplotlib from the messages themselves: the URDF of /robot_description, each link placed by the
/tf and /tf_static of that state (composed from `world` down, as a viewer does), and the controller's
/controller/markers array of the same state (arrows in the soles' frames placed the same way).

The state: the robot standing in the in-process closed loop (the packaged controller and
simulator), its left hand given a target 0.15 m ahead and 0.1 m up shortly before the picture, so
the target arrow stands apart from the hand.

    python -m hrp_qp_control.experiments.report.viewer_figure [OUT.png] [--robot NAME]
"""

from __future__ import annotations

import argparse
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

HAND_OFFSET = np.array([0.15, 0.0, 0.1])  # m, the left hand's target from where it is
RUN_S, TARGET_AT_S = 0.8, 0.6  # the picture's time; the hand target set then


def viewer_messages(robot: str = "hrp5p_like") -> tuple[str, dict[str, tuple[str, np.ndarray]], Any]:
    """(URDF text, {child: (parent, 4x4 transform)} of /tf and /tf_static, the MarkerArray) of the
    closed loop's last state."""
    from hrp_qp_control.controller.config import ControllerConfig
    from hrp_qp_control.controller.controller import WholeBodyController
    from hrp_qp_control.controller.reference import Constant
    from hrp_qp_control.experiments.closed_loop import ClosedLoop
    from hrp_qp_control.robot.description import RobotDescription
    from hrp_qp_control.robot.urdf import UrdfTree
    from hrp_qp_control.ros import state_topics as st
    from hrp_qp_control.ros.mcap_log import _factory
    from hrp_qp_control.ros.view import markers as mk
    from hrp_qp_control.ros.view.robot_model import TfTree
    from sim_bridge.params import load_sim_params
    from sim_bridge.simulator import Simulator

    desc = RobotDescription.load(robot)
    ctrl = WholeBodyController(desc, ControllerConfig.load())
    loop = ClosedLoop(Simulator(desc, load_sim_params()), ctrl)

    last = {"t": 0.0}

    def hook(t, state, c):
        last["t"] = t
        if abs(t - TARGET_AT_S) < 0.5 * c.period and "left_hand" in c.tasks:
            now = c.current_value("left_hand")
            c.set_reference("left_hand", Constant(pos=now.pos + HAND_OFFSET, rot=now.rot))

    loop.run(RUN_S, hook)
    state, t = loop.robot_state(), last["t"] + ctrl.period
    cmd = ctrl.step(state, t)
    urdf = UrdfTree(desc, st.BASE_FRAME)
    tf = TfTree(
        urdf, desc.joint_names, _factory("geometry_msgs/msg/TransformStamped"), _factory("tf2_msgs/msg/TFMessage")
    )
    q = state.q
    tf_messages: list[Any] = [tf.fill(state.stamp, q[:3], q[3:7], q[7:]), tf.fill_static(0)]  # _factory's, untyped
    transforms = {}
    for msg in tf_messages:
        for t in msg.transforms:
            transforms[t.child_frame_id] = (t.header.frame_id, _matrix(t.transform))
    measured = {s: w[:3] for s, w in state.extras["sole_wrenches"].items()}
    targets = mk.target_tasks(ctrl)
    scene = mk.controller_scene(ctrl, cmd, t, measured, targets)
    frames = {s: desc.soles[s].center_site for s in ctrl.soles}
    array = mk.MarkerSet(tuple(_factory(t) for t in mk.MARKER_TYPES), frames, targets).fill(state.stamp, scene)
    return urdf.xml(), transforms, array


def _matrix(transform) -> np.ndarray:
    import pinocchio as pin

    r, p = transform.rotation, transform.translation
    T = np.eye(4)
    T[:3, :3] = pin.Quaternion(r.w, r.x, r.y, r.z).normalized().toRotationMatrix()
    T[:3, 3] = p.x, p.y, p.z
    return T


def _world(frame: str, transforms: dict) -> np.ndarray:
    T = np.eye(4)
    while frame != "world":
        frame, step = transforms[frame]
        T = step @ T
    return T


def _child(el: ET.Element, path: str) -> ET.Element:
    """The element at `path` under `el`, which the URDF writer always writes."""
    found = el.find(path)
    if found is None:
        raise ValueError(f"URDF <{el.tag}> without <{path}>")
    return found


def _origin(el) -> np.ndarray:
    import pinocchio as pin

    o = el.find("origin")
    T = np.eye(4)
    if o is not None:
        T[:3, :3] = pin.rpy.rpyToMatrix(np.array(o.get("rpy", "0 0 0").split(), float))
        T[:3, 3] = np.array(o.get("xyz", "0 0 0").split(), float)
    return T


def _shape_faces(shape) -> list[np.ndarray]:
    """Faces (k, 3) of a URDF shape in its own frame."""
    if shape.tag == "mesh":
        return []  # not drawn here (the packaged robots have none)
    if shape.tag == "box":
        h = 0.5 * np.array(shape.get("size").split(), float)
        c = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
        quads = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
        return [c[list(f)] for f in quads]
    a = np.linspace(0, 2 * np.pi, 17)
    r = float(shape.get("radius"))
    if shape.tag == "cylinder":
        z = 0.5 * float(shape.get("length"))
        ring = np.column_stack([r * np.cos(a), r * np.sin(a)])
        sides = [np.array([[*ring[i], -z], [*ring[i + 1], -z], [*ring[i + 1], z], [*ring[i], z]]) for i in range(16)]
        return sides + [np.column_stack([ring, np.full(17, s)]) for s in (-z, z)]
    lat = np.linspace(-np.pi / 2, np.pi / 2, 7)
    faces = []
    for i in range(6):
        for j in range(16):
            ll = [(lat[i], a[j]), (lat[i], a[j + 1]), (lat[i + 1], a[j + 1]), (lat[i + 1], a[j])]
            faces.append(
                np.array([[r * np.cos(u) * np.cos(v), r * np.cos(u) * np.sin(v), r * np.sin(u)] for u, v in ll])
            )
    return faces


def draw(urdf: str, transforms: dict, array, path) -> Path:
    """The robot's visuals and the markers, one 3D view, as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    fig = plt.figure(figsize=(6.4, 6.4))
    ax = fig.add_subplot(projection="3d", computed_zorder=False)
    faces, colors = [], []
    for link in ET.fromstring(urdf).findall("link"):
        if link.find("visual") is None:
            continue
        T = _world(link.attrib["name"], transforms)
        for v in link.findall("visual"):
            V = T @ _origin(v)
            rgba = [float(x) for x in _child(v, "material/color").attrib["rgba"].split()]
            for f in _shape_faces(_child(v, "geometry")[0]):
                faces.append(f @ V[:3, :3].T + V[:3, 3])
                colors.append((*rgba[:3], 0.55))
    ax.add_collection3d(Poly3DCollection(faces, facecolors=colors, edgecolors=(0, 0, 0, 0.08), linewidths=0.3))
    M = type(array.markers[0])
    labels = set()
    for m in sorted(array.markers, key=lambda m: m.ns != "com_target"):  # the target under the CoM
        if m.action != getattr(M, "ADD", 0):
            continue
        T = _world(m.header.frame_id, transforms)
        color = (m.color.r, m.color.g, m.color.b, m.color.a)
        name = m.ns.split("/")[0].replace("_", " ")
        label = None if name in labels else name
        labels.add(name)
        pts = np.array([(p.x, p.y, p.z) for p in m.points]).reshape(-1, 3) @ T[:3, :3].T + T[:3, 3]
        pos = T[:3, :3] @ np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z]) + T[:3, 3]
        if m.type == M.SPHERE:
            ax.scatter(*pos, s=90 * (m.scale.x / 0.06) ** 2, color=color, depthshade=False, label=label, zorder=5)
        elif m.type == M.LINE_STRIP:
            ax.add_collection3d(Line3DCollection([pts], colors=[color], linewidths=2.0, label=label, zorder=4))
        elif m.type == M.ARROW and len(pts) == 2:
            ax.quiver(*pts[0], *(pts[1] - pts[0]), color=color, linewidth=2.2, arrow_length_ratio=0.12, label=label)
        elif m.type == M.ARROW:  # a pose: along its x axis
            import pinocchio as pin

            o = m.pose.orientation
            x = pin.Quaternion(o.w, o.x, o.y, o.z).toRotationMatrix()[:, 0] * m.scale.x
            ax.quiver(*pos, *x, color=color, linewidth=2.5, arrow_length_ratio=0.3, label=label)
    base = _world("base_link", transforms)[:3, 3]
    half = 0.75
    ax.set_xlim(base[0] - half, base[0] + half)
    ax.set_ylim(base[1] - half, base[1] + half)
    ax.set_zlim(0.0, 2 * half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=18, azim=-35)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend(loc="upper left", fontsize=7, framealpha=0.8)
    ax.set_title("/robot_description + /tf + /controller/markers", fontsize=9)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default="docs/figures/viewer.png")
    parser.add_argument("--robot", default="hrp5p_like")
    args = parser.parse_args(argv)
    print(draw(*viewer_messages(args.robot), args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
