"""Fixtures every tier may use."""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small translator model trained for seconds: the services' behaviour, not accuracy."""
    import torch

    from translator.corpus import corpus
    from translator.model import ModelConfig, Seq2Seq
    from translator.training import fit, save, vocabularies

    pairs = corpus()
    source, target = vocabularies(pairs)
    torch.manual_seed(0)
    model = Seq2Seq(ModelConfig(len(source), len(target), embedding=16, hidden=32))
    fit(model, [p for p in pairs if len(p.target) < 12][:300], source, target, epochs=2, seed=0)
    path = tmp_path_factory.mktemp("model") / "model.pt"
    save(path, [model], source, target, {"version": 1, "pairs": 300})
    return path


@pytest.fixture
def ling_env(monkeypatch: pytest.MonkeyPatch) -> Callable[..., None]:
    """Clears every ``LING_*`` variable; the returned function sets some (settings tests)."""
    for name in list(os.environ):
        if name.startswith("LING_"):
            monkeypatch.delenv(name)

    def set_env(**values: str) -> None:
        for name, value in values.items():
            monkeypatch.setenv(name, value)

    return set_env


@pytest.fixture
def keep_root_logging() -> Iterator[None]:
    """``ling.service.run`` and ``setup_logging`` set up the root logger; later tests keep
    pytest's."""
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    yield
    root.handlers[:] = handlers
    root.setLevel(level)
