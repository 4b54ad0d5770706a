# PAL Robotics TALOS (mesh-free model derived from MuJoCo Menagerie's pal_talos: see
# models/talos/README.md). The file a new robot needs: the model, its floating base, its soles (box
# geoms: the polygon is their bottom face), the task frames by role, an initial posture.
name: talos
model: ../../models/talos/talos.xml   # relative to this file's folder
floating_base_body: base_link

# TALOS's half-sitting (example-robot-data talos.srdf, group_state half_sitting); joints not
# listed are at 0. The base is placed so that the soles touch the floor.
initial_posture:
  torso_2_joint: 0.006761
  arm_left_1_joint: 0.25847
  arm_left_2_joint: 0.173046
  arm_left_3_joint: -0.0002
  arm_left_4_joint: -0.525366
  arm_left_7_joint: 0.1
  arm_right_1_joint: -0.25847
  arm_right_2_joint: -0.173046
  arm_right_3_joint: 0.0002
  arm_right_4_joint: -0.525366
  arm_right_7_joint: 0.1
  leg_left_3_joint: -0.411354
  leg_left_4_joint: 0.859395
  leg_left_5_joint: -0.448041
  leg_left_6_joint: -0.001708
  leg_right_3_joint: -0.411354
  leg_right_4_joint: 0.859395
  leg_right_5_joint: -0.448041
  leg_right_6_joint: -0.001708

soles:
  left: {geom: left_sole}
  right: {geom: right_sole}

# Task frames by role: a body, a site, or a sole's name (its centre).
frames:
  base: base_link
  chest: torso_2_link
  left_hand: left_hand
  right_hand: right_hand
  left_foot: left
  right_foot: right

# example-robot-data's talos.srdf (rotor_params): gear ratio 100 on every joint.
gear_ratios:
  default: 100

fall:
  min_base_height: 0.45
  max_tilt_deg: 45.0
