# Unitree H1 (config/robots/h1.yaml) starting with bent knees: the bent-knee start of the tests and
# of docs/robots.md's H1 table.
name: h1
model: ../../models/h1/h1.xml   # relative to this file's folder
floating_base_body: pelvis
initial_posture: {left_hip_pitch: -0.4, left_knee: 0.8, left_ankle: -0.4, right_hip_pitch: -0.4, right_knee: 0.8, right_ankle: -0.4}
soles:
  left: {geom: left_sole}
  right: {geom: right_sole}
frames:
  base: pelvis
  chest: torso_link
  left_hand: left_hand
  right_hand: right_hand
  left_foot: left
  right_foot: right
