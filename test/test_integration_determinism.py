"""Lockstep determinism through the nodes: two runs of the same bring-up (lifting_feet's first
phases: hold, then hands up, so gains and references travel over DDS) give bit-identical joint
commands and floating-base trajectories, tick by tick; on each backend (rclpy when it imports). On
DDS the first run is conftest.py's `lockstep_reference`, which test_reliability_lockstep_load
compares its loaded runs with."""

import importlib.util

import pytest

from lockstep_runs import assert_a_reference_was_applied, assert_identical, lockstep_run

pytestmark = pytest.mark.integration


@pytest.mark.parametrize(
    "backend",
    [
        "dds",
        pytest.param(
            "rclpy",
            marks=pytest.mark.skipif(importlib.util.find_spec("rclpy") is None, reason="rclpy does not import"),
        ),
    ],
)
def test_two_lockstep_runs_are_identical(backend, request):
    first = request.getfixturevalue("lockstep_reference") if backend == "dds" else lockstep_run(backend)[0]
    second = lockstep_run(backend)[0]
    assert_identical(second, first, f"the second run on {backend}")
    assert_a_reference_was_applied(first)
