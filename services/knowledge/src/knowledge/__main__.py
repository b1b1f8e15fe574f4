"""``python -m knowledge``: the Learned Knowledge store.

Opens the store (Redis when LING_REDIS_URL is set, else SQLite), loads the similarity index from
it and follows its change feed, then serves gRPC ``KnowledgeService`` with health and reflection and
publishes every change it writes on Zenoh ``ling/v1/knowledge/changes``. See docs/knowledge.md.
"""

from __future__ import annotations

import logging
import sqlite3
import sys

import redis

from knowledge import metrics
from knowledge.bus import ChangePublisher
from knowledge.config import KnowledgeSettings
from knowledge.redis_store import RedisStore
from knowledge.replica import Replica
from knowledge.servicer import KnowledgeServicer
from knowledge.sqlite_store import SqliteStore
from knowledge.store import Store
from ling.knowledge.v1 import knowledge_pb2, knowledge_pb2_grpc
from ling.service import Parts, StartupError, run
from ling.settings import redacted

log = logging.getLogger(__name__)
SERVICE = knowledge_pb2.DESCRIPTOR.services_by_name["KnowledgeService"].full_name


def open_store(settings: KnowledgeSettings) -> Store:
    if settings.redis is not None:
        return RedisStore(
            settings.redis, settings.knowledge_redis_prefix, settings.knowledge_trainer_entries
        )
    return SqliteStore(settings.knowledge_db, settings.knowledge_trainer_entries)


def build(parts: Parts[KnowledgeSettings]) -> None:
    settings = parts.settings
    publisher = ChangePublisher(parts.session)
    parts.on_close(publisher.close)
    where = settings.redis.where if settings.redis else str(settings.knowledge_db)
    try:
        store = open_store(settings)
        parts.on_close(store.close)
        replica = Replica(store, publisher.publish)
    except (OSError, sqlite3.Error, redis.RedisError) as exc:  # a wrong password, TLS refused
        raise StartupError(f"cannot load the knowledge from {where}: {redacted(str(exc))}") from exc
    parts.on_close(replica.close)
    metrics.ENTRIES.track(lambda: len(replica.index))
    parts.check("store", store.ping)
    parts.on_stop(replica.end_watches)  # Watch streams end now; unary calls get the grace period
    log.info("%d entries loaded from %s", len(replica.index), where)
    parts.serve(
        SERVICE,
        knowledge_pb2_grpc.add_KnowledgeServiceServicer_to_server,
        KnowledgeServicer(replica, settings.knowledge_confirmations),
    )


def main() -> int:
    return run(KnowledgeSettings, build, __doc__ or "")


if __name__ == "__main__":
    sys.exit(main())
