"""Our controller on the common benchmark scenario, in the in-process closed loop.

The scenario is the peers' (bench/peers/scenario.py): both soles flat on the floor, the CoM sways
sideways, both hands draw circles, chest and base orientations and the posture are held, torques
bounded. Our controller is driven with the same reference generator, around its own measured
initial values, but under the FULL disturbance model of the paper (our simulator's torque scale
0.9 and Table I friction, a controller model with +-10% link masses), so it is harder than the
peers' ideal-actuator, exact-model run.

The timed region is `WholeBodyController.step` (state in -> torque out), as the peers time their
own step; the references are sampled before it, as the peers' targets are.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from ..closed_loop import ClosedLoop
from hrp_qp_control.controller.controller import STEP_PHASES, WholeBodyController
from hrp_qp_control.controller.config import ControllerConfig
from hrp_qp_control.robot.model import build_controller_model
from hrp_qp_control.controller.reference import Sample
from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.tasking.task_manager import ConfigurationMeasure
from .peers.scenario import ReferenceGenerator

# Controller tasks the scenario's references go to (task names of config/controller.yaml).
COM_TASK = "com"
HAND_TASKS = {"left": "left_hand", "right": "right_hand"}
# PD gains (kp, kv) of the peers on this scenario (bench/peers/*_peer.py: kp 400 and kd = 2 sqrt(kp)
# on CoM, hands, base and chest; posture kp 100), so that tracking errors compare.
SCENARIO_GAINS = {
    COM_TASK: (400.0, 40.0),
    **{task: (400.0, 40.0) for task in HAND_TASKS.values()},
    "base": (400.0, 40.0),
    "chest": (400.0, 40.0),
    "posture": (100.0, 20.0),
}


@dataclass
class BenchSetup:
    config: str = "controller.yaml"
    mass_error: float = 0.10  # the paper's link-mass error of the controller's model
    seed: int = 0
    robot: str | None = None  # a packaged robot or a robot file; None: the config's
    contact_model: str | None = None  # contacts.model; None: the config's
    qp_solver: str | None = None  # qp.solver; None: the config's
    eliminate_equalities: bool | None = None  # qp.eliminate_equalities; None: the config's


class _Precomputed:
    """A task reference whose sample at the current tick was computed before the timed step."""

    def __init__(self):
        self.t = None
        self.value = Sample()

    def sample(self, t: float) -> Sample:
        if t != self.t:
            raise RuntimeError(f"reference sampled at t = {t}, prepared for t = {self.t}")
        return self.value


def current_position(ctrl: WholeBodyController, task: str) -> np.ndarray:
    """A CoM, position or pose task's position at the controller's last state."""
    pos = ctrl.current_value(task).pos
    assert pos is not None, f"task {task} has no position"
    return pos


class ScenarioReferences:
    """CoM sway and hand circles (hand orientations held) set on a controller after its reset."""

    def __init__(self, ctrl: WholeBodyController):
        self.hand_rot = {side: ctrl.current_value(task).rot for side, task in HAND_TASKS.items()}
        self.generator = ReferenceGenerator(
            current_position(ctrl, COM_TASK), {side: current_position(ctrl, task) for side, task in HAND_TASKS.items()}
        )
        self.refs = {COM_TASK: _Precomputed(), **{task: _Precomputed() for task in HAND_TASKS.values()}}
        for task, ref in self.refs.items():
            ctrl.set_reference(task, ref)

    def prepare(self, t: float) -> None:
        z3 = np.zeros(3)
        p, v, a = self.generator.com(t)
        self.refs[COM_TASK].value = Sample(pos=p, vel=v, acc=a)
        for side, task in HAND_TASKS.items():
            p, v, a = self.generator.hand(side, t)
            self.refs[task].value = Sample(pos=p, vel=v, acc=a, rot=self.hand_rot[side], omega=z3, domega=z3)
        for ref in self.refs.values():
            ref.t = t

    def displacements(self, t: float) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The references' displacements from their initial values: CoM, hands."""
        g = self.generator
        return g.com(t)[0] - g.com0, {side: g.hand(side, t)[0] - g.hands0[side] for side in HAND_TASKS}


