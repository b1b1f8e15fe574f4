"""Knowledge Lookup latency with many entries, on SQLite and Redis, next to a plain linear scan.

For each backend: put N synthetic teachings through the store (puts/s), load a replica from it
(its index), then time Lookup three ways: the index alone, the replica (index + counting the
uses in the store) and over gRPC to an in-process server; and, side by side, the same lookups
as a plain Python linear scan computing the same scores (``knowledge.reference``), with the
ratio of the medians and how many answers agree. Redis must run on 127.0.0.1:6379 (keys under a
fresh prefix, deleted afterwards). ``--entries 300`` for a quick run.
"""

from __future__ import annotations

import argparse
import os
import platform
import random
import resource
import statistics
import tempfile
import time
import uuid
from collections.abc import Callable, Iterator
from concurrent import futures
from contextlib import contextmanager
from pathlib import Path

import grpc

from knowledge.entries import Draft, Query, Scope, draft, entry_id, query
from knowledge.redis_store import RedisStore
from knowledge.reference import LinearScan
from knowledge.replica import Replica
from knowledge.servicer import KnowledgeServicer
from knowledge.sqlite_store import SqliteStore
from knowledge.store import Store
from ling.knowledge.v1 import knowledge_pb2, knowledge_pb2_grpc
from ling.settings import RedisTarget
from ling.status import ErrorInterceptor
from ling.storage import delete_tagged
from ling_client import KnowledgeClient

REDIS_URL = "redis://127.0.0.1:6379/0"
PLACES = {
    "fridge": ["the fridge", "the refrigerator", "the kitchen"],
    "window": ["the window", "the big window"],
    "oven": ["the oven", "the stove"],
    "table": ["the table", "the kitchen island", "the dining table"],
    "charger": ["the charger", "your dock", "the charging station"],
}
CLAUSES = [  # (phrasings, formula of one place)
    (["go to", "visit", "walk to", "head to", "drive over to", "find"], "F {}"),
    (["stay away from", "avoid", "never touch", "keep clear of"], "G !{}"),
    (["patrol", "keep checking", "keep visiting"], "G F {}"),
    (["wait by", "park at", "stay at"], "F G {}"),
]
TAILS = ["", "", "", " please", " now", " quickly", " carefully", " twice", " for me"]


def teaching_text(rng: random.Random) -> tuple[str, str]:
    """A command of one or two clauses with its formula; rare words widen the vocabulary."""
    parts, formulas = [], []
    for _ in range(rng.choice([1, 1, 2])):
        phrasings, shape = rng.choice(CLAUSES)
        place = rng.choice(list(PLACES))
        parts.append(f"{rng.choice(phrasings)} {rng.choice(PLACES[place])}")
        formulas.append(shape.format(place))
    command = " then ".join(parts) + rng.choice(TAILS)
    if rng.random() < 0.5:
        command += f" w{rng.randrange(20_000)}"
    formula = formulas[0] if len(formulas) == 1 else f"({formulas[0]}) & ({formulas[1]})"
    return command, formula


def teachings(n: int, seed: int) -> list[Draft]:
    rng = random.Random(seed)
    out = []
    for _ in range(n):
        command, formula = teaching_text(rng)
        shared = rng.random() < 0.3
        out.append(
            draft(
                command,
                formula,
                rng.choice(["living_room", "grid5"]),
                f"trainer{rng.randrange(2_000)}",
                f"kuri-{rng.randrange(500)}",
                f"fleet{rng.randrange(20)}",
                Scope.FLEET if shared else Scope.PRIVATE,
            )
        )
    return out


def queries(n: int, seed: int) -> list[Query]:
    rng = random.Random(seed)
    return [
        query(
            teaching_text(rng)[0],
            f"trainer{rng.randrange(2_000)}",
            f"fleet{rng.randrange(20)}",
            rng.choice(["", "", "living_room"]),
            5,
        )
        for _ in range(n)
    ]


def latencies_ms(asked: list[Query], run: Callable[[Query], object]) -> list[float]:
    times = []
    for q in asked:
        start = time.perf_counter()
        run(q)
        times.append((time.perf_counter() - start) * 1e3)
    return times


def p(times: list[float], q: float) -> float:
    return (
        statistics.quantiles(times, n=100, method="inclusive")[int(q) - 1]
        if len(times) > 1
        else times[0]
    )


