"""``python -m translator``: the translator service (configuration: ``config.py``).

Loads the checkpoint, or trains the bootstrap model first when there is none (progress is
logged), then serves gRPC ``TranslatorService`` with health and reflection, and the Zenoh queryable.
"""

from __future__ import annotations

import logging
import os
import socket
import sys

import torch

from ling.bus import open_session
from ling.service import GrpcServer, configure, stop_signal
from ling.translator.v1 import translator_pb2, translator_pb2_grpc
from translator import bus, config
from translator.bootstrap import bootstrap
from translator.config import Config
from translator.engine import Translator
from translator.served import ServedModel
from translator.servicer import TranslatorServicer

log = logging.getLogger("translator")


def main() -> int:
    cfg = configure(
        "translator", __doc__ or "", config.__doc__ or "", Config.from_env, lambda c: c.log_level
    )
    if isinstance(cfg, int):
        return cfg
    # One torch thread per request: the matrices are small, and a second intra-op thread only
    # contends with gRPC, Zenoh and the other requests (bench/translator_service.py).
    torch.set_num_threads(1)
    if not cfg.checkpoint.exists():
        log.info("no model at %s: training the bootstrap model first", cfg.checkpoint)
        bootstrap(cfg.checkpoint, quiet=False)
    served = ServedModel(Translator.load(cfg.checkpoint))
    log.info("model version %d loaded from %s", served.version, cfg.checkpoint)

    grpc = GrpcServer(
        translator_pb2.DESCRIPTOR.services_by_name["TranslatorService"].full_name, cfg.grpc_address
    )
    translator_pb2_grpc.add_TranslatorServiceServicer_to_server(
        TranslatorServicer(served, cfg.top_k), grpc.server
    )
    stop = stop_signal()
    with open_session(cfg.bus) as session:
        detach = bus.attach(session, served, cfg.top_k, f"{socket.gethostname()}-{os.getpid()}")
        try:
            grpc.start()
        except OSError as exc:
            log.error("%s", exc)
            detach()
            served.stop()
            return 1
        log.info("serving gRPC on %s", cfg.grpc_address)
        stop.wait()
        log.info("stopping")
        grpc.stop()
        detach()
    served.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