class Bench:
    """Controller + simulator + references of the benchmark scenario, reusable across repeats."""

    def __init__(self, mode: str, setup: BenchSetup = BenchSetup()):
        from sim_bridge.params import load_sim_params
        from sim_bridge.simulator import Simulator

        cfg = ControllerConfig.load(setup.config)
        cfg.integral.mode = mode
        if setup.contact_model is not None:
            cfg.contacts.model = setup.contact_model
        if setup.qp_solver is not None:
            cfg.qp.solver = setup.qp_solver
        if setup.eliminate_equalities is not None:
            cfg.qp.eliminate_equalities = setup.eliminate_equalities
        robot = setup.robot or cfg.robot
        self.desc = RobotDescription.load(robot)
        self.ctrl = WholeBodyController(self.desc, cfg, build_controller_model(self.desc, setup.mass_error, setup.seed))
        for task, (kp, kv) in SCENARIO_GAINS.items():
            self.ctrl.set_task_gains(task, kp, kv)
        self.sim = Simulator(self.desc, replace(load_sim_params(), robot=robot))
        self.loop = ClosedLoop(self.sim, self.ctrl)
        self.exact = ConfigurationMeasure(self.desc)  # tracking is scored on the exact model
        self.mode = mode
        self.contact_model = cfg.contacts.model
        self.refs: ScenarioReferences | None = None

    def start(self) -> ScenarioReferences:
        self.sim.reset()
        self.loop.start()
        self.refs = ScenarioReferences(self.ctrl)
        return self.refs

    def run(self, steps: int, on_tick=None) -> dict:
        """One repeat from the initial state: per-step wall times (s) of the step and of its phases,
        the step's thread CPU time (preemption by other processes left out), tracking, failures. `on_tick(k, state)` runs after each step, outside the timed region."""
        ctrl, sim, loop = self.ctrl, self.sim, self.loop
        refs = self.start()
        t_start = sim.state().t
        step_s, cpu_s = np.zeros(steps), np.zeros(steps)
        phase_s = np.zeros((steps, len(STEP_PHASES)))
        com_sq = hands_sq = 0.0
        measured0 = self.exact(loop.robot_state().q)
        failures, fell, n = 0, False, 0
        clock, cpu = time.perf_counter, time.thread_time
        for k in range(steps):
            state = loop.robot_state()
            t = state.t - t_start
            if k:  # the state the previous step led to, against the references now (the peers' metric)
                com_sq, hands_sq = self._score(refs, t, state.q, measured0, com_sq, hands_sq)
            refs.prepare(t)
            p0, c0 = cpu(), clock()
            cmd = ctrl.step(state, t)
            step_s[k], cpu_s[k] = clock() - c0, cpu() - p0
            phase_s[k] = ctrl.phase_s
            if on_tick is not None:
                on_tick(k, state)
            sim.step(cmd.tau, loop.steps_per_tick)
            loop.tick += 1
            failures += not cmd.ok
            n = k + 1
            if sim.fallen():
                fell = True
                break
        return {
            "step_s": step_s[:n],
            "cpu_s": cpu_s[:n],
            "phase_s": phase_s[:n],
            "steps": n,
            "fell": fell,
            "qp_failures": failures,
            "com_rms_m": float(np.sqrt(com_sq / max(n - 1, 1))),
            "hands_rms_m": float(np.sqrt(hands_sq / max(n - 1, 1))),
        }

    def _score(self, refs, t, q, measured0, com_sq, hands_sq):
        """Squared tracking errors at configuration q, as displacements from the initial values
        (so that the controller model's mass error does not count); CoM on the task's mask."""
        now = self.exact(q)
        d_com, d_hands = refs.displacements(t)
        mask = self.ctrl.tasks[COM_TASK].mask != 0
        e = (now[COM_TASK].pos - measured0[COM_TASK].pos - d_com)[mask]
        com_sq += float(e @ e)
        for side, task in HAND_TASKS.items():
            e = now[task].pos - measured0[task].pos - d_hands[side]
            hands_sq += float(e @ e) / len(HAND_TASKS)
        return com_sq, hands_sq
