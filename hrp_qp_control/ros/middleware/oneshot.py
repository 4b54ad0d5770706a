"""Publish one message the way `ros2 topic pub --once -w 1` does: wait for a subscriber, publish,
wait until it is acknowledged (reliable), so a short-lived process never loses its message."""

from __future__ import annotations

import time

from .. import BACKEND


def wait_acked(publisher, timeout: float) -> bool:
    """Block until every matched reliable reader acknowledged what was published (True) or timeout."""
    if BACKEND == "rclpy":
        from rclpy.duration import Duration

        return bool(publisher.wait_for_all_acked(Duration(seconds=timeout)))
    from cyclonedds.util import duration

    return bool(publisher.dds_writer.wait_for_acks(duration(seconds=timeout)))


def publish_once(ros, node, msg_type, topic: str, msg, qos, timeout: float = 10.0) -> None:
    """TimeoutError if no subscriber matched or acknowledged within `timeout` seconds."""
    pub = node.create_publisher(msg_type, topic, qos)
    deadline = time.monotonic() + timeout
    if not ros.spin_until(node, lambda: pub.get_subscription_count() >= 1, timeout):
        raise TimeoutError(f"no subscriber on {topic} within {timeout:g} s")
    pub.publish(msg)
    if not wait_acked(pub, max(0.1, deadline - time.monotonic())):
        raise TimeoutError(f"the message on {topic} was not acknowledged within {timeout:g} s")
