# Whole-body QP controller (Cisneros et al., IROS 2018), ROS 2 params-file shape.
# Nested keys become dotted parameter names (integral.mode, tasks.com.weight, ...).
# Task and constraint defaults are the paper's Tables III and IV; PD gains are the bowing
# scenario's (kp 50, kv 15); scenarios override gains and references at run time.
controller:
  ros__parameters:
    robot: hrp5p_like              # a packaged robot (hrp5p_like, talos) or a robot file
    period: 0.005                  # s, controller tick T

    qp:
      regularization: 1.0e-6       # gamma of eq. (22), on the cost divided by its largest curvature
      eps_abs: 1.0e-6
      max_iter: 12                 # outer iterations; with max_iter_in they bound a tick's solve
      max_iter_in: 6               # inner (Newton) iterations per outer one
      eps_primal_inf: 1.0e-7       # infeasibility test, checked every outer iteration
      max_task_acceleration: 1.0e+4 # a task objective beyond it (m/s^2, rad/s^2) fails the tick unsolved

    integral:
      mode: passivity              # none | decoupled | passivity
      gain: mass                   # passivity K: mass (K = lambda M, Remark 2) | identity (K = lambda I)
      windup_fraction: 0.5         # |L s| on each joint bounded to this fraction of its torque limit
      reset_on_contact_change: true
      passivity:
        lambda: 200.0
        aware: true                # L s inside (32)-(34)
      decoupled:
        lambda: 30.0
        aware: false               # the DRC-style baseline: torque only, QP unaware

    contacts:
      soles: [left, right]         # soles in contact at start (names of the robot description)
      model: pyramid               # pyramid (the paper's: 4 generators x 4 vertices per sole) | wrench (a 6D wrench per sole)
      friction_coefficient: 0.3    # pyramid mu, below the simulated floor's 0.4
      release_duration: 0.2        # s, force bound ramp to zero when a sole is released
      kp: [0.0, 0.0, 0.0, 100.0, 100.0, 0.0]      # Table IV: [x y z roll pitch yaw]
      kv: [200.0, 200.0, 200.0, 200.0, 200.0, 200.0]

    constraints:
      torque_limit_fraction: 0.99  # QP torque bounds as a fraction of the limits (margin for tolerance)
      position_horizon: 0.05       # s, joint range bound: q + qdot h + a h^2 / 2
      velocity_horizon: 0.005      # s, joint speed bound: qdot + a h
      velocity_limit: 6.0          # rad/s, every joint
      position_margin: 0.0         # rad kept away from each range end

    tasks:
      posture:
        type: posture
        weight: 10.0
        kp: 50.0
        kv: 15.0
      com:
        type: com
        weight: 1000.0
        mask: [1.0, 1.0, 0.0]
        kp: 50.0
        kv: 15.0
      base:
        type: pose
        frame: base
        weight: 200.0
        mask: [0.0, 0.0, 5.0, 2.0, 2.0, 2.0]
        kp: 50.0
        kv: 15.0
      chest:
        type: pose
        frame: chest
        weight: 500.0
        mask: [0.0, 0.0, 0.0, 1.0, 1.0, 1.0]
        kp: 50.0
        kv: 15.0
      right_hand:
        type: pose
        frame: right_hand
        weight: 100.0
        kp: 50.0
        kv: 15.0
      left_hand:
        type: pose
        frame: left_hand
        weight: 100.0
        kp: 50.0
        kv: 15.0
      right_foot:
        type: pose
        frame: right_foot
        weight: 500.0
        sole: right                # active only while the right sole is released
        kp: 50.0
        kv: 15.0
      left_foot:
        type: pose
        frame: left_foot
        weight: 500.0
        sole: left
        kp: 50.0
        kv: 15.0
