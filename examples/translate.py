"""Translate a command into GLTL formulas with the translator's gRPC API.

export LING_TOKEN="$(ling token issue ann)"
python examples/translate.py --translator 127.0.0.1:50051 "go to the window then the fridge"
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from ling.security import pki
from ling.translator.v1 import translator_pb2
from ling_client import ChannelSettings, TranslatorClient, addresses


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("command", help="what a trainer would say")
    parser.add_argument("--translator", default=addresses.TRANSLATOR, help="host:port")
    parser.add_argument("--propositions", default="window,fridge,oven,table,charger")
    parser.add_argument("-k", type=int, default=3, help="how many formulas")
    parser.add_argument(
        "--pki",
        type=Path,
        default=Path(os.environ.get("LING_PKI_DIR", "var/pki")),
        help="the fleet's certificates: this machine's is operator.crt (ling certs init)",
    )
    parser.add_argument(
        "--token", default=os.environ.get("LING_TOKEN"), help="your token (ling token issue)"
    )
    args = parser.parse_args()
    # Mutual TLS with this machine's certificate; every call as the trainer of the token.
    channel = ChannelSettings.secured(pki.credentials(args.pki, "operator"), args.token)

    # The client owns one channel (retries on UNAVAILABLE, a 10 s default deadline); `with`
    # closes it. A failed call raises grpc.RpcError, as any gRPC call does.
    with TranslatorClient(args.translator, channel) as translator:
        info = translator.model_info()
        print(f"model version {info.version}, {info.parameters:,} parameters")
        reply = translator.translate(
            translator_pb2.TranslateRequest(
                text=args.command, propositions=args.propositions.split(","), top_k=args.k
            )
        )
    # The kind says whether the text was praise, blame or an instruction; the candidates are
    # formulas, likeliest first, with their log-probabilities under the model.
    print("kind:", translator_pb2.UtteranceKind.Name(reply.kind))
    for candidate in reply.candidates:
        print(f"{candidate.log_probability:8.3f}  {candidate.formula}")


if __name__ == "__main__":
    main()
