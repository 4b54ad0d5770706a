"""Simulation set-ups the paper's comparison runs under: our original one, and the paper's.

`current`: MuJoCo's soft contact (sim_bridge.yaml as shipped) at a 1 ms physics step, the
simulator's exact velocity fed to the controller. `table2`: Table II's per-vertex penalty contact
(sim_bridge/penalty_contact.py) at a 0.5 ms physics step (at 1 ms its explicit spring and
stick-slip friction chatter: standing, the total normal force's std was 367 N at 1 ms, 1.2 N at
0.5 ms). `table2_fd`: the same, with the controller's velocity by finite differences of the
measured configuration, as the paper computes it.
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

    def sim_params(self, params):
        """`params` (SimParams) changed to this set-up's contact model and physics step."""
        params = replace(params, contact=replace(params.contact, model=self.contact_model))
        return params if self.physics_dt is None else replace(params, physics_dt=self.physics_dt)


SETUPS = {
    s.name: s
    for s in (
        SimSetup("current", "mujoco_soft", None, "measured", "MuJoCo soft contact, 1 ms physics step, exact velocity"),
        SimSetup(
            "table2",
            "table2",
            0.0005,
            "measured",
            "Table II penalty contact per sole vertex, 0.5 ms physics step, exact velocity",
        ),
        SimSetup(
            "table2_fd",
            "table2",
            0.0005,
            "finite_difference",
            "Table II penalty contact, 0.5 ms physics step, velocity by finite differences",
        ),
    )
}
