"""``python -m knowledge``: the Learned Knowledge store (configuration: ``config.py``).

Opens the store (Redis when REDIS_URL is set, else SQLite), loads the similarity index from it
and follows its change feed, then serves gRPC ``KnowledgeService`` with health and reflection and
publishes every change it writes on Zenoh ``ling/v1/knowledge/changes``. See docs/knowledge.md.
"""

from __future__ import annotations

import logging
import os
import socket
import sqlite3
import sys
from contextlib import ExitStack

import redis

from knowledge import config
from knowledge.bus import ChangePublisher
from knowledge.config import Config
from knowledge.redis_store import RedisStore
from knowledge.replica import Replica
from knowledge.servicer import KnowledgeServicer
from knowledge.sqlite_store import SqliteStore
from knowledge.store import Store
from ling.bus import open_session
from ling.knowledge.v1 import knowledge_pb2, knowledge_pb2_grpc
from ling.service import GrpcServer, configure, stop_signal

log = logging.getLogger("knowledge")
#: Each Watch holds a worker thread while it streams.
WORKERS = 16


def open_store(cfg: Config) -> Store:
    if cfg.redis_url is not None:
        return RedisStore(cfg.redis_url, cfg.redis_prefix)
    return SqliteStore(cfg.database)


def main() -> int:
    cfg = configure(
        "knowledge", __doc__ or "", config.__doc__ or "", Config.from_env, lambda c: c.log_level
    )
    if isinstance(cfg, int):
        return cfg
    where = cfg.redis_url or str(cfg.database)
    with ExitStack() as resources:  # closed in reverse: replica, store, publisher, session
        session = resources.enter_context(open_session(cfg.bus))
        publisher = ChangePublisher(session, f"{socket.gethostname()}-{os.getpid()}")
        resources.callback(publisher.close)
        try:
            store = open_store(cfg)
            resources.callback(store.close)
            replica = Replica(store, publisher.publish)
        except (OSError, sqlite3.Error, redis.RedisError) as exc:
            log.error("cannot load the knowledge from %s: %s", where, exc)
            return 1
        resources.callback(replica.close)
        log.info("%d entries loaded from %s", len(replica.index), where)
        return serve(cfg.grpc_address, replica)


def serve(address: str, replica: Replica) -> int:
    """Serve gRPC until SIGINT or SIGTERM; 0, or 1 if the address cannot be bound."""
    grpc = GrpcServer(
        knowledge_pb2.DESCRIPTOR.services_by_name["KnowledgeService"].full_name, address, WORKERS
    )
    knowledge_pb2_grpc.add_KnowledgeServiceServicer_to_server(
        KnowledgeServicer(replica), grpc.server
    )
    stop = stop_signal()
    try:
        grpc.start()
    except OSError as exc:
        log.error("%s", exc)
        return 1
    log.info("serving gRPC on %s", address)
    stop.wait()
    log.info("stopping")
    replica.end_watches()  # Watch streams end now; unary calls get the grace period
    grpc.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
