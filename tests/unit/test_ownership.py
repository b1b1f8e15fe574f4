"""One owner of a file at a time (ling.ownership): `ling up`'s var directory relies on it (the
learner's store has many, by leases: tests/integration/test_learner_store.py)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from ling.ownership import InUse, Ownership


def test_a_second_claimant_is_refused_naming_the_holder_until_released(tmp_path: Path) -> None:
    path = tmp_path / "deep" / "fleet.lock"
    first = Ownership(path, "ling up")
    with pytest.raises(InUse, match=rf"held by ling up \(pid {os.getpid()}\)") as refused:
        Ownership(path, "another")
    assert refused.value.holder == f"ling up (pid {os.getpid()})"
    first.release()
    first.release()  # twice is once
    Ownership(path, "another").release()  # a file left behind blocks nobody