@contextmanager
def backend(name: str) -> Iterator[Store]:
    if name == "sqlite":
        with tempfile.TemporaryDirectory() as folder:
            store: Store = SqliteStore(Path(folder) / "knowledge.db")
            yield store
            store.close()
        return
    prefix = f"bench:knowledge:{uuid.uuid4().hex}"
    store = RedisStore(RedisTarget(REDIS_URL), prefix)
    try:
        yield store
    finally:
        store.close()
        delete_tagged(RedisTarget(REDIS_URL), prefix)


def grpc_lookup(replica: Replica) -> tuple[Callable[[Query], object], Callable[[], None]]:
    # As the service's server: its error interceptor wraps every call.
    server = grpc.server(
        futures.ThreadPoolExecutor(max_workers=4), interceptors=[ErrorInterceptor()]
    )
    knowledge_pb2_grpc.add_KnowledgeServiceServicer_to_server(KnowledgeServicer(replica, 1), server)
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    client = KnowledgeClient(f"127.0.0.1:{port}")

    def lookup(q: Query) -> object:
        return client.lookup(
            knowledge_pb2.LookupRequest(
                command=q.command,
                trainer=q.trainer,
                fleet=q.fleet,
                environment=q.environment,
                k=q.k,
            )
        )

    def stop() -> None:
        client.close()
        server.stop(grace=None).wait()

    return lookup, stop


def measure(
    name: str, drafts: list[Draft], asked: list[Query], reference_n: int
) -> dict[str, float]:
    with backend(name) as store:
        start = time.perf_counter()
        for d in drafts:
            store.put(d)
        puts = len(drafts) / (time.perf_counter() - start)
        start = time.perf_counter()
        replica = Replica(store)
        load = time.perf_counter() - start
        try:
            lookup, stop = grpc_lookup(replica)
            for q in asked[:20]:  # warm up: first matrices, first connection
                lookup(q)
            index = latencies_ms(asked, replica.index.lookup)
            counted = latencies_ms(asked, replica.lookup)
            remote = latencies_ms(asked, lookup)
            stop()
            scan = LinearScan(store.entries())
            few = asked[:reference_n]
            linear = latencies_ms(few, scan.lookup)
            agree = sum(
                [m.entry.id for m in replica.index.lookup(q)]
                == [m.entry.id for m in scan.lookup(q)]
                for q in few
            )
        finally:
            replica.close()
    return {
        "puts": puts,
        "load": load,
        "index50": p(index, 50),
        "index99": p(index, 99),
        "counted50": p(counted, 50),
        "counted99": p(counted, 99),
        "grpc50": p(remote, 50),
        "grpc99": p(remote, 99),
        "linear50": p(linear, 50),
        "agree": agree,
        "compared": len(few),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--entries", type=int, default=100_000, help="entries to put")
    parser.add_argument("--queries", type=int, default=500, help="lookups timed per way")
    parser.add_argument("--reference", type=int, default=30, help="lookups by linear scan")
    parser.add_argument("--backends", default="sqlite,redis", help="comma-separated")
    args = parser.parse_args()
    drafts, asked = teachings(args.entries, 1), queries(args.queries, 2)
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}; {args.entries:,} puts, "
        f"{len({entry_id(d) for d in drafts}):,} distinct entries, k = 5"
    )
    header = (
        f"{'backend':<8} {'puts/s':>8} {'load s':>7} {'index p50':>10} {'p99':>6} "
        f"{'replica p50':>12} {'p99':>6} {'gRPC p50':>9} {'p99':>6} {'linear p50':>11} "
        f"{'ratio':>7} {'agree':>7}"
    )
    print(header + "\n" + "-" * len(header) + "   (latencies in ms)")
    for name in args.backends.split(","):
        m = measure(name, drafts, asked, min(args.reference, args.queries))
        print(
            f"{name:<8} {m['puts']:>8,.0f} {m['load']:>7.2f} {m['index50']:>10.2f} "
            f"{m['index99']:>6.2f} {m['counted50']:>12.2f} {m['counted99']:>6.2f} "
            f"{m['grpc50']:>9.2f} {m['grpc99']:>6.2f} {m['linear50']:>11.1f} "
            f"{m['linear50'] / m['index50']:>6.1f}x {m['agree']:>3.0f}/{m['compared']:<3.0f}"
        )
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory of the whole run: {rss:,.0f} MiB")


if __name__ == "__main__":
    main()
