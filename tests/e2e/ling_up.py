"""`ling up` as a test's subprocess (test_cli, test_supervision)."""

from __future__ import annotations

import subprocess
import sys
import threading

import pytest

from ling.waiting import wait_until


class Up:
    """`ling up` as its own process, its output collected line by line."""

    def __init__(self, args: list[str], environ: dict[str, str]) -> None:
        self.lines: list[str] = []
        self.process = subprocess.Popen(
            [sys.executable, "-m", "ling_tools.cli", "up", *args],
            env=environ,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.lines.append(line)

    @property
    def output(self) -> str:
        """What it printed so far; all of it once it has exited."""
        if self.process.poll() is not None:
            self._reader.join(timeout=10)
        return "".join(self.lines)

    def wait_for(self, text: str, timeout: float) -> None:
        def ready() -> bool:
            if self.process.poll() is not None:
                pytest.fail("ling up exited:\n" + self.output)
            return any(text in line for line in self.lines)

        if not wait_until(ready, timeout):
            pytest.fail("ling up did not get ready:\n" + self.output)
