# "Lifting feet" (Cisneros et al. 2018, section IV-C): (1) half-sitting, (2) hands up, (3) CoM over
# the right foot, (4) lift the left ankle, (5) left foot down, (6) CoM over the left foot, (7) lift
# the right ankle, (8) right foot down, (9) return. All tasks kp = 100, kv = 20; every target is
# reached by an LSPB desired trajectory of `move_duration` seconds, then held for the rest of the
# phase.
#
# The paper's final values (its Table V) are not in our copy; these are our choices:
# - hands up: both hand frames 0.20 m straight up from their initial position, orientation kept;
# - CoM over a foot: CoM xy over the centre of that sole's polygon (initial CoM height kept; the
#   CoM task only tracks xy, as in the paper's Table III mask);
# - foot lift: the sole 0.07 m straight up, orientation kept; down: back to its initial pose;
# - phases of 2.5-3.5 s (moves of 2-3 s), 23 s in all.
# The paper starts from all joints at 0 deg and phase (1) goes to half-sitting; our simulation
# starts in the robot's initial posture (half-sitting), so phase (1) holds it while the contacts settle.
#
# Contact switches: a lift phase releases the sole (`contacts: {sole: release}`, and its foot goal
# is above the ground) only once the measured CoM is over the other sole; the foot-down trajectory
# ends on the ground and re-establishes the contact at touch-down. A phase starts when the previous
# one has run its duration and no switch is pending, so the start times below are nominal.
name: lifting_feet
description: "weight shifts and single-foot lifts with LSPB trajectories (paper section IV-C)"

gains:
  default: {kp: 100, kv: 20}

phases:
  - name: half_sitting            # t = 0 s
    duration: 1.0
    targets:
      posture: {keyframe: initial}   # the robot's initial posture
  - name: hands_up                # t = 1 s
    duration: 2.5
    move_duration: 2.0
    targets:
      left_hand: {offset: [0, 0, 0.20]}
      right_hand: {offset: [0, 0, 0.20]}
  - name: com_over_right          # t = 3.5 s
    duration: 3.0
    move_duration: 2.5
    targets:
      com: {over_sole: right}
  - name: lift_left               # t = 6.5 s
    duration: 2.5
    move_duration: 2.0
    contacts: {left: release}
    targets:
      left_foot: {offset: [0, 0, 0.07]}
  - name: left_down               # t = 9 s
    duration: 2.5
    move_duration: 2.0
    targets:
      left_foot: {offset: [0, 0, 0]}
  - name: com_over_left           # t = 11.5 s
    duration: 3.5
    move_duration: 3.0
    targets:
      com: {over_sole: left}
  - name: lift_right              # t = 15 s
    duration: 2.5
    move_duration: 2.0
    contacts: {right: release}
    targets:
      right_foot: {offset: [0, 0, 0.07]}
  - name: right_down              # t = 17.5 s
    duration: 2.5
    move_duration: 2.0
    targets:
      right_foot: {offset: [0, 0, 0]}
  - name: return                  # t = 20 s, ends at 23 s
    duration: 3.0
    move_duration: 2.5
    targets:
      com: {offset: [0, 0, 0]}
      left_hand: {offset: [0, 0, 0]}
      right_hand: {offset: [0, 0, 0]}
      posture: {keyframe: initial}   # the robot's initial posture
