"""The fleet in containers, run from deploy/compose.yaml: a teaching session end to end, the
learner killed mid-session, Redis and the router restarted, and two replicas of knowledge and
of the translator behind one bus. The tests run in this order: the later ones reuse the first
one's shared entry."""

from __future__ import annotations

from functools import partial

import pytest

from ling.gltl.parser import parse
from ling.knowledge.v1 import knowledge_pb2
from ling.learner.v1 import learner_pb2
from ling.translator.v1 import translator_pb2
from ling.waiting import poll, wait_until
from ling_client import LearnerClient
from ling_tools.demo import Trainer, confirm
from ling_tools.pod import podman

from .conftest import Pod

pytestmark = pytest.mark.containers  # not slow too: `-m slow` must not pick the tier up

LIVING_ROOM = ["fridge", "window", "oven", "couch"]


def test_a_task_taught_on_kuri_1_is_carried_out_by_kuri_2_without_feedback(pod: Pod) -> None:
    ann = Trainer(pod.learner("ann"), "ann", seed=1, theta=0.0, step_seconds=0.2)
    taught = ann.teach("kuri-1", "go to the fridge", "F fridge", share=True, training=True)
    assert taught.learned == ["F fridge"] and taught.feedback > 0, taught
    (confirmed,) = confirm(pod.knowledge("bob"), "bob", "home", "go to the fridge")
    assert [c.trainer for c in confirmed.confirmations] == ["bob"]
    bob = Trainer(pod.learner("bob"), "bob", seed=2, theta=0.0, step_seconds=0.2)
    used = bob.teach("kuri-2", "go to the fridge", "F fridge", share=False, training=False)
    assert used.feedback == 0 and used.learned == ["F fridge"], used
    assert used.shown[-1] == (0, 0)  # it went to the fridge, untaught


def test_replicas_answer_alike_and_learn_what_either_was_taught(pod: Pod) -> None:
    # Knowledge: an entry put through one replica is read through the other, from one Redis.
    entry = knowledge_pb2.KnowledgeEntry(
        command="do the couch oven shuffle",
        formula="G F (couch & F oven)",  # the bootstrap model reads it "F couch & F oven"
        trainer="cy",
        scope=knowledge_pb2.SCOPE_FLEET,
    )
    put = pod.knowledge("cy", replica=1).put(entry)
    lookup = knowledge_pb2.LookupRequest(command=entry.command, k=3)
    answers = [
        [
            (m.entry.id, m.entry.formula, m.score, m.trusted)
            for m in knowledge.lookup(lookup).matches
        ]
        for knowledge in (pod.knowledge("dee", replica=n) for n in (1, 2))
    ]
    assert answers[0] == answers[1]
    assert answers[0][0][:2] == (put.entry.id, entry.formula)
    # Translator: each replica learns the pair once another trainer vouched for it, although
    # the change reached knowledge through one replica only.
    request = translator_pb2.TranslateRequest(text=entry.command, propositions=LIVING_ROOM)
    translators = {n: pod.translator(n) for n in (1, 2)}
    before = [translator.translate(request) for translator in translators.values()]
    taught = parse(entry.formula)
    assert all(parse(b.candidates[0].formula) != taught for b in before), before
    pod.knowledge("dee", replica=2).confirm(put.entry.id, "dee", "home")

    def learned(replica: int) -> bool:
        answer = translators[replica].translate(request)
        return parse(answer.candidates[0].formula) == taught

    for n, host in ((1, "translator"), (2, "translator-2")):
        assert wait_until(partial(learned, n), 120, interval=1), pod.logs(host)[-2000:]
        assert f"learning the fleet's '{entry.command}'" in pod.logs(host)


def test_a_learner_killed_mid_session_resumes_with_its_feedback(pod: Pod) -> None:
    client = pod.learner("ann")
    request = learner_pb2.StartTaskRequest(
        robot_id="kuri-1", command="go to the window", trainer="ann"
    )
    request.step_pause.FromMilliseconds(200)
    session = client.start_task(request)
    sid = session.session_id
    for value in (1.0, -1.0, 1.0, 1.0):
        session = client.feedback(sid, value=value)
    assert session.feedback_count == 4
    learner = pod.name("learner")
    podman("kill", learner)  # SIGKILL: nothing flushed, nothing said goodbye
    assert podman("wait", learner).stdout.strip() == "137"  # 128 + SIGKILL
    podman("start", learner)
    pod.fleet.wait_healthy(learner, timeout=120)
    resumed = client.get_session(session_id=sid)
    assert resumed.feedback_count == 4 and resumed.step >= session.step
    assert wait_until(lambda: client.get_session(session_id=sid).step > resumed.step, 60)
    assert client.feedback(sid, value=1.0).feedback_count == 5
    finish_and_wait(client, sid)


def test_knowledge_survives_a_restart_of_redis_on_its_volume(pod: Pod) -> None:
    knowledge = pod.knowledge("eve")
    ids = []
    for n in range(20):
        entry = knowledge_pb2.KnowledgeEntry(
            command=f"visit the oven {n} times", formula="F oven", trainer="eve"
        )
        ids.append(knowledge.put(entry).entry.id)
    redis = pod.fleet.container("redis")
    podman("stop", "--time", "10", redis.name)  # Redis writes its AOF out on SIGTERM
    podman("rm", redis.name)  # a new container: only the volume carries the data over
    pod.fleet.run(redis)
    pod.fleet.wait_healthy(redis.name, timeout=60)
    assert wait_until(lambda: pod.fleet.healthy(pod.name("knowledge")), 60)
    for entry_id in ids:
        assert knowledge.get(entry_id).entry.id == entry_id
    assert knowledge.get(ids[0]).entry.command == "visit the oven 0 times"


def test_robots_and_services_reconnect_after_the_router_restarts(pod: Pod) -> None:
    client = pod.learner("ann")
    request = learner_pb2.StartTaskRequest(
        robot_id="kuri-2", command="go to the oven", trainer="ann"
    )
    request.step_pause.FromMilliseconds(200)
    sid = client.start_task(request).session_id
    client.feedback(sid, value=1.0)
    router = pod.name("zenohd")
    podman("restart", "--time", "5", router)
    pod.fleet.wait_healthy(router, timeout=60)
    for host in ("kuri-1", "kuri-2", "learner", "knowledge", "translator"):
        pod.fleet.wait_healthy(pod.name(host), timeout=120)
    after = client.get_session(session_id=sid).step
    assert wait_until(lambda: client.get_session(session_id=sid).step > after + 2, 90), pod.logs(
        "learner"
    )[-3000:]
    assert client.feedback(sid, value=1.0).feedback_count == 2
    finish_and_wait(client, sid)


def finish_and_wait(client: LearnerClient, sid: str) -> None:
    """The finish signal until the session finishes (a round that restarts asks again)."""

    def finish(_: float) -> learner_pb2.Session | None:
        session = client.finish(sid, timeout=60)
        return None if session.status != learner_pb2.SESSION_STATUS_FINISHED else session

    finished = poll(finish, 180, interval=1)
    assert finished is not None, "the session kept restarting rounds for 3 minutes"
    assert finished.status == learner_pb2.SESSION_STATUS_FINISHED and finished.learned
