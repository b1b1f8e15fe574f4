"""Translate latency of the served translator, next to the same model in process.

Loads the bootstrap checkpoint (``make model``) and times ``Translator.translate`` with k = 5
(a beam of 7) on living-room commands four ways: one member of the ensemble alone, the whole
ensemble (what the service runs: the members' weights stacked, ``translator.ensemble``), the
same ensemble with its members stepped one after another (the reference the stacking
replaced), and gRPC ``Translate`` to the service as its own process (``python -m
translator``, over loopback, with its Zenoh session on a local router); with mutual TLS also
over the 348 commands of the natural set (bench/data), long ones among them. The ratios are
against one member in process, so they say what the ensemble and the service add. Also the
parameters and the service's resident memory after the run.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TypeVar

import torch
import zenoh
from latency import row
from natural_commands import DATA, items

from ling.env import environment
from ling.translator.v1 import translator_pb2
from ling_client import ChannelSettings, TranslatorClient
from ling_tools.launcher import FleetPlan, Launcher, Service, free_port, router
from translator.bootstrap import DEFAULT_CHECKPOINT
from translator.engine import Translator
from translator.ensemble import Ensemble, Memory, State

T = TypeVar("T")

PROPOSITIONS = ["window", "fridge", "oven", "table", "charger"]
#: Commands as people say them, long and short (bench/data/README.md), each with its places.
NATURAL = [
    translator_pb2.TranslateRequest(
        text=item.command, propositions=sorted(environment(item.env).propositions), top_k=5
    )
    for item in items(DATA)
]
COMMANDS = [
    "go to the window then the fridge",
    "never touch the oven until you reach the window",
    "go between the kitchen island and the fridge",
    "stay at the charger",
    "visit the oven twice and then rest by the charger",
]


class SteppedInTurn(Ensemble):
    """The reference: each member's own ``Decoder.step`` in turn, their probabilities
    averaged (the arithmetic of ``Ensemble.step`` as the members write it: every step reads
    all their weights, one member's dispatch cost at a time)."""

    @torch.no_grad()
    def step(self, token: torch.Tensor, state: State, memory: Memory) -> tuple[torch.Tensor, State]:
        beams, length = len(token), memory.states.shape[1]
        mask = torch.ones(beams, length, dtype=torch.bool)
        copies = None if memory.copies is None else memory.copies.expand(beams, -1)
        logp, hs, cs = [], [], []
        for i, model in enumerate(self.models):
            logits, (h, c) = model.decoder.step(
                token,
                (state[0][i], state[1][i]),
                memory.states[i].expand(beams, -1, -1),
                memory.keys[i].expand(beams, -1, -1),
                mask,
                copies,
            )
            logp.append(torch.log_softmax(logits, dim=-1))
            hs.append(h)
            cs.append(c)
        mixture = torch.logsumexp(torch.stack(logp), dim=0) - math.log(len(self))
        return mixture, (torch.stack(hs), torch.stack(cs))


def timed(call: Callable[[T], object], rounds: int, inputs: Sequence[T]) -> list[float]:
    """Seconds per call, over ``rounds`` passes of ``inputs``, after one warm-up pass."""
    for given in inputs:
        call(given)
    times = []
    for _ in range(rounds):
        for given in inputs:
            started = time.perf_counter()
            call(given)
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
    alone = timed(lambda text: single.translate(text, PROPOSITIONS, k=5), args.rounds, COMMANDS)
    both = timed(lambda text: ensemble.translate(text, PROPOSITIONS, k=5), args.rounds, COMMANDS)
    in_turn = Translator(ensemble.models, ensemble.source, ensemble.target, ensemble.meta)
    in_turn.ensemble = SteppedInTurn(ensemble.models)
    stepped = timed(lambda text: in_turn.translate(text, PROPOSITIONS, k=5), args.rounds, COMMANDS)

    var = Path("bench/out/translator_service")
    # The plan gives the bus and a development PKI: the secure service's credentials.
    plan = FleetPlan(var=var, zenoh=f"tls/127.0.0.1:{free_port()}")
    plan.prepare()
    served: dict[bool, list[float]] = {}
    with router(plan) as bus:
        for secure in (False, True):
            served[secure], natural, rss = serve_and_time(args, bus, plan, secure, var)
    reference = statistics.median(alone) * 1e3
    reference = statistics.median(alone) * 1e3
    members = len(ensemble.models)
    print(f"checkpoint {args.checkpoint}: {members} members, {ensemble.parameters:,} parameters")
    print("| path | calls | p50 ms | p99 ms | p50 vs one member |")
    print("|---|---:|---:|---:|---:|")
    print(row("in process, one member", alone, reference))
    print(row(f"in process, ensemble of {members}, stacked", both, reference))
    print(row(f"in process, ensemble of {members}, members in turn", stepped, reference))
    print(row("gRPC Translate to the service, plaintext", served[False], reference))
    print(row("gRPC Translate, mutual TLS and a token", served[True], reference))
    print(row(f"the same, the {len(NATURAL)} natural commands", natural, reference))
    tls = statistics.median(served[True]) / statistics.median(served[False])
    print(f"mutual TLS + token vs plaintext, p50: {tls:.3f}x")
    print(
        f"service resident memory after {len(served[True]) + len(natural)} requests: {rss:.0f} MiB"
    )


def serve_and_time(
    args: argparse.Namespace, bus: zenoh.Session, plan: FleetPlan, secure: bool, var: Path
) -> tuple[list[float], list[float], float]:
    """Start the service (secure, or with LING_INSECURE), time Translate through it, stop it;
    the times on the short commands, on the natural set (secure only: two passes) and its
    resident memory."""
    address = f"127.0.0.1:{free_port()}"
    # A plaintext service cannot join the router (mutual TLS): it keeps to a bus of its own.
    bus_env = {"LING_ZENOH_MODE": "client", "LING_ZENOH_CONNECT": plan.zenoh}
    security = (
        {"LING_PKI_DIR": str(plan.pki_dir), **bus_env} if secure else {"LING_INSECURE": "true"}
    )
    launcher = Launcher(var / "logs", bus, plan.credentials() if secure else None)
    service = Service(
        "translator",
        "translator",
        {
            "LING_TRANSLATOR_CHECKPOINT": str(args.checkpoint.resolve()),
            "LING_TRANSLATOR_MODELS": str(var / "learned"),  # none: the checkpoint's model
            "LING_GRPC_ADDRESS": address,
            "LING_LOG_LEVEL": "WARNING",
            **security,
        },
        grpc=address,
    )
    launcher.start(service, timeout=120)
    channel = plan.channel("bench") if secure else ChannelSettings()
    try:
        with TranslatorClient(address, channel) as client:
            short = [
                translator_pb2.TranslateRequest(text=text, propositions=PROPOSITIONS, top_k=5)
                for text in COMMANDS
            ]
            times = timed(client.translate, args.rounds, short)
            natural = timed(client.translate, 2, NATURAL) if secure else []
        return times, natural, resident_mib(launcher.process("translator").pid)
    finally:
        launcher.stop()


if __name__ == "__main__":
    main()
