"""``python -m translator``: the translator service.

Loads the newest version it saved of the checkpoint, else the checkpoint, trained first when
there is none (progress is logged); then serves gRPC ``TranslatorService`` with health and
reflection, and the Zenoh queryable, and learns the pairs the fleet shares, each fetched from
the knowledge store first: those it missed while down at start (``replay``), then as they come.
Each version it learns is saved (``shelf``).
"""

from __future__ import annotations

import logging
import sys

import torch

from ling.service import Parts, run
from ling.translator.v1 import translator_pb2, translator_pb2_grpc
from ling_client import ChannelSettings, KnowledgeClient
from translator import bus, metrics, replay
from translator.bootstrap import bootstrap
from translator.config import TranslatorSettings
from translator.served import ServedModel
from translator.servicer import TranslatorServicer
from translator.shelf import served_from

log = logging.getLogger(__name__)
SERVICE = translator_pb2.DESCRIPTOR.services_by_name["TranslatorService"].full_name


def build(parts: Parts[TranslatorSettings]) -> None:
    settings = parts.settings
    # One torch thread per request: the matrices are small, and a second intra-op thread only
    # contends with gRPC, Zenoh and the other requests (bench/translator_service.py).
    torch.set_num_threads(1)
    checkpoint = settings.translator_checkpoint
    if not checkpoint.exists():
        log.info("no model at %s: training the bootstrap model first", checkpoint)
        bootstrap(checkpoint, progress=log.info)
    model, shelf = served_from(checkpoint, settings.translator_models)
    served = ServedModel(model, on_learned=shelf.save)
    parts.on_close(served.stop)
    metrics.MODEL.track(lambda: (served.version, str(served.current.meta.get("base", ""))))
    log.info(
        "serving version %d of %s (%d pairs learned since)",
        served.version,
        checkpoint,
        len(model.learned),
    )
    # As the translator itself: it may read every entry, and learns only the shared ones,
    # those it missed while down first (replay), then each the bus announces.
    knowledge = KnowledgeClient(
        settings.knowledge_address, ChannelSettings.secured(settings.credentials)
    )
    parts.on_close(knowledge.close)
    parts.on_close(bus.attach(parts.session, served, settings.translator_top_k, knowledge))
    parts.on_close(replay.start(knowledge, served))  # after the bus: no change falls between
    parts.serve(
        SERVICE,
        translator_pb2_grpc.add_TranslatorServiceServicer_to_server,
        TranslatorServicer(served, settings.translator_top_k),
    )


def main() -> int:
    return run(TranslatorSettings, build, __doc__ or "")


if __name__ == "__main__":
    sys.exit(main())
