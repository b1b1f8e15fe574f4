"""The knowledge service on Zenoh: every change it writes, published.

Each change goes out once, as a ``KnowledgeChange`` on ``ling/v1/knowledge/changes``, from the
replica that wrote it (replicas learn each other's changes from the store's feed, not from the
bus). Congestion blocks rather than drops: a subscriber such as the translator learns from these.
"""

from __future__ import annotations

import zenoh

from knowledge.entries import Change
from knowledge.messages import change_to_proto
from ling.bus import CHANGES_KEY, PROTOBUF, RELIABLE, publish


class ChangePublisher:
    def __init__(self, session: zenoh.Session) -> None:
        self._publisher = session.declare_publisher(
            CHANGES_KEY, encoding=PROTOBUF, congestion_control=RELIABLE
        )

    def publish(self, change: Change) -> None:
        publish(self._publisher, change_to_proto(change).SerializeToString())

    def close(self) -> None:
        self._publisher.undeclare()
