"""The common benchmark scenario every peer controller closes its loop on (numpy + mujoco only).

This module runs inside the peers' own venvs (PlaCo pins another pinocchio), so it must not
import hrp_qp_control: the robot's names come from `--robot-spec FILE` (a RobotSpec as JSON, which
our bench writes from the robot description), by default the HRP-5P-like model's. Scenario: the
robot starts in its initial keyframe with both soles flat on the floor; the CoM sways sideways, both hands draw circles, chest and base orientations are held,
the posture task pulls to half-sitting, and torques are bounded by the motors' ctrlrange.
Control at 200 Hz of a MuJoCo sim at the model's 1 ms step (5 physics steps per tick).

By default the simulated actuator is IDEAL (joint torque = command, clipped to ctrlrange) and the
peers use the exact MJCF model: no friction, no mass error. `--torque-scale S` makes the motors
deliver S times the command (the unknown torque scale of the design's actuator model) for a run
with a model error. Contact parameters are the model's own, the same for every peer.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, dataclass, field

import mujoco
import numpy as np

try:
    from .aggregate import over_repeats  # imported from the package (our bench)
except ImportError:
    from aggregate import over_repeats  # type: ignore[no-redef]  # the sibling file, as the peer scripts run it

CONTROL_PERIOD = 0.005  # s, 200 Hz

COM_SWAY_AMPLITUDE = 0.03  # m, along y
COM_SWAY_FREQUENCY = 0.5  # Hz
HAND_CIRCLE_RADIUS = 0.05  # m, in each hand's sagittal (x-z) plane
HAND_CIRCLE_FREQUENCY = 0.5  # Hz
ONSET = 1.0  # s, the motions grow in over this time so references start at rest at the initial pose


@dataclass(frozen=True)
class RobotSpec:
    """The robot's MJCF names the scenario and the peers use; the defaults: the HRP-5P-like model."""

    keyframe: str = "halfsit"  # the initial posture
    base_body: str = "Body"
    chest_body: str = "Chest_Link2"
    hand_sites: dict = field(default_factory=lambda: {"left": "L_hand", "right": "R_hand"})
    sole_center_sites: dict = field(default_factory=lambda: {"left": "L_sole_center", "right": "R_sole_center"})
    sole_vertex_sites: dict = field(
        default_factory=lambda: {
            side: [f"{p}_sole_{c}" for c in ("fl", "fr", "bl", "br")] for side, p in (("left", "L"), ("right", "R"))
        }
    )
    sole_geoms: dict = field(default_factory=lambda: {"left": "L_sole", "right": "R_sole"})
    floor_geom: str = "floor"
    fall_min_base_height: float = 0.45  # m, the robot file's fall detector
    fall_max_tilt_deg: float = 45.0

    @classmethod
    def from_json(cls, path: str) -> "RobotSpec":
        with open(path) as f:
            return cls(**json.load(f))

    def to_json(self) -> str:
        return json.dumps(asdict(self))


def onset_envelope(t: float) -> tuple[float, float, float]:
    """Quintic smoothstep 0 -> 1 over ONSET, with its first two time derivatives (all 0 at t = 0)."""
    if t >= ONSET:
        return 1.0, 0.0, 0.0
    s = max(t, 0.0) / ONSET
    e = s**3 * (10 - 15 * s + 6 * s * s)
    de = 30 * s**2 * (1 - s) ** 2 / ONSET
    dde = 60 * s * (1 - s) * (1 - 2 * s) / ONSET**2
    return e, de, dde


def _enveloped(t: float, f: float, df: float, ddf: float) -> tuple[float, float, float]:
    """(e*f, d/dt, d2/dt2) by the product rule, for a signal f with derivatives df, ddf."""
    e, de, dde = onset_envelope(t)
    return e * f, de * f + e * df, dde * f + 2 * de * df + e * ddf


@dataclass
class Targets:
    """Task references at one instant: position, velocity, acceleration (world frame)."""

    com: tuple[np.ndarray, np.ndarray, np.ndarray]
    hands: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]


