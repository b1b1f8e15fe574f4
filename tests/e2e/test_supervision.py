"""`ling up` supervises its fleet: a stop signal stops every child, a killed `ling up` takes its
children with it, and a second fleet on the same var directory or ports refuses to start
naming what is in use. (A second learner on the same store is a replica: test_learner_failover.)"""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator
from pathlib import Path

import pytest

from ling.waiting import wait_until
from ling_tools.launcher import free_port

from .ling_up import Up

pytestmark = pytest.mark.slow
SERVICES = ("learner", "robot-adapter/kuri-5", "translator", "knowledge")


class Plan:
    """A one-robot fleet's command line and environment, on ports of its own."""

    def __init__(self, var: Path, model: Path) -> None:
        self.var = var
        self.ports = [free_port() for _ in range(3)]
        self.zenoh = f"tls/127.0.0.1:{free_port()}"
        self.environ = {**os.environ, "LING_TRANSLATOR_CHECKPOINT": str(model)}

    def args(self, var: Path | None = None, ports: list[int] | None = None) -> list[str]:
        return [
            *("--body", "grid", "--robots", "kuri-5", "--var", str(var or self.var)),
            *("--zenoh", self.zenoh if ports is None else f"tls/127.0.0.1:{free_port()}"),
            *("--ports", ",".join(map(str, ports or self.ports))),
        ]


@pytest.fixture
def plan(tiny_model: Path, tmp_path: Path) -> Plan:
    return Plan(tmp_path / "var", tiny_model)


@pytest.fixture
def fleet(plan: Plan) -> Iterator[Up]:
    """`ling up`, running; killed at the end if a test left it running."""
    up = Up(plan.args(), plan.environ)
    try:
        up.wait_for("every service is up", timeout=180)
        yield up
    finally:
        if up.process.poll() is None:
            up.process.kill()
            up.process.wait()


def children(pid: int) -> dict[int, str]:
    """The processes ``pid`` started, by pid: their command lines."""
    found = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        for child in (task / "children").read_text().split():
            found[int(child)] = Path(f"/proc/{child}/cmdline").read_text().replace("\0", " ")
    return found


def running(pid: int) -> bool:
    """Whether ``pid`` is a process that has not ended (a zombie has)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def services(up: Up) -> dict[int, str]:
    found = children(up.process.pid)
    assert len(found) == len(SERVICES), found  # one process per service, nothing else
    return found


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_a_stop_signal_stops_every_service_in_order(fleet: Up, signum: signal.Signals) -> None:
    pids = services(fleet)
    fleet.process.send_signal(signum)
    assert fleet.process.wait(timeout=90) == 0, fleet.output
    out = fleet.output
    assert f"stopping ({signum.name})" in out, out
    for name in SERVICES:
        assert f"{name} exited with 0" in out, out
    assert out.index("learner exited") < out.index("knowledge exited")  # newest first
    assert not [pid for pid in pids if running(pid)], pids


def test_a_second_fleet_refuses_and_a_killed_fleet_takes_its_services(
    fleet: Up, plan: Plan, tmp_path: Path
) -> None:
    pids = services(fleet)

    def refused(args: list[str]) -> str:
        second = Up(args, plan.environ)
        assert second.process.wait(timeout=60) != 0
        lines = second.output.splitlines()
        assert len(lines) == 1, lines  # one line, no traceback
        return lines[0]

    same_var = refused(plan.args(ports=[free_port() for _ in range(3)]))
    assert "in use by a running fleet" in same_var and f"pid {fleet.process.pid}" in same_var
    same_ports = refused(plan.args(var=tmp_path / "other"))
    assert f"127.0.0.1:{plan.ports[1]} (knowledge's gRPC) is in use" in same_ports
    assert not (tmp_path / "other" / "pki").exists()  # refused before anything was made

    fleet.process.kill()  # kill -9: nobody is left to stop the services in order
    fleet.process.wait()
    assert wait_until(lambda: not any(running(pid) for pid in pids), timeout=10), [
        pid for pid in pids if running(pid)
    ]
