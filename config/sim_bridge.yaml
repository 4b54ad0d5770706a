# Simulator parameters (ROS 2 params-file shape; the sim_bridge node passes ros__parameters on).
# Every actuator disturbance of the paper's section IV-A has an off switch (all off = ideal actuator).
sim_bridge:
  ros__parameters:
    robot: hrp5p_like              # a packaged robot (hrp5p_like, talos) or a robot file
    physics_dt: 0.001               # s
    integrator: discrete            # MuJoCo integrator (discrete | implicitfast | implicit); see README
    actuator:
      torque_scale: 0.9             # unknown torque scale between command and motor (paper IV-A)
      enable_torque_scale: true
      enable_saturation: true       # clip the command at the MJCF's torque limits
      friction:                     # motor side, Table I; reflected through each joint's gear ratio
        breakaway_torque: 0.05      # N m
        breakaway_velocity: 0.2     # rad/s
        coulomb_torque: 0.04        # N m
        viscous_coefficient: 0.0005 # N m / (rad/s)
        enable_stribeck: true
        enable_coulomb: true
        enable_viscous: true
    contact:                        # Table II, per sole vertex; see sim_bridge/params.py contact_solref
      stiffness: 1.0e+7             # N/m
      damping: 1.0e+3               # N s/m (raised to min_damping_ratio: Table II's rings)
      friction: 0.4
      vertex_mass: 0.0              # kg per sole vertex; 0 = robot mass / number of sole vertices
      impedance: 0.01               # MuJoCo solimp dmin = dmax; small = penalty contact (0.99: hard, the soles chatter)
      min_timeconst_steps: 1.0      # stiffness cap: time constant >= this many physics steps
      min_damping_ratio: 1.0        # 1 = critical
      condim: 3
