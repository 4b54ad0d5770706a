"""A task-manager scenario in the in-process closed loop (simulator + controller, lockstep).

`ScenarioHook` is the closed loop's per-tick hook: it feeds the controller's measured task values
to a TaskManager running the scenario, records what the controller is asked to track, and after
the run adds the scenario's metrics to the closed loop's summary.
"""

from __future__ import annotations

import numpy as np

from .closed_loop import ClosedLoop
from .metrics import bowing_metrics, lifting_feet_metrics, normal_force_gap_by_phase, pitch_deg, replay
from hrp_qp_control.tasking.task_manager import ConfigurationMeasure, TaskManager, TaskManagerParams, measure

TRACKED = ("com", "chest", "right_hand", "left_foot")  # those the robot has are recorded; metrics skip the others
SLACK_S = 1.0  # simulated beyond the nominal end, room for contact switches that delay phases


class ScenarioHook:
    def __init__(
        self, loop: ClosedLoop, scenario: str, gain_set: str | None = None, params: TaskManagerParams | None = None
    ):
        self.loop = loop
        self.robot = loop.ctrl.desc
        self.manager = TaskManager(loop.ctrl, self.robot, params)
        self.run = self.manager.run_scenario(scenario, gain_set)
        self._t: list[float] = []
        self.tracked = tuple(task for task in TRACKED if task in loop.ctrl.tasks)
        self._desired: dict[str, list[np.ndarray]] = {task: [] for task in self.tracked}
        self._contacts: list[frozenset] = []

    @property
    def duration(self) -> float:
        """Simulated seconds to run: the scenario's nominal length plus a slack."""
        return sum(p.duration for p in self.run.scenario.phases) + SLACK_S

    def __call__(self, t, state, ctrl) -> None:
        self.manager.update(t, measure(ctrl, self.manager.tasks))
        self._t.append(t)
        for task in self.tracked:
            s = ctrl.tasks[task].reference.sample(t)
            self._desired[task].append(s.rot if task == "chest" else s.pos)
        self._contacts.append(frozenset(self.manager.contacts))

    def finish(self, summary: dict) -> dict:
        """The closed loop's summary, plus the scenario's phases, status and metrics."""
        log = self.loop.log
        assert log is not None  # finish follows the loop's run
        n = log.n
        run = self.run
        summary = dict(summary)
        summary["loop_completed"] = summary["completed"]
        summary["completed"] = bool(summary["completed"] and run.completed)
        summary["gain_set"] = run.gain_set
        summary["scenario_phase"] = run.phase
        summary["phases"] = [{"name": name, "start_s": start, "end_s": end} for name, start, end in run.phase_times]
        summary["rejections"] = self.manager.rejections
        summary["last_rejection"] = self.manager.last_rejection
        if n == 0:
            return summary
        desired = {task: np.array(v[:n]) for task, v in self._desired.items()}
        actual = replay(ConfigurationMeasure(self.robot), log.q, self.tracked)
        t = log.t

        def have(task: str, i: int) -> tuple[np.ndarray | None, np.ndarray | None]:
            """The task's desired and actual series (positions i=0, rotations i=1); None where the robot lacks it."""
            return (desired[task], actual[task][i]) if task in self.tracked else (None, None)

        if run.name == "bowing" and "chest" in self.tracked:
            summary.update(
                bowing_metrics(
                    t,
                    [pitch_deg(R) for R in desired["chest"]],
                    [pitch_deg(R) for R in actual["chest"][1]],
                )
            )
        elif run.name == "lifting_feet":
            settle = run.phase_times[0][2] if run.phase_times and run.phase_times[0][2] is not None else t[-1]
            summary.update(
                lifting_feet_metrics(
                    t,
                    desired["com"],
                    actual["com"][0],
                    *have("right_hand", 0),
                    *have("left_foot", 0),
                    np.array(["left" not in c for c in self._contacts[:n]]),
                    log.wrench_expected[:, :, 2],
                    log.wrench_measured[:, :, 2],  # sole-frame normal forces
                    settle_time=settle,
                )
            )
            if "left_foot" in self.tracked:
                summary["left_foot_rise_m"] = float(actual["left_foot"][0][:, 2].max() - actual["left_foot"][0][0, 2])
        summary["normal_force_gap_by_phase"] = normal_force_gap_by_phase(
            t, log.wrench_expected[:, :, 2], log.wrench_measured[:, :, 2], log.sole_names, run.phase_times
        )
        summary["skipped_tasks"] = dict(self.loop.ctrl.skipped_tasks)
        return summary
