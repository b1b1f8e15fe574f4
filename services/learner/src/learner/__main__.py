"""``python -m learner``: the learner service.

Serves gRPC ``LearnerService`` with health and reflection: teaching sessions, one per robot, acting
on the robots over Zenoh and asking the translator and the knowledge store over gRPC. Every
session is checkpointed after every step and feedback signal; at start the service resumes the
sessions its store marks active.
"""

from __future__ import annotations

import logging
import sys

from learner import metrics
from learner.config import LearnerSettings
from learner.manager import SessionManager
from learner.peers import KnowledgeClient, TranslatorClient
from learner.presence import Presence
from learner.robots import Robots
from learner.servicer import LearnerServicer
from learner.store import open_store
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
    manager = SessionManager(store, robots, translator, knowledge, settings.teaching, presence)
    parts.on_close(manager.stop)
    metrics.SESSIONS.track(manager.statuses, presence.count)
    resumed = manager.resume()
    log.info("teaching fleet %s, %d sessions resumed", settings.fleet, resumed)
    parts.serve(
        SERVICE, learner_pb2_grpc.add_LearnerServiceServicer_to_server, LearnerServicer(manager)
    )


def main() -> int:
    return run(LearnerSettings, build, __doc__ or "")


if __name__ == "__main__":
    sys.exit(main())
