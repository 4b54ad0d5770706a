"""The simulator's parameters, each defined once (SIM_BRIDGE_PARAMS; those it shares with the other
nodes in params/common.py): the node's `--help`, the checks of sim_params_from_dict, the defaults of
SimParams, ActuatorParams, FrictionParams and ContactParams, and config/sim_bridge.yaml come from
here. No heavy imports."""

from __future__ import annotations

from hrp_qp_control.params.common import PRIORITY_HELP, multiple_of, shared
from hrp_qp_control.params.schema import Check, Param, Schema

CONTACT_MODELS = ("mujoco_soft", "table2")  # MuJoCo's soft contact; Table II's per-vertex penalty contact

SIM_BRIDGE_PARAMS = Schema(
    node="sim_bridge",
    header="Simulator parameters (ROS 2 params-file shape; the sim_bridge node passes ros__parameters on).\n"
    "Every actuator disturbance of the paper's section IV-A has an off switch (all off = ideal actuator).\n"
    "Generated from SIM_BRIDGE_PARAMS (sim_bridge/param_defs.py): edit there, then run\n"
    "python -m hrp_qp_control.params.files",
    notes={
        "actuator.friction": "motor side, Table I; reflected through each joint's gear ratio",
        "contact": "Table II, per sole vertex; see sim_bridge/params.py contact_solref",
        "imu": "at the base link: orientation, angular velocity, specific force (sim_bridge/sensors.py)",
        "encoders": "the joint positions /joint_states carries (velocities exact)",
    },
    renamed={"stale_full_torque_error": "safe_full_torque_error", "stale_damping_time": "safe_damping_time"},  # 0.2.0
    checks=(
        Check(
            "contact.kinetic_friction",
            lambda v: 0 < v["contact.kinetic_friction"] <= v["contact.friction"],
            lambda v: (
                f"must be in (0, contact.friction] = (0, {v['contact.friction']:g}], "
                f"got {v['contact.kinetic_friction']:g}"
            ),
        ),
        multiple_of("control_period", "physics_dt"),
    ),
    params=(
        *shared("robot"),
        Param("physics_dt", 0.001, "physics time step", "s", positive=True),
        Param(
            "integrator",
            "discrete",
            "MuJoCo integrator (see docs/simulator.md)",
            choices=("discrete", "implicitfast", "implicit"),
        ),
        Param(
            "actuator.torque_scale", 0.9, "unknown torque scale between command and motor (paper IV-A)", positive=True
        ),
        Param("actuator.enable_torque_scale", True, "apply the torque scale"),
        Param("actuator.enable_saturation", True, "clip the command at the MJCF's torque limits"),
        Param("actuator.friction.breakaway_torque", 0.05, "Stribeck breakaway friction torque", "N m", low=0.0),
        Param("actuator.friction.breakaway_velocity", 0.2, "Stribeck breakaway velocity", "rad/s", positive=True),
        Param("actuator.friction.coulomb_torque", 0.04, "Coulomb friction torque", "N m", low=0.0),
        Param(
            "actuator.friction.viscous_coefficient", 0.0005, "viscous friction coefficient", "N m / (rad/s)", low=0.0
        ),
        Param("actuator.friction.enable_stribeck", True, "apply the Stribeck term"),
        Param("actuator.friction.enable_coulomb", True, "apply the Coulomb term"),
        Param("actuator.friction.enable_viscous", True, "apply the viscous term"),
        Param(
            "contact.model",
            "mujoco_soft",
            "mujoco_soft: MuJoCo's soft contact (contact_solref); table2: Table II's "
            "per-vertex penalty contact (sim_bridge/penalty_contact.py)",
            choices=CONTACT_MODELS,
        ),
        Param("contact.stiffness", 1.0e7, "Table II stiffness per sole vertex", "N/m", positive=True),
        Param(
            "contact.damping",
            1.0e3,
            "Table II damping per sole vertex (raised to min_damping_ratio: Table II's rings)",
            "N s/m",
            low=0.0,
        ),
        Param(
            "contact.friction",
            0.4,
            "Table II static friction coefficient (mujoco_soft has this one only)",
            positive=True,
        ),
        Param("contact.kinetic_friction", 0.3, "Table II kinetic friction coefficient (table2 only)", positive=True),
        Param(
            "contact.stick_slip_velocity",
            0.001,
            "Table II stick-slip velocity threshold (table2 only)",
            "m/s",
            positive=True,
        ),
        Param(
            "contact.vertex_mass", 0.0, "mass per sole vertex; 0 = robot mass / number of sole vertices", "kg", low=0.0
        ),
        Param(
            "contact.impedance",
            0.01,
            "MuJoCo solimp dmin = dmax; small = penalty contact (0.99: hard, the soles chatter)",
            positive=True,
            below=1.0,
        ),
        Param(
            "contact.min_timeconst_steps", 1.0, "stiffness cap: time constant >= this many physics steps", positive=True
        ),
        Param("contact.min_damping_ratio", 1.0, "damping at least this ratio of critical (1 = critical)", low=0.0),
        Param("contact.condim", 3, "MuJoCo contact dimensionality", choices=(1, 3, 4, 6)),
        # the robot's sensors (sim_bridge/sensors.py): an IMU at the base link, the joint encoders
        Param(
            "imu.gyro_noise_density",
            1.7e-4,
            "gyro white noise (0.01 deg/s/sqrt(Hz), a robot-grade MEMS IMU); per sample / sqrt(dt)",
            "rad/s/sqrt(Hz)",
            low=0.0,
        ),
        Param(
            "imu.gyro_bias_random_walk",
            2.0e-5,
            "gyro bias random walk; per sample * sqrt(dt)",
            "rad/s^2/sqrt(Hz)",
            low=0.0,
        ),
        Param("imu.gyro_bias_initial", 1.0e-3, "gyro turn-on bias, std per axis", "rad/s", low=0.0),
        Param(
            "imu.accel_noise_density",
            1.0e-3,
            "accelerometer white noise (100 ug/sqrt(Hz))",
            "m/s^2/sqrt(Hz)",
            low=0.0,
        ),
        Param("imu.accel_bias_random_walk", 1.0e-4, "accelerometer bias random walk", "m/s^3/sqrt(Hz)", low=0.0),
        Param("imu.accel_bias_initial", 0.01, "accelerometer turn-on bias, std per axis (1 mg)", "m/s^2", low=0.0),
        Param(
            "imu.orientation_noise",
            0.0035,
            "white noise of the IMU's orientation output (its own filter's; 0.2 deg), per axis",
            "rad",
            low=0.0,
        ),
        Param("imu.seed", 0, "seed of the IMU's noise and biases", low=0),
        Param("encoders.noise", 0.0, "joint position white noise on /joint_states (0: none)", "rad", low=0.0),
        Param(
            "encoders.resolution",
            0.0,
            "joint position quantisation step on /joint_states (0: none; a 17-bit joint encoder: 4.8e-5)",
            "rad",
            low=0.0,
        ),
        Param("encoders.seed", 0, "seed of the encoder noise", low=0),
        # the node's own (command line only)
        *shared("mode"),
        *shared("control_period", in_file=False),
        Param(
            "command_timeout",
            1.0,
            "lockstep: wall s to wait for a tick's command before logging a timeout "
            "(the tick is held and its state published again); realtime: for the command answering "
            "the first state before the clock starts anyway",
            "s",
            positive=True,
            in_file=False,
        ),
        Param(
            "wait_for_subscribers", 1, "/joint_states readers to wait for before the first tick", low=0, in_file=False
        ),
        Param("rate_factor", 1.0, "realtime: sim seconds per wall second", positive=True, in_file=False),
        *shared("stale_periods", "safe_full_torque_error", "safe_damping_time"),  # its stale-command hold
        Param(
            "effort_limit_factor",
            2.0,
            "reject commands with an effort beyond this times the joint's torque limit",
            positive=True,
            in_file=False,
        ),
        Param("thread_priority", 40, PRIORITY_HELP + " (below the controller's; not with the viewer)", in_file=False),
        Param("max_sim_time", 0.0, "stop (exit 0) at this sim time; 0: run until SIGINT", "s", low=0.0, in_file=False),
        Param("viewer", False, "open the MuJoCo viewer (needs a display)", in_file=False),
        Param(
            "robot_model",
            True,
            "publish the robot for ROS tools: its URDF on /robot_description, /tf_static and every link on /tf "
            "(false: world -> base_link only, for robot_state_publisher)",
            in_file=False,
        ),
    ),
)
