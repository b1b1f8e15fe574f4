"""``python -m learner``: the learner service (configuration: ``config.py``).

Serves gRPC ``LearnerService`` with health and reflection: teaching sessions, one per robot, acting
on the robots over Zenoh and asking the translator and the knowledge store over gRPC. Every
session is checkpointed after every step and feedback signal; at start the service resumes the
sessions its store marks active.
"""

from __future__ import annotations

import logging
import os
import socket
import sys

from learner import config
from learner.config import Config
from learner.manager import SessionManager
from learner.peers import KnowledgeClient, TranslatorClient
from learner.robots import Robots
from learner.servicer import LearnerServicer
from learner.store import open_store
from ling.bus import alive_key, open_session
from ling.learner.v1 import learner_pb2, learner_pb2_grpc
from ling.service import GrpcServer, configure, stop_signal

log = logging.getLogger("learner")


def main() -> int:
    cfg = configure(
        "learner", __doc__ or "", config.__doc__ or "", Config.from_env, lambda c: c.log_level
    )
    if isinstance(cfg, int):
        return cfg
    try:
        store = open_store(cfg.redis_url, cfg.redis_prefix, cfg.database)
    except Exception as exc:  # any failure to reach the store stops the start
        log.error("cannot open the session store: %s", exc)
        return 1
    translator = TranslatorClient(cfg.translator_address)
    knowledge = KnowledgeClient(cfg.knowledge_address)
    # Each WatchSession holds a worker thread while it streams.
    grpc = GrpcServer(
        learner_pb2.DESCRIPTOR.services_by_name["LearnerService"].full_name,
        cfg.grpc_address,
        workers=16,
    )
    stop = stop_signal()
    with open_session(cfg.bus) as session:
        robots = Robots(session, cfg.teaching.robot_timeout)
        manager = SessionManager(store, robots, translator, knowledge, cfg.teaching)
        learner_pb2_grpc.add_LearnerServiceServicer_to_server(LearnerServicer(manager), grpc.server)
        token = session.liveliness().declare_token(
            alive_key("learner", f"{socket.gethostname()}-{os.getpid()}")
        )
        resumed = manager.resume()
        try:
            grpc.start()
        except OSError as exc:
            log.error("%s", exc)
            manager.stop()
            robots.close()
            token.undeclare()
            return 1
        log.info(
            "serving gRPC on %s (fleet %s, %d sessions resumed)",
            cfg.grpc_address,
            cfg.teaching.fleet,
            resumed,
        )
        stop.wait()
        log.info("stopping")
        grpc.stop()
        manager.stop()
        robots.close()
        token.undeclare()
    translator.close()
    knowledge.close()
    store.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
