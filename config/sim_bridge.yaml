# Simulator parameters (ROS 2 params-file shape; the sim_bridge node passes ros__parameters on).
# Every actuator disturbance of the paper's section IV-A has an off switch (all off = ideal actuator).
# Generated from SIM_BRIDGE_PARAMS (sim_bridge/param_defs.py): edit there, then run
# python -m hrp_qp_control.params.files
sim_bridge:
  ros__parameters:
    robot: hrp5p_like                    # a packaged robot (hrp5p_like, talos, h1) or a robot file
    physics_dt: 0.001                    # physics time step [s, > 0]
    integrator: discrete                 # MuJoCo integrator (see docs/simulator.md) [discrete | implicitfast | implicit]
    actuator:
      torque_scale: 0.9                  # unknown torque scale between command and motor (paper IV-A) [> 0]
      enable_torque_scale: true          # apply the torque scale
      enable_saturation: true            # clip the command at the MJCF's torque limits
      friction:                          # motor side, Table I; reflected through each joint's gear ratio
        breakaway_torque: 0.05           # Stribeck breakaway friction torque [N m, >= 0]
        breakaway_velocity: 0.2          # Stribeck breakaway velocity [rad/s, > 0]
        coulomb_torque: 0.04             # Coulomb friction torque [N m, >= 0]
        viscous_coefficient: 0.0005      # viscous friction coefficient [N m / (rad/s), >= 0]
        enable_stribeck: true            # apply the Stribeck term
        enable_coulomb: true             # apply the Coulomb term
        enable_viscous: true             # apply the viscous term
    contact:                             # Table II, per sole vertex; see sim_bridge/params.py contact_solref
      model: mujoco_soft                 # mujoco_soft: MuJoCo's soft contact (contact_solref); table2: Table II's per-vertex penalty contact (sim_bridge/penalty_contact.py) [mujoco_soft | table2]
      stiffness: 1.0e+7                  # Table II stiffness per sole vertex [N/m, > 0]
      damping: 1000.0                    # Table II damping per sole vertex (raised to min_damping_ratio: Table II's rings) [N s/m, >= 0]
      friction: 0.4                      # Table II static friction coefficient (mujoco_soft has this one only) [> 0]
      kinetic_friction: 0.3              # Table II kinetic friction coefficient (table2 only) [> 0]
      stick_slip_velocity: 0.001         # Table II stick-slip velocity threshold (table2 only) [m/s, > 0]
      vertex_mass: 0.0                   # mass per sole vertex; 0 = robot mass / number of sole vertices [kg, >= 0]
      impedance: 0.01                    # MuJoCo solimp dmin = dmax; small = penalty contact (0.99: hard, the soles chatter) [> 0, < 1]
      min_timeconst_steps: 1.0           # stiffness cap: time constant >= this many physics steps [> 0]
      min_damping_ratio: 1.0             # damping at least this ratio of critical (1 = critical) [>= 0]
      condim: 3                          # MuJoCo contact dimensionality [1 | 3 | 4 | 6]
    imu:                                 # at the base link: orientation, angular velocity, specific force (sim_bridge/sensors.py)
      gyro_noise_density: 0.00017        # gyro white noise (0.01 deg/s/sqrt(Hz), a robot-grade MEMS IMU); per sample / sqrt(dt) [rad/s/sqrt(Hz), >= 0]
      gyro_bias_random_walk: 2.0e-5      # gyro bias random walk; per sample * sqrt(dt) [rad/s^2/sqrt(Hz), >= 0]
      gyro_bias_initial: 0.001           # gyro turn-on bias, std per axis [rad/s, >= 0]
      accel_noise_density: 0.001         # accelerometer white noise (100 ug/sqrt(Hz)) [m/s^2/sqrt(Hz), >= 0]
      accel_bias_random_walk: 0.0001     # accelerometer bias random walk [m/s^3/sqrt(Hz), >= 0]
      accel_bias_initial: 0.01           # accelerometer turn-on bias, std per axis (1 mg) [m/s^2, >= 0]
      orientation_noise: 0.0035          # white noise of the IMU's orientation output (its own filter's; 0.2 deg), per axis [rad, >= 0]
      seed: 0                            # seed of the IMU's noise and biases [>= 0]
    encoders:                            # the joint positions /joint_states carries (velocities exact)
      noise: 0.0                         # joint position white noise on /joint_states (0: none) [rad, >= 0]
      resolution: 0.0                    # joint position quantisation step on /joint_states (0: none; a 17-bit joint encoder: 4.8e-5) [rad, >= 0]
      seed: 0                            # seed of the encoder noise [>= 0]
