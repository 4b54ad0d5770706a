"""A constraint the package does not ship, written here against its constraint protocol: the right
hand may not go below a horizontal plane, while its task asks it to. Headless, without ROS: the
controller as a library, stepped against the MuJoCo simulator, once with the constraint and once
without it.

    python examples/custom_constraint.py [seconds]

`AbovePlane` subclasses `hqc.Constraint`: it has one inequality row (`n_in`) and writes it each
tick (`fill`) as a bound on the robot's acceleration alpha_dot. Through the integral term it is
treated as the soles' surface-frame rows (34) are: the robot's acceleration is alpha_dot_r + M^-1 L s
(eq. 31), so the controller puts it into the QP as a bound on alpha_dot_r shifted by J M^-1 L s
(`through_integral`, the default).
"""

import sys

import numpy as np

import hrp_qp_control as hqc


class AbovePlane(hqc.Constraint):
    """Keep a frame's origin above the plane z = height: one row on the robot's acceleration.

    With the frame's height z, its rate zdot = J_z alpha and its acceleration zddot = J_z alpha_dot +
    drift_z (J_z the z row of its world Jacobian), the height predicted over a horizon h stays above
    the plane: z + zdot h + zddot h^2 / 2 >= height, i.e. J_z alpha_dot >= 2 (height - z - zdot h) / h^2
    - drift_z (the form the joint limits take, the paper's ref. [19]).
    """

    n_in = 1

    def __init__(self, name, *, frame, height, horizon=0.1):
        super().__init__(name)
        self.frame, self.height, self.horizon = frame, height, horizon

    def setup(self, dyn, robot):
        self.frame_id = dyn.frame_id(robot.frames.get(self.frame, self.frame))

    def fill(self, dyn, t):
        fid, h, r = self.frame_id, self.horizon, self.rows
        J_z = dyn.jacobian(fid)[2]
        z, zdot = dyn.pose(fid)[1][2], J_z @ dyn.v
        r.A_in[0] = J_z
        r.l_in[0] = 2.0 * (self.height - z - zdot * h) / h**2 - dyn.drift(fid)[2]
        r.u_in[0] = np.inf
        return 0  # no equality rows


class Lower:
    """The hand's reference: from where it is, down by `depth` with a smooth (cosine) profile."""

    def __init__(self, start, depth, duration):
        self.p0, self.rot, self.depth, self.T = start.pos, start.rot, depth, duration

    def sample(self, t):
        s = min(t / self.T, 1.0)
        w = np.pi / self.T if t < self.T else 0.0
        z = -self.depth * (1 - np.cos(np.pi * s)) / 2
        dz = -self.depth * w * np.sin(np.pi * s) / 2
        ddz = -self.depth * w * w * np.cos(np.pi * s) / 2
        zero = np.zeros(3)
        return hqc.Sample(
            pos=self.p0 + [0, 0, z], vel=[0, 0, dz], acc=[0, 0, ddz], rot=self.rot, omega=zero, domega=zero
        )


DEPTH, PLANE_BELOW = 0.20, 0.05  # the reference goes 20 cm down; the plane is 5 cm below the start


def run(seconds, with_constraint):
    """The packaged tasks on the simulated robot, the right hand lowered; its height each tick."""
    robot = hqc.RobotDescription.load()
    config = hqc.ControllerConfig.load()
    if with_constraint:  # its height is set below, once the hand's start is known
        config.add_constraint(AbovePlane("hand_above_plane", frame="right_hand", height=-np.inf))
    ctrl = hqc.WholeBodyController(robot, config)
    loop = hqc.ClosedLoop(hqc.Simulator(robot, hqc.load_sim_params()), ctrl)
    loop.start()
    start = ctrl.current_value("right_hand")
    if with_constraint:
        ctrl.constraints["hand_above_plane"].height = start.pos[2] - PLANE_BELOW  # the controller's copy
    ctrl.set_reference("right_hand", Lower(start, DEPTH, duration=seconds / 2))
    heights = []
    summary = loop.run(seconds, hook=lambda t, state, c: heights.append(c.current_value("right_hand").pos[2]))
    return summary, np.array(heights) - start.pos[2]


seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 4.0
for with_constraint in (True, False):
    summary, dz = run(seconds, with_constraint)
    # The right hand's lowest height over the run, relative to where it started (cm); the
    # reference goes 20 cm down, the plane is 5 cm down. Without the constraint the hand goes as far
    # as its pose task, in its compromise with the posture task, takes it (not the whole 20 cm); with
    # it the hand stops at the plane, a few millimetres below it: the bound is on the height
    # predicted over the horizon, and the robot does not follow the QP's acceleration exactly.
    print(
        f"plane constraint {'on ' if with_constraint else 'off'}: fell: {summary['fell']}, "
        f"QP failures: {summary['qp_failures']}, lowest hand height: {100 * dz.min():+.1f} cm "
        f"(plane {-100 * PLANE_BELOW:+.1f} cm, reference {-100 * DEPTH:+.1f} cm)"
    )
