# Task manager node (goal topics -> LSPB references and contact switches), ROS 2 params-file shape.
# Nested keys become dotted parameter names (limits.com.duration, support.com_margin, ...).
# Generated from TASK_MANAGER_PARAMS (hrp_qp_control/params/task_manager.py): edit there, then run
# python -m hrp_qp_control.params.files
task_manager:
  ros__parameters:
    robot: hrp5p_like                    # a packaged robot (hrp5p_like, talos, h1) or a robot file
    control_period: 0.005                # the control tick T: a state, a command, a reference sample [s, > 0]
    update_period: 0.02                  # sim time between task-manager updates (a multiple of control_period; references are sampled on the control_period grid) [s, > 0]
    reference_lead: 0.2                  # references and contact switches computed from the state at t take effect at t + lead [s, > 0]
    wait_for_controller: true            # read the state only once the controller subscribes to our references
    scenario: ''                         # a scenario of config/scenarios to start with (empty: hold half-sitting)
    gain_set: ''                         # the scenario's gain set (empty: the scenario's default)
    limits:
      com:
        duration: 2.0                    # default move duration, the CoM [s, > 0]
        max_velocity: 0.2                # max rate, the CoM [m/s, > 0]
        max_acceleration: 0.5            # max acceleration, the CoM [m/s^2, > 0]
      position:
        duration: 2.0                    # default move duration, hands, feet, ... [s, > 0]
        max_velocity: 0.5                # max rate, hands, feet, ... [m/s, > 0]
        max_acceleration: 1.0            # max acceleration, hands, feet, ... [m/s^2, > 0]
      orientation:
        duration: 2.0                    # default move duration, frame orientations [s, > 0]
        max_velocity: 1.0                # max rate, frame orientations [rad/s, > 0]
        max_acceleration: 2.0            # max acceleration, frame orientations [rad/s^2, > 0]
      posture:
        duration: 2.0                    # default move duration, per joint [s, > 0]
        max_velocity: 1.0                # max rate, per joint [rad/s, > 0]
        max_acceleration: 2.0            # max acceleration, per joint [rad/s^2, > 0]
    support:
      com_margin: 0.02                   # a CoM goal (or a lift) keeps the CoM this far inside the support polygon's edges [m]
      ground_height: 0.0                 # world z of the floor [m]
      lift_threshold: 0.005              # a foot goal higher than this above the ground lifts the sole [m, > 0]
      touchdown_tolerance: 0.003         # a landing sole this close to the ground is in contact again [m, > 0]
      release_timeout: 10.0              # a lift waits this long at most for the CoM to come over the other sole [s, > 0]
      release_delay: 0.2                 # from releasing a sole to starting its foot trajectory (the controller's force ramp) [s, >= 0]
    quaternion_tolerance: 0.001          # accepted | |q| - 1 | of goal orientations (then normalised) [> 0]
