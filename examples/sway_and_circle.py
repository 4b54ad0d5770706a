"""CoM sway and a right-hand circle on the simulated robot, headless and without ROS: the controller
as a library, stepped against the MuJoCo simulator (any state source works the same way).

    python examples/sway_and_circle.py [seconds]
"""

import sys

import numpy as np

import hrp_qp_control as hqc


class Wave:
    """A task reference: p0 + a sin(wt) + b (1 - cos(wt)), orientation held (any object with sample(t) will do)."""

    def __init__(self, start, a, b=(0.0, 0.0, 0.0), period=4.0):
        self.p0, self.rot, self.a, self.b, self.w = start.pos, start.rot, np.array(a), np.array(b), 2 * np.pi / period

    def sample(self, t):
        s, c, w, z = np.sin(self.w * t), np.cos(self.w * t), self.w, None if self.rot is None else np.zeros(3)
        return hqc.Sample(
            pos=self.p0 + self.a * s + self.b * (1 - c),
            vel=w * (self.a * c + self.b * s),
            acc=w * w * (self.b * c - self.a * s),
            rot=self.rot,
            omega=z,
            domega=z,
        )


robot = hqc.RobotDescription.load()
config = hqc.ControllerConfig.load()  # the packaged params file's tasks and contacts (Table III)
# The paper's model error, asked for explicitly: +-10 % link masses (the library's default is exact).
ctrl = hqc.WholeBodyController(robot, config, hqc.build_controller_model(robot, mass_error=0.10))
loop = hqc.ClosedLoop(hqc.Simulator(robot, hqc.load_sim_params()), ctrl)
loop.start()
ctrl.set_reference("com", Wave(ctrl.current_value("com"), a=(0.0, 0.03, 0.0)))  # 3 cm side to side
ctrl.set_reference("right_hand", Wave(ctrl.current_value("right_hand"), a=(0.0, 0.05, 0.0), b=(0.0, 0.0, 0.05)))
hand = ctrl.tasks["right_hand"]
errors = []  # before each step: the hand task's error rows of the step before ([x y z] m, [rx ry rz] rad)
summary = loop.run(
    float(sys.argv[1]) if len(sys.argv) > 1 else 8.0,
    hook=lambda t, state, c: errors.append(hand.error.copy()) if c.ticks else None,
)
e = np.array(errors)
pos, rot = np.linalg.norm(e[:, :3], axis=1), np.linalg.norm(e[:, 3:], axis=1)
# The right hand's pose task tracks a 5 cm circle (radius) at 4 s a turn, its orientation held. Its
# error is printed in its two parts: position (mm) and orientation (mrad). (Command.task_errors
# gives one norm over the 6 rows, metres and radians together: 19.8 for 14.1 mm and 13.9 mrad.)
# Measured over 8 s (the packaged set-up, passivity mode), the position error, 14 mm RMS, is mostly
# vertical and comes from the task weights, not the disturbances: the posture task (weight 10 on
# every joint) pulls the arm back to half-sitting against the hand's (weight 100). With the posture
# weight 0, or the hand's 1000, it is 1.3 mm; with the exact model and an ideal actuator, still
# 14.4 mm; without the integral term (mode none), 67 mm.
print(
    f"fell: {summary['fell']}, QP failures: {summary['qp_failures']}, right hand error: "
    f"position rms {np.sqrt(np.mean(pos**2)) * 1e3:.1f} mm (max {pos.max() * 1e3:.1f} mm), "
    f"orientation rms {np.sqrt(np.mean(rot**2)) * 1e3:.1f} mrad (max {rot.max() * 1e3:.1f} mrad)"
)
