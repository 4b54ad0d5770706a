"""The robot model as ROS tools read it: the URDF (robot/urdf.py) on /robot_description, and every
link's transform as robot_state_publisher publishes them from that URDF, with the floating base.

  /robot_description   std_msgs/String       the URDF; reliable, transient local (latched)
  /tf_static           tf2_msgs/TFMessage    the fixed joints (sites, joint-less bodies); latched
  /tf                  tf2_msgs/TFMessage    world -> base_link (the odometry's pose) and each movable
                                             joint's parent -> child link, one stamp: the state's

Message classes are handed in (the node's backend or the MCAP writer's), so the simulator and the
logs fill the same messages.
"""

from __future__ import annotations

import numpy as np

from hrp_qp_control.robot.urdf import Joint, UrdfTree

from ..conversions import set_time_ns
from ..middleware.profiles import LATCHED
from ..state_topics import BASE_FRAME, WORLD_FRAME

ROBOT_DESCRIPTION = "/robot_description"
TF_STATIC = "/tf_static"
ROBOT_DESCRIPTION_QOS = LATCHED
TF_STATIC_QOS = LATCHED  # tf2's static broadcaster: reliable, transient local, depth 1


def _set_transform(t, xyz, quat_wxyz) -> None:
    tr, r = t.transform.translation, t.transform.rotation
    tr.x, tr.y, tr.z = float(xyz[0]), float(xyz[1]), float(xyz[2])
    r.w, r.x, r.y, r.z = float(quat_wxyz[0]), float(quat_wxyz[1]), float(quat_wxyz[2]), float(quat_wxyz[3])


def _transform(Transform, parent: str, child: str):
    t = Transform()
    t.header.frame_id, t.child_frame_id = parent, child
    return t


class TfTree:
    """The /tf and /tf_static messages of one robot, built once and refilled each tick."""

    def __init__(self, tree: UrdfTree, joint_names, Transform, TFMessage):
        """`joint_names`: the order of the joint positions handed to `fill` (the joint states'); a
        movable joint of the URDF not among them stays at zero."""
        self.tree = tree
        index = {n: i for i, n in enumerate(joint_names)}
        movable = tree.movable
        self._take = np.array([index.get(j.name, -1) for j in movable], dtype=int)
        self._given = self._take >= 0
        self._positions = np.zeros(len(movable))
        self.msg = TFMessage()
        self._base = _transform(Transform, WORLD_FRAME, BASE_FRAME)
        self._joints = [_transform(Transform, j.parent, j.child) for j in movable]
        # refilled per tick: one stamp object shared by all; a revolute joint's translation is fixed
        self._stamp = self._base.header.stamp
        for t, j in zip(self._joints, movable):
            t.header.stamp = self._stamp
            _set_transform(t, j.xyz, j.quat)
        self._sliding = [(t, i) for i, (t, j) in enumerate(zip(self._joints, movable)) if j.kind == "prismatic"]
        self._rotations = [t.transform.rotation for t in self._joints]
        self.msg.transforms = [self._base, *self._joints]
        self.static = TFMessage()
        self.static.transforms = [self._fixed(Transform, j) for j in tree.fixed]

    @staticmethod
    def _fixed(Transform, j: Joint):
        t = _transform(Transform, j.parent, j.child)
        _set_transform(t, j.xyz, j.quat)
        return t

    def fill(self, stamp_ns: int, base_pos, base_quat_xyzw, joint_positions) -> object:
        """/tf at one state: the base's pose in the world and every movable joint's transform."""
        given = self._given
        self._positions[given] = np.asarray(joint_positions, dtype=float)[self._take[given]]
        xyz, quat = self.tree.transforms(self._positions)
        set_time_ns(self._stamp, stamp_ns)
        b = base_quat_xyzw
        _set_transform(self._base, base_pos, (b[3], b[0], b[1], b[2]))
        for r, (w, x, y, z) in zip(self._rotations, quat.tolist()):
            r.w, r.x, r.y, r.z = w, x, y, z
        for t, i in self._sliding:
            tr = t.transform.translation
            tr.x, tr.y, tr.z = xyz[i].tolist()
        return self.msg

    def fill_static(self, stamp_ns: int) -> object:
        """/tf_static: the fixed joints, stamped `stamp_ns`."""
        for t in self.static.transforms:
            set_time_ns(t.header.stamp, stamp_ns)
        return self.static


def description_msg(String, urdf: str):
    """The /robot_description message."""
    msg = String()
    msg.data = urdf
    return msg
