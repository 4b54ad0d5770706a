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
config = hqc.ControllerConfig.load()  # the packaged params file's tasks and contacts
ctrl = hqc.WholeBodyController(robot, config, hqc.build_controller_model(robot))  # +-10 % link masses
loop = hqc.ClosedLoop(hqc.Simulator(robot, hqc.load_sim_params()), ctrl)
loop.start()
ctrl.set_reference("com", Wave(ctrl.current_value("com"), a=(0.0, 0.03, 0.0)))  # 3 cm side to side
ctrl.set_reference("right_hand", Wave(ctrl.current_value("right_hand"), a=(0.0, 0.05, 0.0), b=(0.0, 0.0, 0.05)))
summary = loop.run(float(sys.argv[1]) if len(sys.argv) > 1 else 8.0)
err = loop.log.task_errors[:, list(loop.log.task_names).index("right_hand")]
print(
    f"fell: {summary['fell']}, QP failures: {summary['qp_failures']}, "
    f"right hand error: rms {np.sqrt(np.nanmean(err**2)) * 1e3:.1f} mm, max {np.nanmax(err) * 1e3:.1f} mm"
)
