"""The knowledge service on Zenoh: every change it writes, published; its liveliness token.

Each change goes out once, as a ``KnowledgeChange`` on ``ling/v1/knowledge/changes``, from the
replica that wrote it (replicas learn each other's changes from the store's feed, not from the
bus). Congestion blocks rather than drops: a subscriber such as the translator learns from these.
"""

from __future__ import annotations

import zenoh

from knowledge.entries import Change
from knowledge.messages import change_to_proto
from ling.bus import CHANGES_KEY, PROTOBUF, alive_key


class ChangePublisher:
    def __init__(self, session: zenoh.Session, instance: str) -> None:
        self._publisher = session.declare_publisher(
            CHANGES_KEY, encoding=PROTOBUF, congestion_control=zenoh.CongestionControl.BLOCK
        )
        self._token = session.liveliness().declare_token(alive_key("knowledge", instance))

    def publish(self, change: Change) -> None:
        self._publisher.put(change_to_proto(change).SerializeToString())

    def close(self) -> None:
        self._publisher.undeclare()
        self._token.undeclare()
