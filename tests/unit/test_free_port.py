"""The ports a fleet is planned on come from below the kernel's ephemeral range, where nothing
the fleet's own processes do (a connection, a metrics server on port 0) can take them first."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest

from ling_tools import launcher


def test_a_picked_port_is_free_and_below_the_ephemeral_range(tmp_path: Path) -> None:
    ephemeral = tmp_path / "ip_local_port_range"
    ephemeral.write_text("32768\t60999\n")
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(launcher, "EPHEMERAL_RANGE", ephemeral)
        ports = {launcher.free_port() for _ in range(50)}
    assert all(launcher.LOWEST_PICKED <= port < 32768 for port in ports), ports
    assert len(ports) > 40  # picked at random, not one after another
    assert all(launcher.bindable(f"127.0.0.1:{port}") for port in ports)


def test_a_listening_port_is_never_picked(tmp_path: Path) -> None:
    ephemeral = tmp_path / "ip_local_port_range"
    ephemeral.write_text(f"{launcher.LOWEST_PICKED + 1001} 60999\n")  # the least room: 1001 ports
    with socket.socket() as taken:
        for port in range(launcher.LOWEST_PICKED, launcher.LOWEST_PICKED + 1001):
            try:
                taken.bind(("127.0.0.1", port))
                break
            except OSError:
                continue
        taken.listen()
        held = taken.getsockname()[1]
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(launcher, "EPHEMERAL_RANGE", ephemeral)
            assert held not in {launcher.free_port() for _ in range(5000)}  # a blind pick: 1 in 150


@pytest.mark.parametrize("content", ["", "not a range", "2000 60999"])
def test_without_room_below_the_range_the_kernel_chooses(tmp_path: Path, content: str) -> None:
    ephemeral = tmp_path / "ip_local_port_range"
    ephemeral.write_text(content)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(launcher, "EPHEMERAL_RANGE", ephemeral)
        port = launcher.free_port()
    assert launcher.bindable(f"127.0.0.1:{port}")
