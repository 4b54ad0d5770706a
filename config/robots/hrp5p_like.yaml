# The robot as data: everything the cores need to know about the HRP-5P-like model.
# Joint names and order, limits and armature come from the MJCF itself (its <motor> list);
# this file names the bodies/sites the controller and the simulator use, plus actuator data
# the MJCF cannot express. Another humanoid needs only a new MJCF and a new file like this one.
name: hrp5p_like
model: ../../models/hrp5p_like.xml   # paths are relative to this file's folder
floating_base_body: Body
initial_posture: halfsit   # a keyframe of the MJCF, or a map joint -> angle (rad)

# Contact surfaces: a sole frame (site at the sole centre, z up) and its polygon vertices.
soles:
  left:
    body: Lleg_Link5
    geom: L_sole
    center_site: L_sole_center
    vertex_sites: [L_sole_fl, L_sole_fr, L_sole_bl, L_sole_br]
  right:
    body: Rleg_Link5
    geom: R_sole
    center_site: R_sole_center
    vertex_sites: [R_sole_fl, R_sole_fr, R_sole_bl, R_sole_br]

# Task frames by MJCF body or site name.
frames:
  base: Body
  chest: Chest_Link2
  left_hand: L_hand
  right_hand: R_hand
  left_foot: L_sole_center
  right_foot: R_sole_center

# Harmonic-drive ratios (not public for HRP-5P; plausible values, order 100-200). The motor-side
# friction of the paper's Table I is reflected to the joint through these.
gear_ratios:
  default: 160
  RCY: 120
  LCY: 120
  RAR: 120
  LAR: 120
  RKP: 200
  LKP: 200
  WY: 120
  HY: 100
  HP: 100
  RSC: 120
  LSC: 120
  RSY: 120
  LSY: 120
  RWRY: 100
  LWRY: 100
  RWRR: 100
  LWRR: 100
  RWRP: 100
  LWRP: 100
  RHDY: 100
  LHDY: 100

# Fall detector: base below this height or tilted more than this from upright.
fall:
  min_base_height: 0.45
  max_tilt_deg: 45.0