class ReferenceGenerator:
    """CoM sway and hand circles around the initial pose, C2-smooth, at rest at t = 0."""

    def __init__(self, com0: np.ndarray, hands0: dict[str, np.ndarray]):
        self.com0 = np.array(com0, dtype=float)
        self.hands0 = {k: np.array(v, dtype=float) for k, v in hands0.items()}

    def com(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        w = 2 * np.pi * COM_SWAY_FREQUENCY
        a = COM_SWAY_AMPLITUDE
        y, dy, ddy = _enveloped(t, a * np.sin(w * t), a * w * np.cos(w * t), -a * w * w * np.sin(w * t))
        p, v, acc = self.com0.copy(), np.zeros(3), np.zeros(3)
        p[1] += y
        v[1] = dy
        acc[1] = ddy
        return p, v, acc

    def hand(self, side: str, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # Circle through the initial point: offset r*(cos th - 1, sin th) in x-z, th = w t.
        w = 2 * np.pi * HAND_CIRCLE_FREQUENCY
        r = HAND_CIRCLE_RADIUS
        c, s = np.cos(w * t), np.sin(w * t)
        x = _enveloped(t, r * (c - 1), -r * w * s, -r * w * w * c)
        z = _enveloped(t, r * s, r * w * c, -r * w * w * s)
        p = self.hands0[side].copy()
        p[0] += x[0]
        p[2] += z[0]
        return p, np.array([x[1], 0.0, z[1]]), np.array([x[2], 0.0, z[2]])

    def sample(self, t: float) -> Targets:
        return Targets(com=self.com(t), hands={side: self.hand(side, t) for side in self.hands0})


def mujoco_to_pinocchio(qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """qpos [p, qw,qx,qy,qz, qj] -> q [p, qx,qy,qz,qw, qj]; qvel [pdot_world, w_body, qjdot] -> v [R^T pdot, w_body, qjdot]."""
    q = np.empty_like(qpos)
    q[:3] = qpos[:3]
    q[3:6] = qpos[4:7]
    q[6] = qpos[3]
    q[7:] = qpos[7:]
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, qpos[3:7])
    v = qvel.copy()
    v[:3] = rot.reshape(3, 3).T @ qvel[:3]
    return q, v


class Scenario:
    """The MuJoCo sim, the references and the tracking metrics of one closed-loop run."""

    def __init__(self, model_path: str, torque_scale: float = 1.0, robot: RobotSpec = RobotSpec()):
        self.robot = robot
        self.model_path = str(model_path)
        self.model = mujoco.MjModel.from_xml_path(self.model_path)
        m = self.model
        m.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST  # the scenario's, whatever the file says
        self.physics_steps = int(round(CONTROL_PERIOD / m.opt.timestep))
        self.data = mujoco.MjData(m)
        self.key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, robot.keyframe)
        if self.key < 0:
            raise ValueError(f"{model_path}: no keyframe '{robot.keyframe}'")
        self.site_ids = {name: self._id(mujoco.mjtObj.mjOBJ_SITE, name) for name in self.site_names()}
        self.base_id = self._id(mujoco.mjtObj.mjOBJ_BODY, robot.base_body)
        self.chest_id = self._id(mujoco.mjtObj.mjOBJ_BODY, robot.chest_body)
        # Actuated joints in actuator order and their joint-side torque limits.
        self.joint_names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in m.actuator_trnid[:, 0]]
        self.gear = m.actuator_gear[:, 0].copy()
        self.torque_limit = np.minimum(-m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]) * self.gear
        self.friction = self._sole_friction()
        self.torque_scale = float(torque_scale)
        self.reset()

    def _id(self, kind, name: str) -> int:
        i = mujoco.mj_name2id(self.model, kind, name)
        if i < 0:
            raise ValueError(f"model has no {kind.name} named '{name}'")
        return i

    def site_names(self) -> list[str]:
        r = self.robot
        names = list(r.hand_sites.values()) + list(r.sole_center_sites.values())
        return names + [s for side in r.sole_vertex_sites.values() for s in side]

    def _sole_friction(self) -> float:
        # MuJoCo combines a pair's friction by the max of the two geoms' (default solmix/priority).
        floor = self.model.geom_friction[self._id(mujoco.mjtObj.mjOBJ_GEOM, self.robot.floor_geom), 0]
        soles = [
            self.model.geom_friction[self._id(mujoco.mjtObj.mjOBJ_GEOM, g), 0] for g in self.robot.sole_geoms.values()
        ]
        return float(min(max(floor, s) for s in soles))

    def reset(self) -> None:
        mujoco.mj_resetDataKeyframe(self.model, self.data, self.key)
        mujoco.mj_forward(self.model, self.data)
        self.t = 0.0
        self.q_halfsit = self.data.qpos.copy()
        self.base_rot0 = self.data.xmat[self.base_id].reshape(3, 3).copy()
        self.chest_rot0 = self.data.xmat[self.chest_id].reshape(3, 3).copy()
        self.references = ReferenceGenerator(
            self.com(), {side: self.site_pos(name) for side, name in self.robot.hand_sites.items()}
        )
        self._com_sq = 0.0
        self._hands_sq = 0.0
        self._samples = 0
        self.fell = False

    def com(self) -> np.ndarray:
        return self.data.subtree_com[0].copy()

    def site_pos(self, name: str) -> np.ndarray:
        return self.data.site_xpos[self.site_ids[name]].copy()

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) in pinocchio's convention."""
        return mujoco_to_pinocchio(self.data.qpos, self.data.qvel)

    def targets(self) -> Targets:
        return self.references.sample(self.t)

    def apply(self, tau: np.ndarray) -> None:
        """Holds the joint torques (actuator order) for one control period, then scores the tick."""
        self.data.ctrl[:] = self.torque_scale * np.clip(tau, -self.torque_limit, self.torque_limit) / self.gear
        for _ in range(self.physics_steps):
            mujoco.mj_step(self.model, self.data)
        self.t += CONTROL_PERIOD
        self._score()

    def _score(self) -> None:
        # mj_step leaves positions computed before its integration: recompute them at the new state.
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        target = self.targets()
        self._com_sq += float(np.sum((self.com() - target.com[0]) ** 2))
        hands = self.robot.hand_sites
        self._hands_sq += sum(float(np.sum((self.site_pos(hands[s]) - target.hands[s][0]) ** 2)) for s in hands) / len(
            hands
        )
        self._samples += 1
        up = self.data.xmat[self.base_id].reshape(3, 3)[2, 2]
        tilt = np.degrees(np.arccos(np.clip(up, -1.0, 1.0)))
        if (
            self.data.xpos[self.base_id, 2] < self.robot.fall_min_base_height
            or tilt > self.robot.fall_max_tilt_deg
            or not np.all(np.isfinite(self.data.qpos))
        ):
            self.fell = True

    def metrics(self) -> dict:
        n = max(self._samples, 1)
        return {
            "com_rms_m": float(np.sqrt(self._com_sq / n)),
            "hands_rms_m": float(np.sqrt(self._hands_sq / n)),
            "fell": bool(self.fell),
        }

    def description(self) -> dict:
        """What the run was, for the JSON report."""
        m = self.model
        return {
            "control_period_s": CONTROL_PERIOD,
            "physics_dt_s": float(m.opt.timestep),
            "physics_steps_per_tick": self.physics_steps,
            "integrator": "implicitfast",
            "actuator": "ideal" if self.torque_scale == 1.0 else "torque_scale",
            "torque_scale": self.torque_scale,
            "controller_model": "exact",
            "friction": self.friction,
            "com_sway": {"axis": "y", "amplitude_m": COM_SWAY_AMPLITUDE, "frequency_hz": COM_SWAY_FREQUENCY},
            "hand_circles": {"radius_m": HAND_CIRCLE_RADIUS, "frequency_hz": HAND_CIRCLE_FREQUENCY},
        }


