"""``python -m translator``: the translator service.

Loads the checkpoint, or trains the bootstrap model first when there is none (progress is
logged), then serves gRPC ``TranslatorService`` with health and reflection, and the Zenoh
queryable, and learns the pairs the fleet shares, each fetched from the knowledge store first.
"""

from __future__ import annotations

import logging
import sys

import torch

from ling.service import Parts, run
from ling.translator.v1 import translator_pb2, translator_pb2_grpc
from ling_client import ChannelSettings, KnowledgeClient
from translator import bus, metrics
from translator.bootstrap import bootstrap
from translator.config import TranslatorSettings
from translator.engine import Translator
from translator.served import ServedModel
from translator.servicer import TranslatorServicer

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
    served = ServedModel(Translator.load(checkpoint))
    parts.on_close(served.stop)
    metrics.MODEL.track(lambda: served.version)
    log.info("model version %d loaded from %s", served.version, checkpoint)
    # what the fleet shares is learned once fetched from knowledge (bus.confirmed)
    # As the translator itself: it may read every entry, and learns only the shared ones.
    knowledge = KnowledgeClient(
        settings.knowledge_address, ChannelSettings.secured(settings.credentials)
    )
    parts.on_close(knowledge.close)
    parts.on_close(bus.attach(parts.session, served, settings.translator_top_k, knowledge))
    parts.serve(
        SERVICE,
        translator_pb2_grpc.add_TranslatorServiceServicer_to_server,
        TranslatorServicer(served, settings.translator_top_k),
    )


def main() -> int:
    return run(TranslatorSettings, build, __doc__ or "")


if __name__ == "__main__":
    sys.exit(main())
