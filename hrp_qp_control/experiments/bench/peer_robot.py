"""The robot, as the peers' scenario names it (bench/peers/scenario.py RobotSpec), from a robot
description; a robot the peers cannot run on is refused in one line."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import mujoco

from hrp_qp_control.robot.description import ConfigError, RobotDescription


def peer_robot_spec(desc: RobotDescription) -> dict:
    """RobotSpec's fields: the peers need a chest body, hand sites and soles named left and right."""
    m = mujoco.MjModel.from_xml_path(str(desc.model_path))

    def kind(name):
        if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name) >= 0:
            return "site"
        return "body" if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name) >= 0 else None

    def refuse(why):
        raise ConfigError(f"bench peers: {desc.summary()}: {why}")

    if set(desc.soles) != {"left", "right"}:
        refuse(f"the peers need soles named left and right (it has {', '.join(desc.soles)})")
    for role, want in (("chest", "body"), ("left_hand", "site"), ("right_hand", "site")):
        target = desc.frames.get(role)
        if target is None or kind(target) != want:
            refuse(f"the peers need frames.{role} to be an MJCF {want} (it is {target!r})")
    floors = [g for g in range(m.ngeom) if m.geom_bodyid[g] == 0 and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE]
    return {
        "keyframe": desc.initial_keyframe,
        "base_body": desc.floating_base_body,
        "chest_body": desc.frames["chest"],
        "hand_sites": {side: desc.frames[f"{side}_hand"] for side in ("left", "right")},
        "sole_center_sites": {s: desc.soles[s].center_site for s in ("left", "right")},
        "sole_vertex_sites": {s: list(desc.soles[s].vertex_sites) for s in ("left", "right")},
        "sole_geoms": {s: desc.soles[s].geom for s in ("left", "right")},
        "floor_geom": mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, floors[0]),
        "fall_min_base_height": desc.min_base_height,
        "fall_max_tilt_deg": desc.max_tilt_deg,
    }


def write_peer_robot_spec(desc: RobotDescription, folder: str | None = None) -> Path:
    """The spec as a JSON file (`--robot-spec` of the peer scripts)."""
    spec = json.dumps(peer_robot_spec(desc))
    with tempfile.NamedTemporaryFile(
        "w", suffix=".json", prefix=f"peer_robot_{desc.name}_", dir=folder, delete=False
    ) as f:
        f.write(spec)
    return Path(f.name)
