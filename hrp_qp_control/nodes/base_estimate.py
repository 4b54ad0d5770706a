"""The controller node's estimated floating base (state_source `estimated`): each state's joints
and IMU sample (ros/state_input.py, base "imu") through the kinematic-inertial estimator
(estimation/kinematic_inertial.py) with the controller's contacts; the estimate published on
/controller/base_estimate (nav_msgs/Odometry, as /floating_base/odom: for comparison).

The estimate starts (and restarts, for a new simulation) at the robot's start pose, its initial
keyframe's base position (where the simulator starts), with the IMU's heading and its
accelerometer's tilt.
"""

from __future__ import annotations

from hrp_qp_control.controller.controller import WholeBodyController
from hrp_qp_control.estimation.kinematic_inertial import KinematicInertialEstimator
from hrp_qp_control.robot.model import start_configuration
from hrp_qp_control.robot.state import RobotState
from hrp_qp_control.ros import state_topics as st
from hrp_qp_control.ros.state_input import IMU_EXTRA


class BaseEstimate:
    def __init__(self, ros, node, ctrl: WholeBodyController):
        model = ctrl.dyn.model
        self.ctrl = ctrl
        self.estimator = KinematicInertialEstimator(ctrl.desc, model, ctrl.config.estimator)
        self.start = start_configuration(ctrl.desc, model)[:3]
        Odometry = ros.msgs.get("nav_msgs/msg/Odometry")
        self._pub = node.create_publisher(Odometry, st.BASE_ESTIMATE, ros.qos_of(st.STATE_STREAM_QOS))
        self._msg = Odometry()

    def __call__(self, state: RobotState, restart: bool) -> RobotState:
        """The state with the estimated base (restarted first if `restart`), the estimate published."""
        imu = state.extras[IMU_EXTRA]
        if restart:
            self.estimator.reset(state.t, imu.orientation, self.start, imu.linear_acceleration)
        out = self.estimator.update(state, imu, self.ctrl.soles_in_contact())
        e = self.estimator.estimate
        assert e is not None  # set by update
        st.fill_odometry(self._msg, state.stamp, e.position, e.orientation, e.linear_velocity, e.angular_velocity)
        self._pub.publish(self._msg)
        return out
