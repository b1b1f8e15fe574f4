"""The fleet with its stores on a real Redis Cluster of three masters (LING_REDIS_CLUSTER):
a trainer teaches kuri-1 and shares what it learned, the learner's checkpoints and leases and
knowledge's entries and change feed work through the cluster's client, each store under its
own hash tag."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from ling.knowledge.v1 import knowledge_pb2
from ling.settings import RedisTarget
from ling.storage import redis_client
from ling_tools.demo import Trainer

from .conftest import Fleet, running_fleet

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def clustered(
    tiny_model: Path, tmp_path_factory: pytest.TempPathFactory, redis_cluster: RedisTarget
) -> Iterator[Fleet]:
    var = tmp_path_factory.mktemp("clustered")
    with running_fleet(tiny_model, var, robots=("kuri-1",), store=redis_cluster) as fleet:
        yield fleet


def test_a_task_is_taught_and_shared_on_a_cluster(
    clustered: Fleet, redis_cluster: RedisTarget
) -> None:
    ann = Trainer(clustered.learner("ann"), "ann", seed=1, theta=0.0, step_seconds=0.2)
    taught = ann.teach("kuri-1", "go to the fridge", "F fridge", share=True, training=True)
    assert taught.learned == ["F fridge"], taught
    listed = list(clustered.knowledge("bob").entries())
    assert [(e.command, e.formula, e.scope) for e in listed] == [
        ("go to the fridge", "F fridge", knowledge_pb2.SCOPE_FLEET)
    ]
    learner = clustered.plan.extra["learner"]["LING_LEARNER_REDIS_PREFIX"]
    knowledge = clustered.plan.extra["knowledge"]["LING_KNOWLEDGE_REDIS_PREFIX"]
    client = redis_client(redis_cluster)
    try:
        for prefix in (learner, knowledge):  # every key of a store under its hash tag
            keys = [bytes(key).decode() for key in client.scan_iter(match=f"*{prefix}*")]
            assert keys and all(key.startswith(f"{{{prefix}}}:") for key in keys), keys
    finally:
        client.close()
