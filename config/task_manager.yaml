# Task manager node (goal topics -> LSPB references and contact switches), ROS 2 params-file shape.
# Nested keys become dotted parameter names (limits.com.duration, support.com_margin, ...).
task_manager:
  ros__parameters:
    robot: hrp5p_like              # a packaged robot (hrp5p_like, talos) or a robot file
    reference_period: 0.005        # s, the controller's tick: references are sampled on this grid
    update_period: 0.02            # s of sim time between task-manager updates (a multiple of reference_period)
    reference_lead: 0.2            # s: references/contact switches computed from the state at t take effect at t + lead
    wait_for_controller: true      # read the state only once the controller subscribes to our references
    scenario: ""                   # a scenario of config/scenarios to start with ("" = hold half-sitting)
    gain_set: ""                   # its gain set ("" = the scenario's default)
    limits:                        # per task kind: default move duration (s), max rate, max acceleration
      com: {duration: 2.0, max_velocity: 0.2, max_acceleration: 0.5}            # m, m/s, m/s^2
      position: {duration: 2.0, max_velocity: 0.5, max_acceleration: 1.0}       # hands, feet, ...
      orientation: {duration: 2.0, max_velocity: 1.0, max_acceleration: 2.0}    # rad/s, rad/s^2
      posture: {duration: 2.0, max_velocity: 1.0, max_acceleration: 2.0}        # per joint
    support:
      com_margin: 0.02             # m a CoM goal (or a lift) keeps inside the support polygon's edges
      ground_height: 0.0           # m, world z of the floor
      lift_threshold: 0.005        # m: a foot goal higher than this above the ground lifts the sole
      touchdown_tolerance: 0.003   # m: a landing sole this close to the ground is in contact again
      release_timeout: 10.0        # s a lift may wait for the CoM to come over the other sole
      release_delay: 0.2           # s from releasing a sole to starting its foot trajectory
    quaternion_tolerance: 1.0e-3   # accepted | |q| - 1 | of goal orientations (then normalised)
