"""``ling.service.run`` in the test process: the order of start and shutdown, failures to start."""

from __future__ import annotations

import os
import re
import signal
import socket
import threading
import time
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import ClassVar

import grpc
import pytest
import zenoh
from pydantic import Field

from ling.bus import BusConfig, alive_key, ask, metrics_key, open_session
from ling.healthcheck import alive, grpc_problem
from ling.security import pki
from ling.security.principal import current
from ling.service import Parts, StartupError, run
from ling.settings import Address, GrpcServiceSettings, ServiceSettings
from ling.waiting import wait_until
from ling_client import ChannelSettings, open_channel
from ling_tools.launcher import free_port

Env = Callable[..., None]
ECHO = "test.Echo"


class EchoSettings(GrpcServiceSettings):
    SERVICE: ClassVar[str] = "echo"

    grpc_address: Address = Field(default="127.0.0.1:0", description="where gRPC listens")


class QuietSettings(ServiceSettings):
    """A service without gRPC, as the robot adapter is."""

    SERVICE: ClassVar[str] = "quiet"


def add_echo(servicer: Callable[[bytes, grpc.ServicerContext], bytes], server: grpc.Server) -> None:
    handler = grpc.unary_unary_rpc_method_handler(servicer)
    server.add_generic_rpc_handlers((grpc.method_handlers_generic_handler(ECHO, {"Say": handler}),))


def echo(request: bytes, context: grpc.ServicerContext) -> bytes:
    return request


pytestmark = pytest.mark.usefixtures("keep_root_logging")


