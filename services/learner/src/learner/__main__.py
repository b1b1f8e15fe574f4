"""``python -m learner``: the learner service.

Serves gRPC ``LearnerService`` with health and reflection: teaching sessions, one per robot, acting
on the robots over Zenoh and asking the translator and the knowledge store over gRPC. Every
session is checkpointed after every step and feedback signal; any number of learners may share
one store, each driving the sessions whose robots it holds a lease on and taking up those of a
learner that stops (``learner.manager``), and passing calls to the one that drives a session
(``learner.forwarding``).
"""

from __future__ import annotations

import logging
import sys
from dataclasses import replace

from learner import metrics
from learner.config import LearnerSettings
from learner.forwarding import Forwarder
from learner.manager import SessionManager
from learner.peers import KnowledgeClient, TranslatorClient
from learner.presence import Presence
from learner.robots import Robots
from learner.servicer import LearnerServicer
from learner.store import open_store
from learner.strands import Pool
from ling.learner.v1 import learner_pb2, learner_pb2_grpc
from ling.service import Parts, StartupError, run
from ling.settings import redacted
from ling_client import ChannelSettings

log = logging.getLogger(__name__)
SERVICE = learner_pb2.DESCRIPTOR.services_by_name["LearnerService"].full_name


def build(parts: Parts[LearnerSettings]) -> None:
    settings = parts.settings
    where = settings.redis.where if settings.redis else str(settings.learner_db)
    try:
        store = open_store(settings.redis, settings.learner_redis_prefix, settings.learner_db)
    except Exception as exc:  # any failure to reach the store stops the start: a wrong password
        raise StartupError(f"cannot open the session store {where}: {redacted(str(exc))}") from exc
    parts.on_close(store.close)
    parts.check("store", store.ping)
    channel = ChannelSettings.secured(settings.credentials)  # calls as the learner itself
    translator = TranslatorClient(settings.translator_address, channel)
    parts.on_close(translator.close)
    knowledge = KnowledgeClient(settings.knowledge_address, channel)
    parts.on_close(knowledge.close)
    robots = Robots(parts.session, settings.robot_timeout)
    parts.on_close(robots.close)
    presence = Presence()
    presence.follow(parts.session)
    parts.on_close(presence.close)
    pool = Pool(settings.learner_workers)
    leasing = settings.leasing  # once: this process's name as a lease holder
    manager = SessionManager(
        store, robots, translator, knowledge, settings.teaching, presence, leasing, pool
    )
    parts.on_close(manager.stop)
    # to another learner, wherever it runs: its certificate names the service, not its address
    forwarder = Forwarder(manager, replace(channel, server_name=settings.identity))
    parts.on_close(forwarder.close)
    metrics.SESSIONS.track(manager.statuses, presence.count)
    resumed = manager.resume()
    log.info(
        "teaching fleet %s as %s, %d sessions taken up",
        settings.fleet,
        leasing.address,
        resumed,
    )
    servicer = LearnerServicer(manager, forwarder)
    parts.serve(SERVICE, learner_pb2_grpc.add_LearnerServiceServicer_to_server, servicer)


def main() -> int:
    return run(LearnerSettings, build, __doc__ or "")


if __name__ == "__main__":
    sys.exit(main())
