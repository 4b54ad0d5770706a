"""Realtime mode through the nodes: the controller measures the state -> command delay (at least
one tick: the simulator applies a command at the physics step after it arrives) and derates
lambda from the paper's 200 (lambda T = 1, unstable with one tick of delay) to what that delay
tolerates, and says so in /diagnostics."""

import pytest

from hrp_qp_control.cli.launch import node_commands
from hrp_qp_control.controller.integral import tolerated_lambda

from launch_fixtures import Bringup

pytestmark = pytest.mark.integration


def test_realtime_controller_derates_lambda_for_the_measured_delay():
    b = Bringup(node_commands(realtime=True)).start()
    try:
        diag = b.wait_until(
            lambda: next((d for d in reversed(b.seen.diagnostics) if d.get("lambda_derated", "no") != "no"), None),
            120.0,
            "a derating",
        )
    finally:
        codes = b.stop()
    assert codes == {"task_manager": 0, "controller": 0, "sim_bridge": 0}, b.log_text()
    ticks = int(diag["delay_ticks"])
    assert ticks >= 1
    assert diag["lambda_derated"] == f"from 200 for a {ticks}-tick delay"
    assert float(diag["lambda"]) == pytest.approx(tolerated_lambda(ticks, 0.005))
    assert float(diag["lambda"]) <= 100.0 + 1e-9
