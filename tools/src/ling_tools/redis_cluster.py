"""A Redis Cluster on loopback, from Debian's redis-server: three masters (no replicas), each in
a folder of its own, created with ``redis-cli --cluster create`` and up once every node says
``cluster_state:ok``. For the tests and benchmarks that must run against a real cluster, as a
fleet's stores do in production (docs/deploy.md, Redis).

  python -m ling_tools.redis_cluster DIR     a cluster until Ctrl-C; prints its URL

Each node's cluster bus port is picked free as its client port is (Redis's default, the port
plus 10000, may lie in the kernel's ephemeral range).
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import redis

from ling.waiting import wait_until
from ling_tools.launcher import free_port, signal_group

MASTERS = 3
READY_S = 30.0


class ClusterError(RuntimeError):
    pass


def _node(folder: Path, port: int, bus: int) -> subprocess.Popen[bytes]:
    folder.mkdir(parents=True, exist_ok=True)
    command = ["redis-server", "--bind", "127.0.0.1", "--port", str(port)]
    command += ["--cluster-enabled", "yes", "--cluster-port", str(bus)]
    command += ["--cluster-config-file", str(folder / "nodes.conf"), "--dir", str(folder)]
    command += ["--save", "", "--appendonly", "no"]
    with (folder / "redis.log").open("wb") as out:
        return subprocess.Popen(
            command, stdout=out, stderr=subprocess.STDOUT, start_new_session=True
        )


def _answers(port: int) -> bool:
    with contextlib.suppress(redis.RedisError), redis.Redis(port=port) as client:
        return bool(client.ping())
    return False


def _ok(port: int) -> bool:
    with contextlib.suppress(redis.RedisError), redis.Redis(port=port) as client:
        return bool(client.cluster("INFO").get("cluster_state") == "ok")
    return False


@contextlib.contextmanager
def cluster(folder: Path, masters: int = MASTERS) -> Iterator[str]:
    """A cluster of ``masters`` while the context lasts; its URL (any node's: a cluster client
    finds the others). ClusterError, with the nodes' logs, when it does not come up."""
    ports = [(free_port(), free_port()) for _ in range(masters)]
    nodes = [_node(folder / f"node-{n}", port, bus) for n, (port, bus) in enumerate(ports)]
    try:
        if not wait_until(lambda: all(_answers(port) for port, _ in ports), READY_S):
            raise ClusterError("the nodes did not start:\n" + _logs(folder))
        nodes_of = [f"127.0.0.1:{port}" for port, _ in ports]
        created = subprocess.run(
            [
                "redis-cli",
                "--cluster",
                "create",
                *nodes_of,
                "--cluster-replicas",
                "0",
                "--cluster-yes",
            ],
            capture_output=True,
            text=True,
            timeout=READY_S,
        )
        if created.returncode != 0:
            raise ClusterError(f"redis-cli --cluster create: {created.stdout}{created.stderr}")
        if not wait_until(lambda: all(_ok(port) for port, _ in ports), READY_S):
            raise ClusterError("the cluster did not come up:\n" + _logs(folder))
        yield f"redis://127.0.0.1:{ports[0][0]}/0"
    finally:
        for node in nodes:
            signal_group(node, signal.SIGTERM)
        for node in nodes:
            try:
                node.wait(timeout=10)
            except subprocess.TimeoutExpired:
                signal_group(node, signal.SIGKILL)
                node.wait()


def _logs(folder: Path) -> str:
    return "\n".join(
        f"{log.parent.name}: {log.read_text(errors='replace')[-500:]}"
        for log in sorted(folder.glob("node-*/redis.log"))
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m ling_tools.redis_cluster",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("directory", type=Path, help="where the nodes keep their files")
    parser.add_argument("--masters", type=int, default=MASTERS, help="default %(default)s")
    args = parser.parse_args(argv)
    stop = threading.Event()
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: stop.set())
    try:
        with cluster(args.directory, args.masters) as url:
            print(f"{url} (LING_REDIS_CLUSTER=true); Ctrl-C stops it", flush=True)
            stop.wait()
    except ClusterError as exc:
        print(f"ling_tools.redis_cluster: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
