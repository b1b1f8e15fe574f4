"""Translate a command into GLTL formulas with the translator's gRPC API.

export LING_TOKEN="$(ling token issue ann)"
python examples/translate.py --translator 127.0.0.1:50051 "go to the window then the fridge"
"""

from __future__ import annotations

import argparse

from ling.translator.v1 import translator_pb2
from ling_client import TranslatorClient, addresses, trainer_channel


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("command", help="what a trainer would say")
    parser.add_argument("--translator", default=addresses.TRANSLATOR, help="host:port")
    parser.add_argument("--propositions", default="window,fridge,oven,table,charger")
    parser.add_argument("-k", type=int, default=3, help="how many formulas")
    args = parser.parse_args()
    channel = trainer_channel()  # this machine's certificate, as the trainer of LING_TOKEN

    # The client owns one channel (retries on UNAVAILABLE, a 10 s default deadline); `with`
    # closes it. A failed call raises grpc.RpcError, as any gRPC call does.
    with TranslatorClient(args.translator, channel) as translator:
        info = translator.model_info()
        print(
            f"model version {info.version} of checkpoint {info.base}, {info.parameters:,} "
            f"parameters, {info.learned_pairs} pairs learned since"
        )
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
