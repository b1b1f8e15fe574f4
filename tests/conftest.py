"""Fixtures every tier may use."""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from ling.security import pki, tokens
from ling.settings import RedisTarget
from ling_client import ChannelSettings
from ling_tools.redis_cluster import cluster

#: Every identity a test fleet may show: the services, a few robots, the router, the operator.
IDENTITIES = (
    "translator",
    "knowledge",
    "learner",
    "router",
    "operator",
    *(f"robot-adapter/kuri-{n}" for n in range(1, 5)),
)


@pytest.fixture(scope="session", autouse=True)
def fleet_pki(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """One development PKI for the whole run, as ``ling up`` makes: every service a test starts
    finds its certificate through LING_PKI_DIR, so that the tests run the fleet secure."""
    directory = tmp_path_factory.mktemp("pki")
    pki.ensure(directory, IDENTITIES)
    tokens.ensure_signing_key(directory)
    previous = os.environ.get("LING_PKI_DIR")
    os.environ["LING_PKI_DIR"] = str(directory)
    yield directory
    if previous is None:
        os.environ.pop("LING_PKI_DIR", None)
    else:
        os.environ["LING_PKI_DIR"] = previous


@pytest.fixture(scope="session")
def channel(fleet_pki: Path) -> Callable[..., ChannelSettings]:
    """How a test calls the services: mutual TLS as ``identity`` (the operator's machine), and
    as ``trainer`` of ``fleet`` (an admin with ``admin``) when a trainer is named."""

    def settings(
        trainer: str | None = None,
        fleet: str = "home",
        admin: bool = False,
        identity: str = "operator",
        **given: object,
    ) -> ChannelSettings:
        token = None
        if trainer is not None:
            role = "admin" if admin else "trainer"
            token = tokens.issue_token(fleet_pki / tokens.PRIVATE_KEY, trainer, fleet, role)
        return ChannelSettings.secured(pki.credentials(fleet_pki, identity), token, **given)

    return settings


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
def ling_env(monkeypatch: pytest.MonkeyPatch, fleet_pki: Path) -> Callable[..., None]:
    """Clears every ``LING_*`` variable but the test PKI's; the returned function sets some
    (settings tests)."""
    for name in list(os.environ):
        if name.startswith("LING_") and name != "LING_PKI_DIR":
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


@pytest.fixture(scope="session")
def redis_cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RedisTarget]:
    """A Redis Cluster of three masters on loopback (``ling_tools.redis_cluster``), for the
    stores' suites and a fleet on a cluster."""
    with cluster(tmp_path_factory.mktemp("redis-cluster")) as url:
        yield RedisTarget(url, cluster=True)
