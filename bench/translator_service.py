"""Translate latency of the served translator, next to the same model in process.

Loads the bootstrap checkpoint (``make model``) and times ``Translator.translate`` with k = 5
(a beam of 7) on living-room commands three ways: one member of the ensemble alone, the
whole ensemble (what the service runs), and gRPC ``Translate`` to the service as its own
process (``python -m translator``, over loopback, with its Zenoh session on a local router).
The ratios are against one member in process, so they say what the ensemble and the service
add. Also the parameters and the service's resident memory after the run.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import grpc
import torch
from latency import row

from ling.launcher import Launcher, Service, free_port, router
from ling.v1 import translator_pb2, translator_pb2_grpc
from translator.bootstrap import DEFAULT_CHECKPOINT
from translator.engine import Translator

PROPOSITIONS = ["window", "fridge", "oven", "table", "charger"]
COMMANDS = [
    "go to the window then the fridge",
    "never touch the oven until you reach the window",
    "go between the kitchen island and the fridge",
    "stay at the charger",
    "visit the oven twice and then rest by the charger",
]


def timed(call: Callable[[str], object], rounds: int) -> list[float]:
    """Seconds per call, over ``rounds`` passes of the commands, after one warm-up pass."""
    for text in COMMANDS:
        call(text)
    times = []
    for _ in range(rounds):
        for text in COMMANDS:
            started = time.perf_counter()
            call(text)
            times.append(time.perf_counter() - started)
    return times


def resident_mib(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"no VmRSS for process {pid}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, default=DEFAULT_CHECKPOINT)
    parser.add_argument("--rounds", type=int, default=40, help="passes over the commands")
    args = parser.parse_args()
    if not args.checkpoint.exists():
        sys.exit(f"no model at {args.checkpoint}: train it first with `make model`")
    torch.set_num_threads(1)  # as the service
    ensemble = Translator.load(args.checkpoint)
    single = Translator(ensemble.models[:1], ensemble.source, ensemble.target, ensemble.meta)
    alone = timed(lambda text: single.translate(text, PROPOSITIONS, k=5), args.rounds)
    both = timed(lambda text: ensemble.translate(text, PROPOSITIONS, k=5), args.rounds)

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    address = f"127.0.0.1:{free_port()}"
    var = Path("bench/out/translator_service")
    with router(endpoint) as bus:
        launcher = Launcher(var / "logs", bus)
        service = Service(
            "translator",
            "translator",
            {
                "LING_TRANSLATOR_CHECKPOINT": str(args.checkpoint.resolve()),
                "LING_GRPC_ADDRESS": address,
                "LING_ZENOH_CONNECT": endpoint,
                "LING_LOG_LEVEL": "WARNING",
            },
            grpc=address,
        )
        launcher.start(service, timeout=120)
        try:
            with grpc.insecure_channel(address) as channel:
                stub = translator_pb2_grpc.TranslatorStub(channel)

                def translate(text: str) -> object:
                    request = translator_pb2.TranslateRequest(
                        text=text, propositions=PROPOSITIONS, top_k=5
                    )
                    return stub.Translate(request, timeout=10)

                served = timed(translate, args.rounds)
            rss = resident_mib(launcher.process("translator").pid)
        finally:
            launcher.stop()
    reference = statistics.median(alone) * 1e3
    members = len(ensemble.models)
    print(f"checkpoint {args.checkpoint}: {members} members, {ensemble.parameters:,} parameters")
    print("| path | calls | p50 ms | p99 ms | p50 vs one member |")
    print("|---|---:|---:|---:|---:|")
    print(row("in process, one member", alone, reference))
    print(row(f"in process, ensemble of {members}", both, reference))
    print(row("gRPC Translate to the service", served, reference))
    print(f"service resident memory after {len(served)} requests: {rss:.0f} MiB")


if __name__ == "__main__":
    main()
