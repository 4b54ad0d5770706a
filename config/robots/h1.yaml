# Unitree H1, legs of five joints (no ankle roll); mesh-free model derived from MuJoCo Menagerie's
# unitree_h1: see models/h1/README.md. The shortest robot file: the model, its floating base, its
# sole boxes, the task frames by role. The start is the MJCF's own: every joint at 0 (straight legs).
name: h1
model: ../../models/h1/h1.xml   # relative to this file's folder
floating_base_body: pelvis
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
