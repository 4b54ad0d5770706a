"""Lockstep under load, real processes over DDS: the same short scenario (lifting_feet's hold and
hands-up phases, so references and settings travel between the nodes) run alone (the reference run
of conftest.py, shared with test_integration_determinism), beside CPU-hog processes (one per core),
and under a flood of malformed goals (1,000 messages/s, all rejected) gives bit-identical joint
commands and floating-base trajectories, tick by tick."""

import pytest

from lockstep_runs import assert_a_reference_was_applied, assert_identical, lockstep_run

pytestmark = pytest.mark.integration


def test_lockstep_is_bit_identical_alone_beside_cpu_hogs_and_under_a_goal_flood(lockstep_reference):
    ref = lockstep_reference
    for load in ("cpu", "flood"):
        seen, _ = lockstep_run("dds", load)
        assert_identical(seen, ref, load)
    assert_a_reference_was_applied(ref)
    assert min(p[2] for p, _ in ref.odom.values()) > 0.7  # standing
