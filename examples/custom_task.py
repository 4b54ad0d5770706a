"""A task the package does not ship, written here against its task protocol: the head looks at a
point that moves. Headless, without ROS: the controller as a library, stepped against the MuJoCo
simulator, once with the task and once without it.

    python examples/custom_task.py [seconds]

`LookAt` subclasses `hqc.FrameTask` (a `hqc.Task` on a frame of the model): it says how many rows
it has (`dim`), what it tracks (`current_value`) and writes its rows each tick (`fill`); the
stack turns them into the QP's objective b = kp e + kv (rate_d - J alpha) + ff - drift (paper
eq. 23), weighted like any other task. It takes part in the integral term as the package's tasks
do: it shapes alpha_dot_r, whose integral makes s and L s (eq. 30); nothing in (32)-(34) is
task-specific.
"""

import sys

import numpy as np

import hrp_qp_control as hqc


class LookAt(hqc.FrameTask):
    """Point a frame's x axis (the gaze a = R e_x) at a target point p_t (the reference's pos).

    With u = (p_t - p) / |p_t - p| the direction to the target, the error is the rotation vector
    turning a onto u, e = angle(a, u) (a x u) / |a x u|. A roll about the gaze changes nothing, so
    the task has two rows, along the axes B = [b1 b2] orthogonal to a: J = B^T J_w (J_w the frame's
    angular Jacobian), error B^T e, desired rate B^T w_t (w_t = u x du/dt, the target direction's
    own rate, from the reference's vel), drift B^T (Jdot_w alpha). B's own rate is left out: a PD
    law on the gaze angle, not the exact second derivative of e.
    """

    dim = 2

    def __init__(self, name, *, frame, distance=1.5, **settings):
        super().__init__(name, frame=frame, **settings)
        self.distance = distance  # where `current_value` puts the point the head looks at now

    def _axes(self, dyn):
        R, p = dyn.pose(self.frame_id)
        a = R[:, 0]
        b1 = np.cross(a, [0.0, 0.0, 1.0])
        b1 /= np.linalg.norm(b1)  # horizontal, orthogonal to the gaze (the gaze never points straight up here)
        return a, np.stack([b1, np.cross(a, b1)]), p

    def current_value(self, dyn):
        a, _, p = self._axes(dyn)
        return hqc.Sample(pos=p + self.distance * a, vel=np.zeros(3), acc=np.zeros(3))

    def fill(self, dyn, t):
        target, r = self.sample(t), self.rows
        a, B, p = self._axes(dyn)
        d = target.pos - p
        u = d / np.linalg.norm(d)
        axis = np.cross(a, u)
        s = np.linalg.norm(axis)
        e = np.arctan2(s, a @ u) * axis / s if s > 1e-12 else np.zeros(3)
        du = (target.vel - (target.vel @ u) * u) / np.linalg.norm(d)  # the head's own motion left out
        r.J[:] = B @ dyn.jacobian(self.frame_id)[3:]
        r.error[:] = B @ e
        r.rate_d[:] = B @ np.cross(u, du)
        r.ff[:] = 0.0
        r.drift[:] = B @ dyn.drift(self.frame_id)[3:]


class Sweep:
    """A target point sweeping side to side and up and down in front of the head (a Reference)."""

    def __init__(self, centre, side=0.6, up=0.3, period=4.0):
        self.c, self.side, self.up, self.w = np.asarray(centre), side, up, 2 * np.pi / period

    def sample(self, t):
        w = self.w
        pos = self.c + [0.0, self.side * np.sin(w * t), self.up * np.sin(2 * w * t)]
        vel = np.array([0.0, self.side * w * np.cos(w * t), 2 * self.up * w * np.cos(2 * w * t)])
        return hqc.Sample(pos=pos, vel=vel, acc=np.zeros(3))


def run(seconds, with_task):
    """The packaged tasks (Table III) on the simulated robot, the LookAt task added or left out;
    the gaze's angle to the target each tick (rad)."""
    robot = hqc.RobotDescription.load()
    config = hqc.ControllerConfig.load()
    gaze = LookAt("gaze", frame="Head_Link1", weight=100.0, kp=50.0, kv=15.0)  # an MJCF body of the robot
    config.add_task(gaze)  # checked as a params-file entry would be
    ctrl = hqc.WholeBodyController(robot, config)  # the model as described (no mass errors)
    loop = hqc.ClosedLoop(hqc.Simulator(robot, hqc.load_sim_params()), ctrl)
    loop.start()
    gaze = ctrl.tasks["gaze"]  # the controller's own copy
    head = ctrl.dyn.pose(gaze.frame_id)[1].copy()  # where the head is at the start (world)
    target = Sweep(head + [1.5, 0.0, 0.0])  # 1.5 m in front of it
    ctrl.set_reference("gaze", target)
    ctrl.set_task_active("gaze", with_task)
    angles = []

    def hook(t, state, c):  # before each step: the gaze's angle at the state the last step loaded
        if c.ticks:
            a, _, p = gaze._axes(c.dyn)
            d = target.sample(t).pos - p
            angles.append(np.arccos(np.clip(a @ d / np.linalg.norm(d), -1.0, 1.0)))

    summary = loop.run(seconds, hook=hook)
    return summary, np.degrees(angles)


seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 8.0
for with_task in (True, False):
    summary, angle = run(seconds, with_task)
    # The angle between the head's x axis and the direction to the target, degrees: its RMS and
    # largest value over the run. The target sweeps +-22 deg in yaw and +-11 deg in pitch (4 s
    # period); without the task the head stays where the posture task holds it, so that run's
    # numbers are the sweep itself. What the task leaves is its compromise with the posture task
    # (weight 10 on every joint, the neck's too) and the chest's orientation task.
    print(
        f"look-at task {'on ' if with_task else 'off'}: fell: {summary['fell']}, QP failures: {summary['qp_failures']}, "
        f"gaze-to-target angle: rms {np.sqrt(np.mean(angle**2)):.1f} deg, max {angle.max():.1f} deg"
    )
