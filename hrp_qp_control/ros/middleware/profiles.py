"""Backend-neutral QoS profiles of the topic contract; each backend turns them into its own type."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class QosSpec:
    reliable: bool
    depth: int
    transient_local: bool = False


# state and commands: reliable (a best-effort writer never matches a reliable reader), volatile
STATE = QosSpec(reliable=True, depth=10)
# /clock: rclpy's TimeSource subscribes best effort, depth 1
CLOCK = QosSpec(reliable=False, depth=1)
# latched: late joiners get the last value (goals, status, robot description)
LATCHED = QosSpec(reliable=True, depth=1, transient_local=True)