@pytest.fixture
def bus(ling_env: Env) -> Iterator[zenoh.Session]:
    """The test's session, listening on plain TCP; the service under test connects to it. The
    lifecycle tests run plaintext; the secure tests below give credentials and TLS."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with open_session(BusConfig(listen=(endpoint,)), None) as session:
        ling_env(LING_ZENOH_CONNECT=endpoint, LING_INSECURE="true")
        yield session


class StopWhen(threading.Thread):
    """SIGTERM this process once ``ready()`` holds, or after ``deadline_s`` (then ``late``)."""

    def __init__(self, ready: Callable[[], bool], deadline_s: float = 30.0) -> None:
        super().__init__(daemon=True)
        self.ready, self.deadline_s, self.late = ready, deadline_s, False
        self.start()

    def run(self) -> None:
        self.late = not wait_until(self.ready, self.deadline_s, interval=0.01)
        os.kill(os.getpid(), signal.SIGTERM)


def token_of(service: str) -> str:
    return alive_key(service, f"{socket.gethostname()}-{os.getpid()}")


def test_shutdown_says_not_serving_then_stops_grpc_then_closes_parts_in_reverse(
    ling_env: Env, bus: zenoh.Session
) -> None:
    address = f"127.0.0.1:{free_port()}"
    ling_env(LING_GRPC_ADDRESS=address)
    seen: list[tuple[str, str]] = []

    def said() -> str:
        return grpc_problem(address, ECHO, timeout=2.0) or "SERVING"

    def build(parts: Parts[EchoSettings]) -> None:
        parts.on_close(lambda: seen.append(("first part closed", said())))
        parts.on_close(lambda: seen.append(("second part closed", said())))
        parts.on_stop(lambda: seen.append(("stop hook", said())))
        parts.serve(ECHO, add_echo, echo)

    watcher = StopWhen(lambda: alive(bus, token_of("echo"), 0.5) and said() == "SERVING")
    assert run(EchoSettings, build, "echo", argv=[]) == 0
    watcher.join()
    assert not watcher.late, "the service did not come up"
    assert [event for event, _ in seen] == ["stop hook", "second part closed", "first part closed"]
    assert seen[0][1] == f"{address} says {ECHO} is NOT_SERVING"
    assert "UNAVAILABLE" in seen[1][1] and "UNAVAILABLE" in seen[2][1]


def test_a_service_without_grpc_runs_and_cannot_serve(ling_env: Env, bus: zenoh.Session) -> None:
    closed: list[str] = []

    def build(parts: Parts[QuietSettings]) -> None:
        parts.on_close(lambda: closed.append("part"))

    watcher = StopWhen(lambda: alive(bus, token_of("quiet"), 0.5))
    assert run(QuietSettings, build, "quiet", argv=[]) == 0
    watcher.join()
    assert not watcher.late and closed == ["part"]
    assert not alive(bus, token_of("quiet"), 0.5), "the token outlived the service"

    def serving(parts: Parts[QuietSettings]) -> None:
        parts.on_close(lambda: closed.append("opened before"))
        parts.serve(ECHO, add_echo, echo)

    assert run(QuietSettings, serving, "quiet", argv=[]) == 1
    assert closed == ["part", "opened before"]


def test_a_failure_to_start_is_one_line_and_closes_what_was_opened(
    ling_env: Env, bus: zenoh.Session, capsys: pytest.CaptureFixture[str]
) -> None:
    closed: list[str] = []

    def build(parts: Parts[EchoSettings]) -> None:
        parts.on_close(lambda: closed.append("store"))
        raise StartupError("cannot open the store: connection refused")

    assert run(EchoSettings, build, "echo", argv=[]) == 1
    assert closed == ["store"]
    err = capsys.readouterr().err
    assert "ERROR echo ling.service: cannot start: cannot open the store: connection refused" in err
    said = [line for line in err.splitlines() if "INSECURE" not in line]  # the bus fixture's
    assert len(said) == 1 and "Traceback" not in err

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        address = f"127.0.0.1:{taken.getsockname()[1]}"
        ling_env(LING_GRPC_ADDRESS=address)

        def serving(parts: Parts[EchoSettings]) -> None:
            parts.on_close(lambda: closed.append("servicer's part"))
            parts.serve(ECHO, add_echo, echo)

        assert run(EchoSettings, serving, "echo", argv=[]) == 1
    assert closed == ["store", "servicer's part"]
    assert f"cannot start: cannot listen on {address}" in capsys.readouterr().err


def test_help_and_bad_settings_end_before_anything_starts(
    ling_env: Env, capsys: pytest.CaptureFixture[str]
) -> None:
    def build(parts: Parts[EchoSettings]) -> None:
        raise AssertionError("nothing may start")

    assert run(EchoSettings, build, "``python -m echo``: echoes.", argv=["--help"]) == 0
    shown = capsys.readouterr().out
    assert shown.startswith("``python -m echo``: echoes.") and "`LING_GRPC_ADDRESS`" in shown
    assert run(EchoSettings, build, "echo", argv=["--hlep"]) == 2
    assert "takes no arguments" in capsys.readouterr().err
    ling_env(LING_GRPC_ADDRESS="nowhere")
    assert run(EchoSettings, build, "echo", argv=[]) == 2
    err = capsys.readouterr().err
    assert err == (
        "echo: bad configuration: LING_GRPC_ADDRESS='nowhere': must be host:port "
        "(allowed: host:port)\n"
    )


def test_a_bus_endpoint_in_use_is_one_line_without_zenoh_source_locations(
    ling_env: Env, capsys: pytest.CaptureFixture[str]
) -> None:
    def build(parts: Parts[QuietSettings]) -> None:
        raise AssertionError("no session, no parts")

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        ling_env(LING_ZENOH_LISTEN=f"tcp/127.0.0.1:{taken.getsockname()[1]}", LING_INSECURE="true")
        assert run(QuietSettings, build, "quiet", argv=[]) == 1
    err = "".join(
        line for line in capsys.readouterr().err.splitlines(True) if "INSECURE" not in line
    )
    assert "cannot start: " in err and "Address already in use" in err
    assert err.count("\n") == 1 and ".rs:" not in err


def test_a_secure_service_refuses_plaintext_and_names_its_callers(
    ling_env: Env,
    endpoint: str,
    server_session: zenoh.Session,
    fleet_pki: Path,
    channel: Callable[..., ChannelSettings],
) -> None:
    address = f"127.0.0.1:{free_port()}"
    own = pki.credentials(fleet_pki, "knowledge")  # any service's certificate will do
    ling_env(
        LING_GRPC_ADDRESS=address,
        LING_ZENOH_CONNECT=endpoint,  # the bus over mutual TLS too
        LING_INSECURE="false",
        LING_TLS_CERT=str(own.cert),
        LING_TLS_KEY=str(own.key),
    )
    callers: list[str] = []

    def who(request: bytes, context: grpc.ServicerContext) -> bytes:
        caller = current()
        callers.append(str(caller))
        return request

    def build(parts: Parts[EchoSettings]) -> None:
        parts.serve(ECHO, add_echo, who)

    def call(settings: ChannelSettings) -> bytes:
        with open_channel(address, settings) as link:
            say = link.unary_unary(
                f"/{ECHO}/Say", request_serializer=None, response_deserializer=None
            )
            return bytes(say(b"hi", timeout=5))

    served = threading.Event()

    def calls() -> bool:
        if grpc_problem(
            address, ECHO, timeout=1.0, credentials=pki.credentials(fleet_pki, "operator")
        ):
            return False
        with pytest.raises(grpc.RpcError) as plain:
            call(ChannelSettings(retry=None))
        assert plain.value.code() == grpc.StatusCode.UNAVAILABLE
        with pytest.raises(grpc.RpcError) as anonymous:
            call(channel(retry=None))  # the operator's machine, with no token
        assert anonymous.value.code() == grpc.StatusCode.UNAUTHENTICATED
        assert call(channel("ann")) == b"hi"
        assert call(channel(identity="learner")) == b"hi"
        served.set()
        return True

    watcher = StopWhen(calls)
    assert run(EchoSettings, build, "echo", argv=[]) == 0
    watcher.join()
    assert served.is_set() and callers == ["trainer ann of fleet home", "service learner"]


def test_a_service_without_its_certificate_says_how_to_get_one(
    ling_env: Env, bus: zenoh.Session, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ling_env(LING_INSECURE="false", LING_PKI_DIR=str(tmp_path))
    assert run(EchoSettings, lambda parts: None, "echo", argv=[]) == 1
    err = capsys.readouterr().err
    assert f"cannot read {tmp_path / 'ca.crt'}" in err and "ling certs init" in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_a_full_server_refuses_at_once_and_hung_workers_take_the_token(
    ling_env: Env, bus: zenoh.Session, capsys: pytest.CaptureFixture[str]
) -> None:
    """One unary worker, no stream slots, no queue: while a call holds the worker the next is
    RESOURCE_EXHAUSTED at once, and the worker pool's health check withdraws the token until
    the worker is free again."""
    address = f"127.0.0.1:{free_port()}"
    ling_env(
        LING_GRPC_ADDRESS=address,
        LING_GRPC_WORKERS="1",
        LING_GRPC_STREAMS="0",
        LING_GRPC_QUEUE="0",
        LING_HEALTH_INTERVAL="0.1",
        LING_HEALTH_TIMEOUT="0.5",
    )
    entered, release = threading.Event(), threading.Event()

    def hold(request: bytes, context: grpc.ServicerContext) -> bytes:
        if request == b"hold":
            entered.set()
            release.wait(30)
        return request

    def build(parts: Parts[EchoSettings]) -> None:
        parts.serve(ECHO, add_echo, hold)

    token = token_of("echo")
    refused: list[tuple[grpc.StatusCode, str, float]] = []

    def scenario() -> bool:
        if not alive(bus, token, 0.5) or grpc_problem(address, ECHO, timeout=1.0):
            return False
        with open_channel(address) as link:
            say = link.unary_unary(f"/{ECHO}/Say", None, None)
            held = say.future(b"hold", timeout=30)
            assert entered.wait(10)
            started = time.monotonic()
            with pytest.raises(grpc.RpcError) as full:
                say(b"hi", timeout=10)
            assert isinstance(full.value, grpc.Call)
            refused.append((full.value.code(), full.value.details(), time.monotonic() - started))
            assert wait_until(lambda: not alive(bus, token, 0.3), 10), "the token stayed"
            release.set()
            assert held.result() == b"hold"
            assert wait_until(lambda: alive(bus, token, 0.3), 10), "the token did not return"
            assert say(b"hi", timeout=5) == b"hi"
        return True

    watcher = StopWhen(scenario)
    assert run(EchoSettings, build, "echo", argv=[]) == 0
    watcher.join()
    assert not watcher.late
    ((code, details, seconds),) = refused
    assert code == grpc.StatusCode.RESOURCE_EXHAUSTED and seconds < 2.0
    assert details == "Concurrent RPC limit exceeded!"  # grpc's words: LING_GRPC_QUEUE
    said = [line for line in capsys.readouterr().err.splitlines() if " ling.checks: " in line]
    assert len(said) == 2, said
    assert "health check grpc workers failed: RuntimeError: no gRPC worker took a call" in said[0]
    assert said[1].endswith(
        "INFO echo ling.checks: health check grpc workers passes again; SERVING"
    )


def test_a_bad_tracing_variable_or_a_metrics_port_in_use_stops_the_start(
    ling_env: Env,
    bus: zenoh.Session,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    def build(parts: Parts[QuietSettings]) -> None:
        raise AssertionError("nothing may start")

    monkeypatch.setenv("OTEL_TRACES_EXPORTER", "jaeger")
    assert run(QuietSettings, build, "quiet", argv=[]) == 2
    assert capsys.readouterr().err.endswith(
        "quiet: bad configuration: OTEL_TRACES_EXPORTER: jaeger is not one of otlp, console, none\n"
    )
    monkeypatch.delenv("OTEL_TRACES_EXPORTER")
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        address = f"127.0.0.1:{taken.getsockname()[1]}"
        ling_env(LING_METRICS_ADDRESS=address)
        assert run(QuietSettings, build, "quiet", argv=[]) == 1
    assert f"cannot start: cannot serve metrics on {address}" in capsys.readouterr().err


def test_a_running_service_serves_its_metrics_over_http_and_on_the_bus(
    ling_env: Env, bus: zenoh.Session, capsys: pytest.CaptureFixture[str]
) -> None:
    ling_env(LING_METRICS_ADDRESS="127.0.0.1:0")
    instance = f"{socket.gethostname()}-{os.getpid()}"
    read: dict[str, str] = {}

    def scraped() -> bool:
        said = re.search(r"serving metrics on (\S+)", capsys.readouterr().err)
        if said:
            read["url"] = said[1]
        if "url" not in read or not alive(bus, token_of("quiet"), timeout=0.5):
            return False
        with urllib.request.urlopen(read["url"], timeout=5) as answer:
            read["http"] = answer.read().decode()
        reply = ask(bus, metrics_key("quiet", instance), timeout=5)
        read["bus"] = reply.ok.payload.to_bytes().decode() if reply and reply.ok else ""
        return True

    stopper = StopWhen(scraped)
    assert run(QuietSettings, lambda parts: None, "quiet", argv=[]) == 0
    stopper.join()
    assert not stopper.late
    info = f'ling_service_info{{ling_instance="{instance}",service="quiet",version="unknown"}} 1.0'
    assert info in read["http"] and info in read["bus"]
    assert "process_start_time_seconds" in read["bus"]
