"""Knowledge and learner on a Redis that wants credentials: an ACL user per service with a
password, then TLS (the server's certificate checked against the fleet's CA, a client
certificate presented), on a redis-server of the test's own on a free loopback port whose
default user is off. A password never shows in a log line, an error or --help; a wrong one
stops the start with one line.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import grpc
import pytest
import redis

from knowledge.entries import Scope, draft, query
from knowledge.redis_store import RedisStore as KnowledgeStore
from knowledge.replica import Replica
from learner.store import RedisStore as LearnerStore
from ling.security import pki
from ling.settings import RedisTarget
from ling.waiting import wait_until
from ling_client import ChannelSettings, KnowledgeClient
from ling_tools.launcher import free_port

from .conftest import start_service, stop_service, wait_serving

pytestmark = pytest.mark.slow
#: The knowledge user's password, and as the URL spells it ('@' quoted).
PASSWORD = "kn0w@ledge-Z"
QUOTED = "kn0w%40ledge-Z"
LEARNER_PASSWORD = "l3arner-Q"
# What each service needs, on its own keys only (docs/deploy.md, Redis).
COMMANDS = "resetchannels -@all +@read +@write +@transaction +@connection -@dangerous"
ACL = f"""\
user default off
user knowledge on >{PASSWORD} ~{{ling:knowledge}}:* {COMMANDS} +@stream +@scripting -@dangerous
user learner on >{LEARNER_PASSWORD} ~{{ling:learner}}:* {COMMANDS} +@scripting -@dangerous
"""


@contextmanager
def redis_server(folder: Path, port_args: Sequence[str], users: str = ACL) -> Iterator[None]:
    """redis-server with the ACL ``users`` (the one above) and no persistence, while the
    context lasts."""
    folder.mkdir(parents=True, exist_ok=True)
    acl = folder / "users.acl"
    acl.write_text(users)
    log = folder / "redis.log"
    command = ["redis-server", "--bind", "127.0.0.1", "--save", "", "--appendonly", "no"]
    command += ["--dir", str(folder), "--aclfile", str(acl), *port_args]
    with log.open("wb") as out:
        process = subprocess.Popen(command, stdout=out, stderr=subprocess.STDOUT)
    try:
        wait_until(lambda: process.poll() is not None or "Ready to accept" in log.read_text(), 10)
        text = log.read_text()
        if "Ready to accept" not in text:
            if "--tls-port" in port_args and "tls" in text.lower():
                pytest.skip(f"this redis-server has no TLS: {text.strip().splitlines()[-1]}")
            pytest.fail(f"redis-server did not start:\n{text}")
        yield
    finally:
        process.terminate()
        process.wait(timeout=10)


@pytest.fixture
def plain(tmp_path: Path) -> Iterator[int]:
    """A password-protected Redis on TCP: its port."""
    port = free_port()
    with redis_server(tmp_path / "redis", ["--port", str(port)]):
        yield port


@pytest.fixture
def tls(tmp_path: Path) -> Iterator[tuple[int, Path]]:
    """A Redis on TLS only that wants a client certificate: its port and the PKI folder."""
    folder = tmp_path / "pki"
    pki.ensure(folder, [pki.REDIS, "knowledge", "learner"])
    server = pki.credentials(folder, "redis")
    port = free_port()
    args = ["--port", "0", "--tls-port", str(port), "--tls-auth-clients", "yes"]
    args += ["--tls-cert-file", str(server.cert), "--tls-key-file", str(server.key)]
    args += ["--tls-ca-cert-file", str(server.ca)]
    with redis_server(tmp_path / "redis", args):
        yield port, folder


def knowledge_url(port: int, scheme: str = "redis", password: str = QUOTED) -> str:
    return f"{scheme}://knowledge:{password}@127.0.0.1:{port}/0"


def use_both(knowledge: RedisTarget, learner: RedisTarget) -> None:
    """Each service's store does its work on this Redis."""
    store = KnowledgeStore(knowledge, "ling:knowledge")
    replica = Replica(store)
    try:
        teaching = draft("go to the fridge", "F fridge", "", "ann", "kuri-1", "home", Scope.FLEET)
        entry, _ = replica.put(teaching)
        replica.confirm(entry.id, "bob", "home")
        (match,) = replica.lookup(query("go to the fridge", "bob", "home", "", 1))
        assert match.entry.id == entry.id and len(match.entry.confirmations) == 1
    finally:
        replica.close()
        store.close()
    sessions = LearnerStore(learner)
    try:
        sessions.put("session", "s1", b"state", active=True)
        assert sessions.active("session") == [b"state"]
        lease = sessions.acquire("kuri-1", "kuri-1-s2", "learner-a", "127.0.0.1:1", 5.0)
        assert lease is not None  # the leases are scripts
        sessions.put("session", "kuri-1-s2", b"fenced", active=True, fence=lease)
        assert sessions.get("session", "kuri-1-s2") == b"fenced"
    finally:
        sessions.close()


