"""Simulation set-ups the paper's comparison runs under: the paper's first, then ours.

`table2_fd`, the closest to the paper's simulation: Table II's per-vertex penalty contact
(sim_bridge/penalty_contact.py) at a 0.5 ms physics step, and the controller's velocity by finite
differences of the measured configuration ("As for alpha, it is computed by using finite
differences"). `table2`: the same contact, the simulator's exact velocity. (At 1 ms the penalty
contact's explicit spring and stick-slip friction chatter: standing, the total normal force's std
was 367 N at 1 ms, 1.2 N at 0.5 ms.) `current`: MuJoCo's soft contact (sim_bridge.yaml as
shipped) at a 1 ms physics step, the exact velocity. `table2_fd_nofriction`: `table2_fd` without
the actuators' joint friction, the plant the margin's prediction linearises (experiments/stability.py).
`table2_fd_estimated`: `table2_fd` with the controller on the floating base it estimates from the
simulator's IMU (sim_bridge.yaml's noise model) and the legs, not on the simulator's
(docs/estimation.md), the paper's future work.
"""

from __future__ import annotations

from dataclasses import dataclass, replace


@dataclass(frozen=True)
class SimSetup:
    name: str
    contact_model: str
    physics_dt: float | None  # None: sim_bridge.yaml's
    velocity: str  # robot/velocity.py VELOCITY_SOURCES
    summary: str
    joint_friction: bool = True  # Table I's friction in the actuators
    state_source: str = "ground_truth"  # params/controller.py STATE_SOURCES

    def sim_params(self, params):
        """`params` (SimParams) changed to this set-up's contact model, physics step and friction."""
        params = replace(params, contact=replace(params.contact, model=self.contact_model))
        if not self.joint_friction:
            off = dict(enable_stribeck=False, enable_coulomb=False, enable_viscous=False)
            params = replace(
                params, actuator=replace(params.actuator, friction=replace(params.actuator.friction, **off))
            )
        return params if self.physics_dt is None else replace(params, physics_dt=self.physics_dt)


SETUPS = {  # the paper's first: every table lists them in this order
    s.name: s
    for s in (
        SimSetup(
            "table2_fd",
            "table2",
            0.0005,
            "finite_difference",
            "Table II penalty contact, 0.5 ms physics step, velocity by finite differences (the paper's)",
        ),
        SimSetup(
            "table2",
            "table2",
            0.0005,
            "measured",
            "Table II penalty contact per sole vertex, 0.5 ms physics step, exact velocity",
        ),
        SimSetup("current", "mujoco_soft", None, "measured", "MuJoCo soft contact, 1 ms physics step, exact velocity"),
        SimSetup(
            "table2_fd_nofriction",
            "table2",
            0.0005,
            "finite_difference",
            "table2_fd without Table I's joint friction: the plant of the margin's prediction (a check, not the paper's)",
            joint_friction=False,
        ),
        SimSetup(
            "table2_fd_estimated",
            "table2",
            0.0005,
            "finite_difference",
            "table2_fd, the floating base estimated from the IMU (sim_bridge.yaml's noise) and the legs",
            state_source="estimated",
        ),
    )
}
