"""Who reads the per-step topics of the ``sim`` node, kept from DDS "matched" events.

A step publishes only to topics someone subscribes to. Asking each publisher for its subscription
count at every step cost more than the step itself at 60 Hz (seven native calls a step, each
touching DDS state cold after the timer's sleep); instead each gated publisher gets a
``matched`` event callback (rclpy's ``PublisherEventCallbacks``), which both executors deliver on
the executor thread, between two steps. A subscriber therefore gets messages from the first step
after its match was delivered, as with polling, and the per-step check is one attribute read.
"""
from __future__ import annotations

from rclpy.event_handler import PublisherEventCallbacks

__all__ = ["Readers"]


class Readers:
    """Matched-subscription counts of a node's gated publishers, by key.

    ``publisher(node, key, msg_type, topic, qos)`` creates the publisher; ``count[key]`` is its
    matched subscriptions and ``any`` is true while any of them has one (both updated on the
    executor thread).
    """

    def __init__(self) -> None:
        self.count: dict[str, int] = {}
        self.any = False

    def publisher(self, node, key: str, msg_type, topic: str, qos):
        self.count[key] = 0
        pub = node.create_publisher(msg_type, topic, qos, event_callbacks=PublisherEventCallbacks(
            matched=lambda info, key=key: self._matched(key, info.current_count)))
        self._matched(key, pub.get_subscription_count())  # a match before the callback existed
        return pub

    def _matched(self, key: str, count: int) -> None:
        self.count[key] = int(count)
        self.any = any(self.count.values())