def run(module: str, *args: str, **environ: str) -> subprocess.CompletedProcess[str]:
    # Insecure gRPC and Zenoh: these tests are about the way to Redis, not the fleet's TLS.
    return subprocess.run(
        [sys.executable, "-m", module, *args],
        env={"PATH": "/usr/bin:/bin", "LING_PKI_DIR": os.environ["LING_PKI_DIR"], **environ},
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def shown(output: str) -> None:
    """Neither spelling of a password is in ``output``."""
    for secret in (PASSWORD, QUOTED, LEARNER_PASSWORD):
        assert secret not in output, output


def test_each_service_works_as_its_acl_user_and_only_on_its_keys(plain: int) -> None:
    learner = RedisTarget(f"redis://learner:{LEARNER_PASSWORD}@127.0.0.1:{plain}/0")
    use_both(RedisTarget(knowledge_url(plain)), learner)
    with redis.Redis(port=plain) as nobody, pytest.raises(redis.AuthenticationError):
        nobody.ping()  # the default user is off
    with redis.Redis.from_url(learner.url) as client:
        with pytest.raises(redis.exceptions.NoPermissionError):
            client.get("{ling:knowledge}:ids")  # not the learner's keys
        with pytest.raises(redis.exceptions.NoPermissionError):
            client.flushall()


def test_a_wrong_password_stops_the_start_with_one_line(plain: int, tmp_path: Path) -> None:
    wrong = f"redis://knowledge:not-{QUOTED}@127.0.0.1:{plain}/0"
    for module, extra in (
        ("knowledge", {"LING_KNOWLEDGE_DB": str(tmp_path / "k.db")}),
        ("learner", {"LING_LEARNER_DB": str(tmp_path / "l.db")}),
    ):
        done = run(module, LING_REDIS_URL=wrong, **extra)
        failed = [line for line in done.stderr.splitlines() if "cannot start" in line]
        assert done.returncode == 1 and len(failed) == 1, done.stderr
        assert "knowledge:***@127.0.0.1" in failed[0] and "invalid username-password" in failed[0]
        assert "Traceback" not in done.stderr
        shown(done.stdout + done.stderr)


def test_a_password_shows_in_no_log_line_error_or_help(plain: int, tmp_path: Path) -> None:
    bad = run("knowledge", LING_REDIS_URL=f"http://knowledge:{QUOTED}@127.0.0.1:{plain}/0")
    assert bad.returncode == 2 and "knowledge:***@" in bad.stderr, bad.stderr
    not_tls = run("learner", LING_REDIS_URL=knowledge_url(plain), LING_REDIS_CA=__file__)
    assert not_tls.returncode == 2 and "LING_REDIS_CA" in not_tls.stderr, not_tls.stderr
    helped = run("knowledge", "--help", LING_REDIS_URL=knowledge_url(plain))
    assert helped.returncode == 0 and "LING_REDIS_CA" in helped.stdout
    for done in (bad, not_tls, helped):
        shown(done.stdout + done.stderr)
    # a start that works: the log says where the knowledge is, without the password
    address, log = f"127.0.0.1:{free_port()}", tmp_path / "knowledge.log"
    process = start_service(
        "knowledge",
        {
            "LING_PKI_DIR": os.environ["LING_PKI_DIR"],
            "LING_GRPC_ADDRESS": address,
            "LING_REDIS_URL": knowledge_url(plain),
        },
        log,
    )
    try:
        wait_serving(address, process, log, "ling.knowledge.v1.KnowledgeService", deadline_s=30)
    finally:
        stop_service(process)
    text = log.read_text()
    assert f"entries loaded from redis://knowledge:***@127.0.0.1:{plain}/0" in text, text
    shown(text)


def test_tls_checks_the_servers_certificate_and_presents_the_clients(
    tls: tuple[int, Path], tmp_path: Path
) -> None:
    port, folder = tls
    url = knowledge_url(port, "rediss")
    mine = pki.credentials(folder, "knowledge")
    theirs = pki.credentials(folder, "learner")
    learner_url = f"rediss://learner:{LEARNER_PASSWORD}@127.0.0.1:{port}/0"
    use_both(
        RedisTarget(url, mine.ca, mine.cert, mine.key),
        RedisTarget(learner_url, theirs.ca, theirs.cert, theirs.key),
    )
    for refused, why in (
        (RedisTarget(url, None, mine.cert, mine.key), "certificate verify failed"),  # system CAs
        (RedisTarget(url, mine.ca), None),  # no client certificate: the server hangs up
        (RedisTarget(knowledge_url(port)), None),  # plaintext to a TLS port
    ):
        with (
            redis.Redis.from_url(refused.url, **refused.options()) as client,
            pytest.raises(redis.ConnectionError, match=why),
        ):
            client.ping()
    # the service itself, from its settings
    address, log = f"127.0.0.1:{free_port()}", tmp_path / "knowledge.log"
    settings = {
        "LING_PKI_DIR": os.environ["LING_PKI_DIR"],
        "LING_GRPC_ADDRESS": address,
        "LING_REDIS_URL": url,
        "LING_REDIS_CA": str(mine.ca),
        "LING_REDIS_CERT": str(mine.cert),
        "LING_REDIS_KEY": str(mine.key),
    }
    process = start_service("knowledge", settings, log)
    try:
        wait_serving(address, process, log, "ling.knowledge.v1.KnowledgeService", deadline_s=30)
    finally:
        assert stop_service(process) == 0, log.read_text()
    shown(log.read_text())


def test_redis_gone_is_unavailable_in_words(
    tmp_path: Path, channel: Callable[..., ChannelSettings]
) -> None:
    """Redis stops under a running knowledge service: calls end UNAVAILABLE with a reason, the
    change feed says it is out of reach, and no traceback is logged."""
    port = free_port()
    address, log = f"127.0.0.1:{free_port()}", tmp_path / "knowledge.log"
    with redis_server(tmp_path / "redis", ["--port", str(port)]):
        process = start_service(
            "knowledge",
            {"LING_GRPC_ADDRESS": address, "LING_REDIS_URL": knowledge_url(port)},
            log,
        )
        wait_serving(address, process, log, "ling.knowledge.v1.KnowledgeService", deadline_s=30)
    try:
        with KnowledgeClient(address, channel("ann", retry=None)) as client:
            with pytest.raises(grpc.RpcError) as gone:
                list(client.entries())  # List reads the store itself
            error = gone.value
            assert isinstance(error, grpc.Call) and error.code() == grpc.StatusCode.UNAVAILABLE
            assert "Redis cannot be reached" in str(error.details())
        assert wait_until(lambda: "change feed is out of reach" in log.read_text(), 10)
    finally:
        assert stop_service(process) == 0, log.read_text()
    assert "Traceback" not in log.read_text(), log.read_text()


def test_the_learner_moves_its_old_keys_with_both_patterns_and_says_when_it_cannot(
    tmp_path: Path,
) -> None:
    """A Redis a learner of the earlier release wrote (``ling:learner:...``): with the new
    pattern only, the learner stops at the start saying why; with the upgrade's two patterns
    (docs/deploy.md, Upgrading) it moves the keys under the hash tag and goes on."""
    port = free_port()
    admin = "user admin on >4dmin-P ~* &* +@all\n"
    with (
        redis_server(tmp_path / "redis", ["--port", str(port)], ACL + admin),
        redis.Redis(port=port, username="admin", password="4dmin-P") as client,
    ):
        client.set("ling:learner:session:kuri-1-a", b"state")
        learner = f"redis://learner:{LEARNER_PASSWORD}@127.0.0.1:{port}/0"
        done = run("learner", LING_REDIS_URL=learner)
        failed = [line for line in done.stderr.splitlines() if "cannot start" in line]
        assert done.returncode == 1 and len(failed) == 1, done.stderr
        assert "no permissions" in failed[0] and "Traceback" not in done.stderr
        client.acl_setuser("learner", enabled=True, keys=["ling:learner:*"])  # and the old one
        store = LearnerStore(RedisTarget(learner))
        try:
            assert store.get("session", "kuri-1-a") == b"state"
        finally:
            store.close()
        assert client.get("{ling:learner}:schema") == b"2"
