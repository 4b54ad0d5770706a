"""Test helper: a small humanoid a user might bring, written from scratch (its own joint names, no
sole corner sites, no keyframe, no floor), and the shortest robot file for it: a model path, a base
body, sole geoms and task frames."""

from __future__ import annotations

from pathlib import Path

LEG = [
    ("hip_yaw", "0 0 1", "-0.6 0.6"),
    ("hip_roll", "1 0 0", "-0.5 0.5"),
    ("hip_pitch", "0 1 0", "-2.0 0.7"),
    ("knee", "0 1 0", "0 2.4"),
    ("ankle_pitch", "0 1 0", "-1.2 0.8"),
    ("ankle_roll", "1 0 0", "-0.5 0.5"),
]


SMALL = '<inertial pos="0 0 0" mass="0.3" diaginertia="0.0003 0.0003 0.0003"/>'


def _leg(side: str, y: float, without: tuple[str, ...]) -> str:
    j = [f'<joint name="{side}_{n}" axis="{a}" range="{r}"/>' if n not in without else "" for n, a, r in LEG]
    return f"""
    <body name="{side}_hip_yaw_link" pos="0 {y} -0.1">{SMALL}{j[0]}
     <body name="{side}_hip_roll_link">{SMALL}{j[1]}
      <body name="{side}_thigh">
        <inertial pos="0 0 -0.15" mass="3" diaginertia="0.03 0.03 0.004"/>
        {j[2]}
        <geom type="capsule" size="0.05" fromto="0 0 -0.02 0 0 -0.33"/>
        <body name="{side}_shin" pos="0 0 -0.35">
          <inertial pos="0 0 -0.15" mass="3" diaginertia="0.03 0.03 0.004"/>
          {j[3]}
          <geom type="capsule" size="0.045" fromto="0 0 -0.02 0 0 -0.33"/>
          <body name="{side}_ankle" pos="0 0 -0.35">{SMALL}{j[4]}
            <body name="{side}_foot">
              <inertial pos="0.02 0 -0.04" mass="1.2" diaginertia="0.002 0.005 0.006"/>
              {j[5]}
              <geom name="{side}_sole" type="box" size="0.11 0.06 0.01" pos="0.02 0 -0.06"/>
            </body>
          </body>
        </body>
      </body>
     </body>
    </body>"""


def _arm(side: str, y: float) -> str:
    return f"""
      <body name="{side}_shoulder" pos="0 {y} 0.25">{SMALL}
        <joint name="{side}_shoulder_pitch" axis="0 1 0" range="-3 1"/>
      <body name="{side}_upper_arm">
        <inertial pos="0 0 -0.12" mass="1.5" diaginertia="0.008 0.008 0.001"/>
        <joint name="{side}_shoulder_roll" axis="1 0 0" range="-1.5 1.5"/>
        <geom type="capsule" size="0.04" fromto="0 0 0 0 0 -0.25"/>
        <body name="{side}_forearm" pos="0 0 -0.27">
          <inertial pos="0 0 -0.1" mass="1" diaginertia="0.004 0.004 0.0006"/>
          <joint name="{side}_elbow" axis="0 1 0" range="-2.5 0"/>
          <geom type="capsule" size="0.035" fromto="0 0 0 0 0 -0.22"/>
          <site name="{side}_palm" pos="0 0 -0.24"/>
        </body>
      </body>
      </body>"""


def write_small_humanoid(folder: Path, without: tuple[str, ...] = ()) -> Path:
    """models/little.xml and robots/little.yaml under `folder` (the robot file names the model by a path
    relative to its own folder); the robot file's path. `without`: leg joints (of LEG) welded, e.g.
    ("hip_yaw",) for legs of five joints."""
    joints = (
        [f"{s}_{n}" for s in ("left", "right") for n, _, _ in LEG if n not in without]
        + ["waist_pitch", "waist_yaw"]
        + [f"{s}_{n}" for s in ("left", "right") for n in ("shoulder_pitch", "shoulder_roll", "elbow")]
    )
    limit = {"knee": 300, "hip_pitch": 250, "ankle_pitch": 200, "waist_pitch": 250}
    motors = "\n    ".join(
        f'<motor name="{j}" joint="{j}" ctrlrange="-{next((v for k, v in limit.items() if j.endswith(k)), 150)} '
        f'{next((v for k, v in limit.items() if j.endswith(k)), 150)}"/>'
        for j in joints
    )
    xml = f"""<mujoco model="little">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <joint type="hinge" armature="0.05" limited="true"/>
    <geom contype="1" conaffinity="0" density="0"/>
  </default>
  <worldbody>
    <body name="pelvis" pos="0 0 0.9">
      <freejoint name="floating"/>
      <inertial pos="0 0 0" mass="8" diaginertia="0.08 0.06 0.08"/>
      <geom type="box" size="0.08 0.12 0.06"/>
      <body name="waist" pos="0 0 0.08">{SMALL}
        <joint name="waist_pitch" axis="0 1 0" range="-0.5 1.0"/>
      <body name="torso">
        <inertial pos="0 0 0.18" mass="12" diaginertia="0.2 0.15 0.1"/>
        <joint name="waist_yaw" axis="0 0 1" range="-1 1"/>
        <geom type="box" size="0.09 0.14 0.16" pos="0 0 0.18"/>
        {_arm("left", 0.19)}{_arm("right", -0.19)}
      </body>
      </body>{_leg("left", 0.1, without)}{_leg("right", -0.1, without)}
    </body>
  </worldbody>
  <actuator>
    {motors}
  </actuator>
</mujoco>
"""
    (folder / "models").mkdir(parents=True, exist_ok=True)
    (folder / "robots").mkdir(parents=True, exist_ok=True)
    (folder / "models" / "little.xml").write_text(xml)
    robot = folder / "robots" / "little.yaml"
    robot.write_text("""model: ../models/little.xml
floating_base_body: pelvis
soles:
  left: {geom: left_sole}
  right: {geom: right_sole}
frames:
  base: pelvis
  chest: torso
  left_hand: left_palm
  right_hand: right_palm
  left_foot: left
  right_foot: right
""")
    return robot
