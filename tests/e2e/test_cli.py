"""The operator's command line against a fleet that `ling up` started: every command once,
then what `ling status` and `ling top` read from the fleet's metrics (one fleet for them all)."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from ling.bus import BusConfig, open_session
from ling.healthcheck import grpc_problem
from ling.waiting import poll
from ling_tools.launcher import free_port

from .ling_up import Up

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def up(tiny_model: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, str]]:
    tmp_path = tmp_path_factory.mktemp("up")
    ports = [free_port() for _ in range(3)]
    zenoh = f"tls/127.0.0.1:{free_port()}"
    environ = {**os.environ, "LING_TRANSLATOR_CHECKPOINT": str(tiny_model)}
    fleet = Up(
        [
            "--body",
            "grid",
            "--robots",
            "kuri-5",
            "--var",
            str(tmp_path),
            "--zenoh",
            zenoh,
            "--ports",
            ",".join(map(str, ports)),
        ],
        environ,
    )
    try:
        fleet.wait_for("every service is up", timeout=120)
        environ["LING_PKI_DIR"] = str(tmp_path / "pki")  # ling up made it, and says so
        assert f"LING_PKI_DIR={tmp_path / 'pki'}" in "".join(fleet.lines)
        environ["LING_TOKEN"] = ling(environ, "token", "issue", "cat").strip()
        yield {
            **environ,
            "LING_TRANSLATOR_ADDRESS": f"127.0.0.1:{ports[0]}",
            "LING_KNOWLEDGE_ADDRESS": f"127.0.0.1:{ports[1]}",
            "LING_LEARNER_ADDRESS": f"127.0.0.1:{ports[2]}",
            "LING_ZENOH_CONNECT": zenoh,
        }
    finally:
        fleet.process.send_signal(signal.SIGINT)  # Ctrl-C
        assert fleet.process.wait(timeout=60) == 0, "".join(fleet.lines)
        out = "".join(fleet.lines)
        for name in ("learner", "robot-adapter/kuri-5", "translator", "knowledge"):
            assert f"{name} exited with 0" in out, out


def ling(environ: dict[str, str], *args: str, code: int = 0) -> str:
    done = subprocess.run(
        [sys.executable, "-m", "ling_tools.cli", *args],
        env=environ,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == code, done.stdout + done.stderr
    return done.stdout + done.stderr


def test_every_command_against_a_running_fleet(up: dict[str, str]) -> None:
    status = ling(up, "status")
    assert "robot-adapter/kuri-5" in status and "DOWN" not in status
    for name in ("TRANSLATOR", "KNOWLEDGE", "LEARNER"):  # every port ling up opens
        refused = grpc_problem(up[f"LING_{name}_ADDRESS"], timeout=2.0)  # plaintext
        assert refused is not None and "UNAVAILABLE" in refused, refused
    plain = up["LING_ZENOH_CONNECT"].replace("tls/", "tcp/", 1)
    with pytest.raises(zenoh.ZError):  # a plain-TCP Zenoh client cannot join the router
        open_session(BusConfig(mode="client", connect=(plain,)), None).close()
    started = ling(up, "teach", "kuri-5", "go to the fridge", "--share", "--step-seconds", "0.2")
    assert "session kuri-5-" in started and "'go to the fridge'" in started
    assert "1 feedback signals" in ling(up, "good", "kuri-5")
    assert "2 feedback signals" in ling(up, "say", "kuri-5", "no!")
    assert "at (3, 0)" in ling(up, "replace", "kuri-5", "3", "0")
    watch = subprocess.Popen(
        [sys.executable, "-m", "ling_tools.cli", "watch", "kuri-5", "--plain"],
        env=up,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert watch.stdout is not None
    seen = [next(watch.stdout) for _ in range(2)]
    while sum("\nstep " in "\n" + line for line in seen) < 2:  # two steps, then stop watching
        seen.append(next(watch.stdout))
    watch.send_signal(signal.SIGINT)  # watching has no end of its own
    watch.communicate(timeout=30)
    assert "robot kuri-5 learning 'go to the fridge'" in "".join(seen)
    finished = ling(up, "finish", "kuri-5")
    if "robot asks: " in finished:  # where its readings disagree about a place: answer once
        signals = int(re.findall(r"(\d+) feedback signals", finished)[0])
        finished = ling(up, "yes", "kuri-5")
        assert f"{signals + 1} feedback signals" in finished, finished
    while "restarting" in finished or "asking" in finished:  # a finish declines a question
        finished = ling(up, "finish", "kuri-5")
    assert "finished" in finished and "learned:" in finished
    assert "FAILED_PRECONDITION" in ling(up, "no", "kuri-5", code=1)  # nothing to answer
    assert "'go to the fridge' ->" in ling(up, "knowledge", "list")
    assert "NOT_FOUND" in ling(up, "teach", "kuri-9", "go to the oven", code=1)
    unknown = ling(up, "teach", "kuri-5", "go to the bathroom", code=1)
    assert "kuri-5 does not know 'bathroom' here" in unknown, unknown
    assert "usage" in ling(up, "replace", "kuri-5", code=2)


#: Every instance `ling up --robots kuri-5` starts, as the table's first column names it.
SERVICES = ("translator", "knowledge", "learner", "robot-adapter")
UPTIME = re.compile(r"\d+s|\d+m\d\ds|\d+h\d\dm")


def rows(text: str) -> dict[str, list[str]]:
    """The status table's rows by service (the last table in ``text``), cut at two spaces."""
    lines = text.splitlines()
    header = max(i for i, line in enumerate(lines) if line.startswith("SERVICE "))
    return {
        cells[0]: cells
        for cells in (re.split(r"\s{2,}", line) for line in lines[header + 1 :])
        if cells[0] in SERVICES
    }


