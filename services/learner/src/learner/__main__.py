"""``python -m learner``: the learner service (configuration: ``config.py``).

Serves gRPC ``Learner`` with health and reflection: teaching sessions, one per robot, acting
on the robots over Zenoh and asking the translator and the knowledge store over gRPC. Every
session is checkpointed after every step and feedback signal; at start the service resumes the
sessions its store marks active.
"""

from __future__ import annotations

import logging
import os
import socket
import sys
from concurrent import futures

import grpc
from grpc_health.v1 import health, health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection

from learner import config
from learner.config import Config
from learner.manager import SessionManager
from learner.peers import KnowledgeClient, TranslatorClient
from learner.robots import Robots
from learner.servicer import LearnerServicer
from learner.store import open_store
from ling.bus import alive_key, open_session
from ling.service import configure, stop_signal
from ling.v1 import learner_pb2, learner_pb2_grpc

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
    server = grpc.server(futures.ThreadPoolExecutor(max_workers=16))
    health_servicer = health.HealthServicer()
    health_pb2_grpc.add_HealthServicer_to_server(health_servicer, server)
    names = (
        learner_pb2.DESCRIPTOR.services_by_name["Learner"].full_name,
        health.SERVICE_NAME,
        reflection.SERVICE_NAME,
    )
    reflection.enable_server_reflection(names, server)
    if server.add_insecure_port(cfg.grpc_address) == 0:
        log.error("cannot listen on %s", cfg.grpc_address)
        return 1
    stop = stop_signal()
    with open_session(cfg.bus) as session:
        robots = Robots(session, cfg.teaching.robot_timeout)
        manager = SessionManager(store, robots, translator, knowledge, cfg.teaching)
        learner_pb2_grpc.add_LearnerServicer_to_server(LearnerServicer(manager), server)
        token = session.liveliness().declare_token(
            alive_key("learner", f"{socket.gethostname()}-{os.getpid()}")
        )
        resumed = manager.resume()
        server.start()
        for name in ("", names[0]):
            health_servicer.set(name, health_pb2.HealthCheckResponse.SERVING)
        log.info(
            "serving gRPC on %s (fleet %s, %d sessions resumed)",
            cfg.grpc_address,
            cfg.teaching.fleet,
            resumed,
        )
        stop.wait()
        log.info("stopping")
        health_servicer.enter_graceful_shutdown()
        server.stop(grace=5).wait()
        manager.stop()
        robots.close()
        token.undeclare()
    translator.close()
    knowledge.close()
    store.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