def run_repeat(scenario: Scenario, controller, steps: int) -> dict:
    """One closed-loop run from the scenario's current (reset) state; times controller.step (state in -> torque out).

    Wall time (perf_counter) is the figure; the thread's CPU time of the same steps is reported
    beside it (cpu_median_us) because it leaves out preemption by other processes on the core.
    """
    wall_ns = np.empty(steps, dtype=np.int64)
    cpu_ns = np.empty(steps, dtype=np.int64)
    wall, cpu = time.perf_counter_ns, time.thread_time_ns
    for k in range(steps):
        q, v = scenario.state()
        targets = scenario.targets()
        c0, t0 = cpu(), wall()
        tau = controller.step(q, v, scenario.t, targets)
        wall_ns[k] = wall() - t0
        cpu_ns[k] = cpu() - c0
        scenario.apply(tau)
        if scenario.fell:
            wall_ns, cpu_ns = wall_ns[: k + 1], cpu_ns[: k + 1]
            break
    us = wall_ns / 1000.0
    return {
        "median_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        "cpu_median_us": float(np.median(cpu_ns / 1000.0)),
        "steps": int(us.size),
        **scenario.metrics(),
    }


def report(name: str, version: str, repeats: list[dict], scenario_description: dict) -> dict:
    """The peer's JSON object (bench/peers/aggregate.py)."""
    return over_repeats(repeats, name=name, version=version, scenario=scenario_description)


def main(name: str, version: str, make_controller, argv=None) -> int:
    """Command line shared by the peers: --model PATH --steps N --repeats R [--json FILE].

    make_controller(scenario) builds a fresh controller at the scenario's initial state; it is
    called once per repeat, outside the timed region.
    """
    parser = argparse.ArgumentParser(description=f"{name} on the common benchmark scenario")
    parser.add_argument("--model", required=True, help="MJCF file of the robot")
    parser.add_argument("--steps", type=int, default=2000, help="control steps per repeat")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", help="also write the JSON object to this file")
    parser.add_argument("--torque-scale", type=float, default=1.0, help="delivered / commanded torque (1: ideal)")
    parser.add_argument("--robot-spec", help="JSON of the robot's names (RobotSpec; default: the HRP-5P-like model's)")
    args = parser.parse_args(argv)
    scenario = Scenario(
        args.model, args.torque_scale, RobotSpec.from_json(args.robot_spec) if args.robot_spec else RobotSpec()
    )
    repeats = []
    for _ in range(args.repeats):
        scenario.reset()
        repeats.append(run_repeat(scenario, make_controller(scenario), args.steps))
    result = report(name, version, repeats, scenario.description())
    text = json.dumps(result)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")
    print(text)
    return 0
