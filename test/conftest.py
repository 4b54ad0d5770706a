"""Shared fixtures and the test tiers.

Tiers (markers, see pytest.ini): `integration` (real processes, or nodes in this process, over DDS
on loopback), `slow` (closed-loop simulations, sweeps, fuzzing: seconds to minutes each) and
`unit` (everything else: the core math and the parsers). A test file marks the first two itself;
`unit` is given here to every test that has neither, and a test that uses the `harness` fixture
(nodes on a private DDS domain) is integration.

    make test-fast   # pytest -m unit
    make test        # the whole suite
"""

from __future__ import annotations

import pytest

from hrp_qp_control.robot.description import RobotDescription


def pytest_collection_modifyitems(items):
    for item in items:
        if "harness" in getattr(item, "fixturenames", ()):  # launch_testing's items have no fixtures
            item.add_marker(pytest.mark.integration)
        if not any(item.get_closest_marker(m) for m in ("integration", "slow")):
            item.add_marker(pytest.mark.unit)


@pytest.fixture(scope="module")
def desc() -> RobotDescription:
    """The packaged robot description (one per test module: tests may not share its state)."""
    return RobotDescription.load()


@pytest.fixture(scope="module")
def robot(desc) -> RobotDescription:
    """`desc` under the name the goal and task-manager tests use."""
    return desc


@pytest.fixture(scope="module")
def harness(request):
    """Nodes in this process on a private DDS domain. A module sets `HARNESS_ROS_ARGS` (e.g.
    ("-p", "use_sim_time:=true")) for --ros-args given to every node."""
    from reliability_harness import InProcess

    h = InProcess(*getattr(request.module, "HARNESS_ROS_ARGS", ()))
    yield h
    h.close()


@pytest.fixture(scope="session")
def lockstep_reference():
    """What the observer recorded of one lockstep run of the three nodes on DDS alone
    (lockstep_runs.py), the run the determinism and lockstep-under-load tests compare theirs with."""
    from lockstep_runs import lockstep_run

    return lockstep_run("dds")[0]
