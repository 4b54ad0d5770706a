# Whole-body QP controller (Cisneros et al., IROS 2018), ROS 2 params-file shape.
# Nested keys become dotted parameter names (integral.mode, tasks.com.weight, ...).
# Task and constraint defaults are the paper's Tables III and IV; PD gains are the bowing
# scenario's (kp 50, kv 15); scenarios override gains and references at run time.
# Generated from CONTROLLER_PARAMS (hrp_qp_control/params/controller.py): edit there, then run
# python -m hrp_qp_control.params.files
controller:
  ros__parameters:
    robot: hrp5p_like                    # a packaged robot (hrp5p_like, talos, h1) or a robot file
    control_period: 0.005                # the control tick T: a state, a command, a reference sample [s, > 0]
    failure_hold_ticks: 5                # QP failures in a row answered with the previous feasible solution shifted to the tick, then the safe command [>= 0]
    state_source: ground_truth           # the floating base the controller reads: ground_truth (the simulator's, /floating_base/odom) | estimated (IMU and leg kinematics, estimation/kinematic_inertial.py; docs/estimation.md) [ground_truth | estimated]
    estimator:
      velocity_gain: 10.0                # alpha: the base velocity's correction towards the legs' (eq. E2) [1/s, > 0]
      tilt_gain: 25.0                    # beta: the tilt's correction from the velocity error (eq. E3); alpha = 2 sqrt(beta): critically damped [1/s^2, > 0]
      attitude_gain: 10.0                # the orientation's up axis pulled to the estimated tilt (eq. E5) [1/s, > 0]
      yaw_gain: 1.0                      # the heading pulled to the soles' in contact (eq. E5) [1/s, >= 0]
      gyro_bias_gain: 0.1                # the gyro bias's integral correction (eq. E6) [1/s, >= 0]
      position_gain: 20.0                # the base position's correction towards the legs' (eq. E7) [1/s, > 0]
    qp:
      regularization: 1.0e-6             # gamma of eq. (22), on the cost divided by its largest curvature: on the accelerations and the contact forces' internal part (docs/architecture.md) [> 0]
      solver: daqp                       # the QP backend (docs/solvers.md: each measured on our recorded QPs); quadprog and piqp are the solvers extra [proxsuite | proxsuite_primal | daqp | quadprog | piqp]
      eliminate_equalities: false        # solve the reduced QP: the equality rows (32), (34) eliminated (controller/qp/reduced.py)
      eps_abs: 1.0e-6                    # the solver's absolute tolerance [> 0]
      eps_rel: 0.0                       # the solver's relative tolerance [>= 0]
      max_iter: 12                       # proxsuite: outer iterations; with max_iter_in they bound a tick's solve [> 0]
      max_iter_in: 6                     # proxsuite: inner (Newton) iterations per outer one [> 0]
      active_set_max_iter: 100           # daqp: iterations (one working-set change each) that bound a tick's solve; the recorded legitimate QPs took at most 17 from a cold start (docs/solvers.md) [> 0]
      eps_primal_inf: 1.0e-7             # proxsuite: infeasibility test, checked at every Newton step (1e-4, the solver's, and 1e-6 called feasible wrench-model QPs infeasible) [> 0]
      max_task_acceleration: 10000.0     # a task objective beyond it fails the tick unsolved [m/s^2, rad/s^2, > 0]
    integral:
      mode: passivity                    # the integral term L s of (30) [none | decoupled | passivity]
      gain: mass                         # passivity K: mass (K = lambda M, Remark 2) | identity (K = lambda I) [mass | identity]
      anti_windup: vector                # none (the paper's: L s unbounded) | vector (s scaled as a whole until the worst joint's |(L s)_j| is windup_fraction of its limit) | per_joint (each joint's (L s)_j clamped on its own) [none | vector | per_joint]
      windup_fraction: 0.5               # the anti-windup's bound on |(L s)_j|, as a fraction of joint j's torque limit [> 0]
      reset_on_contact_change: true      # alpha_r <- alpha when a sole makes or breaks contact
      passivity:                         # L = C + K (section II-B)
        lambda: 200.0                    # lambda of the passivity term [1/s, > 0]
        aware: true                      # L s inside (32)-(34)
      decoupled:                         # L = lambda diag(M) on the joints (the DRC-style baseline)
        lambda: 30.0                     # lambda of the decoupled term [1/s, > 0]
        aware: false                     # L s inside (32)-(34) (the baseline: torque only)
    contacts:                            # the soles, their contact model; kp, kv: Table IV (eq. 34)
      soles: [left, right]               # soles in contact at start (names of the robot description's soles) [a list of names]
      model: pyramid                     # pyramid (the paper's: 4 generators x 4 vertices per sole) | wrench (a 6D wrench per sole) [pyramid | wrench]
      friction_coefficient: 0.3          # pyramid mu, below the simulated floor's 0.4 [> 0]
      release_duration: 0.2              # force bound ramp to zero when a sole is released [s, > 0]
      kp: [0.0, 0.0, 0.0, 100.0, 100.0, 0.0] # surface-frame stiffness [x y z roll pitch yaw] [6 numbers >= 0]
      kv: [200.0, 200.0, 200.0, 200.0, 200.0, 200.0] # surface-frame damping [x y z roll pitch yaw] [6 numbers >= 0]
    constraints:
      torque_limit_fraction: 0.99        # QP torque bounds as a fraction of the limits (margin for tolerance) [> 0, <= 1]
      position_horizon: 0.05             # joint range bound: q + qdot h + a h^2 / 2 [s, > 0]
      velocity_horizon: 0.005            # joint speed bound: qdot + a h [s, > 0]
      velocity_limit: 6.0                # every joint [rad/s, > 0]
      position_margin: 0.0               # kept away from each range end [rad]
    tasks:                               # Table III; each entry: type, weight, kp, kv, frame, mask, active, sole (--help)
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
        sole: right                      # active only while the right sole is released
        kp: 50.0
        kv: 15.0
      left_foot:
        type: pose
        frame: left_foot
        weight: 500.0
        sole: left
        kp: 50.0
        kv: 15.0
