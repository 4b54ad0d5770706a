# "Bowing" (Cisneros et al. 2018, section IV-B): (1) half-sitting, (2) incline the chest by 60 deg
# with a step command, (3) return.
#
# The paper starts from all joints at 0 deg and phase (1) goes to half-sitting. Our simulation
# starts in the robot's initial posture (half-sitting), so phase (1) holds it while the contacts settle;
# the low-weight posture task keeps that half-sitting posture for the whole motion (as in the paper).
# The chest pitch is a step (a constant set point, not an LSPB): the chest's PD gains alone shape
# the motion. Phase start times below are nominal: a phase starts when the previous one has run
# its duration (no contact switch happens in this scenario).
name: bowing
description: "chest pitched 60 deg by a step command and back (paper section IV-B)"

# PD gains of every task (kp, kv), except where a gain set overrides them.
gains:
  default: {kp: 50, kv: 15}
# The paper's two chest gain sets: `hrpqp simulate bowing --gains a|b`.
gain_sets:
  a:
    chest: {kp: 50, kv: 15}
  b:
    chest: {kp: 100, kv: 20}
default_gain_set: a

phases:
  - name: half_sitting            # t = 0 s
    duration: 1.0
    targets:
      posture: {keyframe: initial}   # the robot's initial posture
  - name: bow                     # t = 1 s: step to 60 deg pitch (forward), held 5 s
    duration: 5.0
    targets:
      chest: {rpy_deg: [0, 60, 0], interpolation: step}
  - name: return                  # t = 6 s: step back to the initial chest orientation
    duration: 4.0
    targets:
      chest: {offset: [0, 0, 0], interpolation: step}