def test_status_lists_each_instance_with_its_version_uptime_and_figures(
    up: dict[str, str],
) -> None:
    def complete(_: float) -> str | None:  # a bus joined a moment ago may miss a late token
        out = ling(up, "status", "--timeout", "2")
        return out if len(rows(out)) == len(SERVICES) else None

    status = poll(complete, timeout=60)
    assert status is not None, "ling status never listed every service"
    assert "DOWN" not in status and "no metrics" not in status, status
    table = rows(status)
    for service, cells in table.items():
        assert cells[2] == "0.1.0" and UPTIME.fullmatch(cells[3]), (service, status)
    assert table["robot-adapter"][1] == "kuri-5"
    assert table["translator"][6].startswith("translations "), status
    assert table["learner"][6].startswith("sessions "), status
    assert table["knowledge"][6].startswith("entries "), status


def test_top_and_status_watch_show_frames_with_rates_and_stop_on_ctrl_c(up: dict[str, str]) -> None:
    scripted = ling(up, "top", "--interval", "0.5", "--frames", "2")
    frames = scripted.split("\n\n")  # not a terminal: no screen clearing, a blank line between
    assert len(frames) == 2 and "\x1b[" not in scripted, scripted
    assert all(frame.startswith("ling top ") for frame in frames), scripted
    assert "/s)" in frames[1] and "/s)" not in frames[0], scripted  # rates need two readings
    # --frames: a bound, so that the test fails rather than hangs if it never shows them all
    watching = ("status", "--watch", "--interval", "0.5", "--frames", "60")
    live = subprocess.Popen(
        [sys.executable, "-m", "ling_tools.cli", *watching],
        env=up,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert live.stdout is not None
    frame = ""
    for line in live.stdout:
        frame = line if line.startswith("ling top ") else frame + line
        table = rows(frame) if frame.count("\n") > 1 else {}
        if len(table) == len(SERVICES) and all("/s)" in cells[4] for cells in table.values()):
            break
    else:
        pytest.fail("ling status --watch never showed every service with rates:\n" + frame)
    live.send_signal(signal.SIGINT)  # Ctrl-C
    _, errors = live.communicate(timeout=30)
    assert live.returncode == 0 and "Traceback" not in errors, errors
    assert UPTIME.fullmatch(table["learner"][3]) and table["learner"][2] == "0.1.0", frame
