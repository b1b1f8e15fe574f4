"""A teaching session as plain state: hypotheses from three sources, steps, feedback, finish."""

from __future__ import annotations

import json
from concurrent import futures
from dataclasses import replace
from typing import Any

import grpc
import numpy as np
import pytest

from learner.peers import Kind, Match, TranslatorClient, Understood, readable
from learner.session import (
    KNOWLEDGE_PRIOR,
    LateFeedback,
    OutOfNumbers,
    SessionError,
    Status,
    Task,
    TeachingSession,
    WrongStep,
)
from ling.env import LIVING_ROOM, Action, Cell
from ling.errors import InvalidArgument
from ling.gltl.formula import normal_form, to_infix
from ling.gltl.parser import parse
from ling.gltl.solve import solve
from ling.gltl.templates import basic_knowledge
from ling.limits import MAX_SEQUENCE
from ling.translator.v1 import translator_pb2
from ling_tools.simulation import settle
from ling_tools.trainers import SimulatedTrainer

KNOWN = basic_knowledge(LIVING_ROOM.propositions)


def task(training: bool = True, session_id: str = "kuri-1-test") -> Task:
    return Task(
        session_id,
        "kuri-1",
        "go to the window then the fridge",
        "ann",
        "home",
        share=True,
        training=training,
        step_seconds=0.0,
    )


def make(
    training: bool = True,
    matches: tuple[tuple[str, float], ...] = (),
    trusted: bool = True,
) -> TeachingSession:
    return TeachingSession.create(
        task(training),
        LIVING_ROOM,
        (3, 0),
        known=KNOWN,
        translated=[parse("F window"), parse("F (window & F fridge)")],
        matches=[Match(parse(f), s, trusted) for f, s in matches],
    )


def walk(session: TeachingSession, steps: int) -> list[str]:
    actions = []
    for _ in range(steps):
        if not session.acting:
            break
        pending = session.next_action()
        actions.append(pending.action.name)
        session.arrived(LIVING_ROOM.move(session.cell, pending.action), episode_steps=40)
    return actions


def test_sources_sequence_and_the_knowledge_prior() -> None:
    session = make(matches=(("G F (window & F fridge)", 1.0), ("F oven", 0.7)))
    assert session.sources["G F (window & F fridge)"] == "knowledge"
    assert session.sources["F window"] == "translator"  # also a template: the first source wins
    assert session.sources["F charger"] == "template"
    best, _, source = session.ranked(3)[0]
    assert (best, source) == ("G F (window & F fridge)", "knowledge")
    i = session.learner.formulas.index(parse(best))
    assert session.learner.reward[i] == KNOWLEDGE_PRIOR
    assert session.sources["F oven"] == "knowledge"  # a less similar command: no head start
    assert session.learner.reward[session.learner.formulas.index(parse("F oven"))] == 0
    assert session.next_action().sequence == 1  # a session counts its own commands


def test_execution_mode_follows_a_known_task_without_feedback() -> None:
    session = make(training=False, matches=(("F (window & F fridge)", 1.0),))
    walk(session, 40)
    target = solve(parse("F (window & F fridge)"), LIVING_ROOM)
    state = target.start((3, 0))
    for cell in session.learner.trajectory[1:]:
        state = target.progress(state, cell)
    assert target.ended(state), session.learner.trajectory
    assert session.status == Status.WAITING  # the known task ended: the robot waits
    assert session.feedback_count == 0


def test_an_unconfirmed_match_is_a_hypothesis_without_a_head_start() -> None:
    """Another trainer's shared entry that nobody confirmed: "stay away from the oven" put
    under their name as ``F oven`` does not lead, in execution mode as in training."""
    for training in (True, False):
        session = make(training=training, matches=(("F oven", 1.0),), trusted=False)
        assert session.sources["F oven"] == "knowledge"  # still a hypothesis
        assert session.learner.reward[session.learner.formulas.index(parse("F oven"))] == 0
        assert set(session.learner.reward) == {0.0}  # nobody starts ahead
    confirmed = make(training=False, matches=(("F oven", 1.0),), trusted=True)
    assert confirmed.ranked(1)[0][0] == "F oven"  # once trusted, it leads alone


def shown_a_second_apart(steps: int) -> TeachingSession:
    """A session whose ``steps`` steps were shown at 1, 2, ... s, with a pause of 1 s."""
    session = TeachingSession.create(
        replace(task(), step_seconds=1.0),
        LIVING_ROOM,
        (3, 0),
        known=KNOWN,
        translated=[parse("F window"), parse("F (window & F fridge)")],
        matches=[],
    )
    for t in range(1, steps + 1):
        pending = session.next_action()
        session.arrived(LIVING_ROOM.move(session.cell, pending.action), 40, at=float(t))
    return session


def test_feedback_about_a_step_goes_to_that_step_while_it_was_on_screen_lately() -> None:
    session = shown_a_second_apart(4)
    assert not np.array_equal(session.learner.mask(0), session.learner.mask(1))
    by_hand = TeachingSession.from_bytes(session.to_bytes())
    session.feedback(-1.0, about_step=3, at=4.5)  # step 4 replaced it 0.5 s before
    by_hand.learner.feedback(-1.0, {1: 1.0})
    assert np.array_equal(session.learner.reward, by_hand.learner.reward)
    assert session.feedback_count == 1


def test_feedback_about_a_step_gone_or_not_taken_is_refused_not_credited_to_another() -> None:
    session = shown_a_second_apart(6)  # a 1 s pause: it remembers the last 4 steps
    before = session.learner.reward.copy()
    refused = [
        (LateFeedback, 5, 6.9, r"step 5 was given 0\.9 s after step 6 replaced it"),
        (LateFeedback, 2, 6.1, "remembers only steps 3 to 6"),
        (LateFeedback, 0, 2.5, "about a step before step 3, the oldest the session remembers"),
        (WrongStep, 7, 6.1, "step 7 has not been taken"),
        (WrongStep, 6, 5.5, r"given 0\.5 s before that step was shown"),
    ]
    for error, step, at, words in refused:
        with pytest.raises(error, match=words):
            session.feedback(-1.0, about_step=step, at=at)
    assert np.array_equal(session.learner.reward, before) and session.feedback_count == 0
    session.begin_episode((3, 0))
    with pytest.raises(LateFeedback, match="step 6 is of an earlier episode"):
        session.feedback(-1.0, about_step=6, at=6.1)


def test_a_checkpoint_of_before_reaction_times_takes_feedback_about_its_latest_step() -> None:
    session = shown_a_second_apart(3)
    data = json.loads(session.to_bytes())
    del data["shown"], data["task"]["reaction"], data["learner"]["config"]["window"]
    state = data["learner"]["state"]  # as written then: one step, masks and traces in full
    state["masks"] = [session.learner.mask(0).tolist()]
    state["traces"] = [state["traces"][-1] * 2]
    old = TeachingSession.from_bytes(json.dumps(data).encode())
    by_hand = TeachingSession.from_bytes(json.dumps(data).encode())
    old.feedback(1.0, about_step=3)
    old.feedback(-1.0)
    by_hand.learner.feedback(1.0, {0: 1.0})
    by_hand.learner.feedback(-1.0, {0: 1.0})
    assert np.array_equal(old.learner.reward, by_hand.learner.reward)
    assert old.feedback_count == 2


def test_feedback_that_names_no_step_goes_where_the_reaction_time_points() -> None:
    session = shown_a_second_apart(4)
    by_hand = TeachingSession.from_bytes(session.to_bytes())
    session.feedback(1.0, at=5.1)  # 1.1 s after step 4, 0.1 s after a step 5 not yet shown
    by_hand.learner.feedback(1.0, {0: 1.0})
    assert np.array_equal(session.learner.reward, by_hand.learner.reward)
    session.feedback(1.0, at=4.1)  # 0.1 s after step 4 was shown: about step 3
    by_hand.learner.feedback(1.0, {1: 1.0})
    assert np.array_equal(session.learner.reward, by_hand.learner.reward)


def episode(session: TeachingSession, trainer: SimulatedTrainer, start: Cell) -> None:
    """The robot put in ``start`` acts until the trainer's task ends; she judges every step."""
    session.begin_episode(start)
    trainer.start_episode(start)
    while session.acting and not trainer.episode_ended:
        pending = session.next_action()
        cell = LIVING_ROOM.move(session.cell, pending.action)
        session.arrived(cell, episode_steps=30)
        said = trainer.react(pending.action, cell)
        if said is not None:
            session.feedback(said.value, about_step=session.step)
    trainer.end_episode()


def test_a_simulated_trainer_teaches_the_command() -> None:
    session = make()
    target = solve(parse("F (window & F fridge)"), LIVING_ROOM)
    trainer = SimulatedTrainer(target, seed=3)
    starts = [(3, 0), (2, 1), (3, 2), (1, 0), (3, 3), (2, 2), (3, 1), (2, 0)] * 5
    for start in starts:
        episode(session, trainer, start)
        if trainer.wants_finish:
            break
    settle(session, trainer, lambda cell: episode(session, trainer, cell))
    assert session.learned and session.learned[0] == "F (window & F fridge)"
    with pytest.raises(SessionError, match="finished"):
        session.feedback(1.0)


def test_a_finish_it_is_not_sure_of_says_so_in_words() -> None:
    session = make()
    walk(session, 3)
    restart = session.finish()  # nothing judged: every reading still leads, and it asks first
    while session.status == Status.ASKING:
        restart = session.finish()  # declined
    assert restart is not None and session.status == Status.RESTARTING
    assert session.remark.startswith("I am not sure yet: ")
    assert session.remark.endswith(f"I start again from {restart}: judge me there")
    assert 0 < session.ambiguity <= 1
    resumed = TeachingSession.from_bytes(session.to_bytes())
    assert resumed.remark == session.remark
    executing = make(training=False)  # it asks for no restart: it owns up instead
    walk(executing, 3)
    assert executing.finish() is None and executing.status == Status.FINISHED
    assert executing.remark.startswith(f"I learned {executing.learned[0]}")
    assert "of what I believe would have me act otherwise somewhere" in executing.remark


def test_one_formula_in_two_operand_orders_is_one_hypothesis() -> None:
    session = TeachingSession.create(
        task(True),
        LIVING_ROOM,
        (3, 0),
        known=[*KNOWN, parse("F window"), parse("G !oven")],  # templates: G !oven & F window
        translated=[parse("G !oven & F window")],
        matches=[Match(parse("F window & G !oven"), 1.0, trusted=True)],
    )
    texts = [to_infix(f) for f in session.learner.formulas]
    assert texts.count("F window & G !oven") == 1 and "G !oven & F window" not in texts
    assert all(normal_form(f) == f for f in session.learner.formulas)  # templates too
    assert session.sources["F window & G !oven"] == "knowledge"
    walk(session, 1)
    assert session.instruct([parse("G !oven & F window")]) == [parse("F window & G !oven")]


def test_an_instruction_through_the_subtree_filter_names_its_source() -> None:
    session = make()
    walk(session, 1)
    named = session.instruct([parse("F fridge"), parse("F oven")])
    assert named == [parse("F fridge")]  # a sub-formula of a candidate; F oven is not
    assert session.sources["F fridge"] in ("template", "instruction")


def test_a_checkpoint_resumes_to_identical_next_actions() -> None:
    session = make()
    walk(session, 3)
    session.feedback(-1.0)
    session.next_action()  # in flight when the checkpoint is written
    raw = session.to_bytes()
    resumed = TeachingSession.from_bytes(raw)
    assert resumed.to_bytes() == raw and resumed.pending == session.pending
    for s in (session, resumed):
        assert s.pending is not None
        s.arrived(LIVING_ROOM.move(s.cell, s.pending.action), episode_steps=40)
    assert walk(resumed, 8) == walk(session, 8)


def test_a_command_in_flight_is_taken_up_from_its_pending_record() -> None:
    """A step writes the whole session once: the command about to leave goes in a small record,
    and a learner that takes the session up from the checkpoint before finds it pending."""
    session = make()
    walk(session, 3)
    checkpoint = session.to_bytes()  # the last whole write, after step 3
    sent = session.next_action()
    record = session.pending_record()
    assert len(record) < 100 < len(checkpoint)
    taken = TeachingSession.from_bytes(checkpoint)
    taken.take_pending(record)
    assert taken.pending == sent and taken.sequence == sent.sequence
    # as if the whole had been written, but for the random state of the choice made since
    assert without_rng(taken.to_bytes()) == without_rng(session.to_bytes())
    taken.take_pending(record)  # once pending, a record changes nothing
    assert taken.pending == sent

    stale = TeachingSession.from_bytes(checkpoint)
    walk(stale, 1)  # the command arrived and its step was checkpointed after the record
    after = stale.to_bytes()
    stale.take_pending(record)
    assert stale.pending is None and stale.to_bytes() == after
    fresh = TeachingSession.from_bytes(checkpoint)
    fresh.take_pending(None)  # nothing was in flight
    assert fresh.pending is None


def without_rng(raw: bytes) -> dict[str, Any]:
    data: dict[str, Any] = json.loads(raw)
    del data["learner"]["state"]["rng"]
    return data


def test_the_robots_count_is_taken_up_only_for_this_session() -> None:
    session = make()
    walk(session, 3)
    own = session.task.session_id
    session.resync(own, 57)  # a command of ours the learner did not send: number on after it
    assert session.next_action().sequence == 58
    session.abandon()
    session.resync(own, 12)  # lost commands: the robot's count is lower, and it refuses jumps
    assert session.next_action().sequence == 13
    session.abandon()
    session.resync("mallory-1", 1_000)  # another session's number is never adopted
    assert session.next_action().sequence == 1
    session.abandon()
    session.resync(own, MAX_SEQUENCE)  # the end of the range is no count to number on from
    assert session.next_action().sequence == 2


def test_a_pending_command_was_executed_only_if_the_robot_counted_it_for_this_session() -> None:
    session = make()
    walk(session, 2)
    pending = session.next_action()
    own = session.task.session_id
    assert session.executed(own, pending.sequence)
    assert session.executed(own, pending.sequence + 1)  # and a later one of ours after it
    assert not session.executed(own, pending.sequence - 1)
    assert not session.executed("mallory-1", MAX_SEQUENCE)
    assert not session.executed("", 0)  # a robot that restarted counts nothing


def test_a_state_it_did_not_expect_surprises_the_session() -> None:
    session = make()
    session.boot_id = "boot-1"
    walk(session, 3)
    here = session.cell
    assert session.surprise("boot-1", here) == ""
    assert "restarted" in session.surprise("boot-2", here)
    assert "restarted" in session.surprise("", here)  # an adapter that says no boot id now
    elsewhere = next(c for c in [(0, 0), (3, 3)] if abs(c[0] - here[0]) + abs(c[1] - here[1]) > 1)
    assert "not in" in session.surprise("boot-1", elsewhere)
    session.next_action()  # in flight: one move away is where the robot may be now
    neighbour = LIVING_ROOM.move(here, Action.UP if here[1] < 3 else Action.DOWN)
    assert session.surprise("boot-1", neighbour) == ""
    assert "more than one move" in session.surprise("boot-1", elsewhere)
    unknown = make()  # a checkpoint of before boot ids: the first one seen is taken up
    assert unknown.surprise("boot-1", (3, 0)) == ""


def test_a_restarted_robot_ends_the_episode_where_it_came_back() -> None:
    session = make()
    session.boot_id = "boot-1"
    walk(session, 3)
    session.feedback(1.0)
    before = session.to_bytes()
    step, episode, count = session.step, session.episode, session.feedback_count
    session.next_action()  # in flight when the robot restarted
    session.rejoin("boot-2", (3, 0), "", 0)
    assert session.pending is None and session.cell == (3, 0) and session.boot_id == "boot-2"
    assert (session.step, session.episode, session.feedback_count) == (step, episode + 1, count)
    assert session.next_action().sequence == 1  # the robot counts anew
    assert (
        session.to_bytes() != before
        and TeachingSession.from_bytes(session.to_bytes()).boot_id == "boot-2"
    )


def test_a_paused_session_sends_nothing_shows_paused_and_takes_feedback() -> None:
    session = make()
    walk(session, 2)
    session.pause("robot kuri-1 left the bus")
    assert not session.acting and session.shown_status == Status.PAUSED
    assert session.status == Status.RUNNING  # its own, taken up again on return
    session.feedback(-1.0)
    assert session.feedback_count == 1
    assert TeachingSession.from_bytes(session.to_bytes()).paused == ""  # a fact of the bus
    session.problem = "robot kuri-1 gave no result for command 3 within 30 s"
    session.resume()
    assert session.acting and session.shown_status == Status.RUNNING and not session.problem


def test_no_command_is_numbered_past_the_range() -> None:
    session = make()
    session.sequence = MAX_SEQUENCE  # as a checkpoint of a learner that trusted a forged number
    with pytest.raises(OutOfNumbers, match="no sequence number is left"):
        session.next_action()
    assert session.pending is None and session.acting  # nothing sent, the session goes on
    session.resync("", 0)
    assert session.next_action().sequence == 1


def test_peer_formulas_are_read_in_normal_form_and_within_the_limits() -> None:
    deep = "(F window & F fridge) & " + "G " * 38 + "oven"  # depth 40, 41 once the chains merge
    assert readable(["G !oven & F window", "F (", deep]) == [parse("F window & G !oven")]


def test_a_translation_keeps_its_log_probability_when_another_is_unreadable() -> None:
    def translate(
        request: translator_pb2.TranslateRequest, context: grpc.ServicerContext
    ) -> translator_pb2.TranslateResponse:
        return translator_pb2.TranslateResponse(
            kind=translator_pb2.UTTERANCE_KIND_INSTRUCTION,
            candidates=[
                translator_pb2.Candidate(formula="G !oven & F window", log_probability=-0.5),
                translator_pb2.Candidate(formula="F (", log_probability=-2.0),
                translator_pb2.Candidate(formula="F fridge", log_probability=-3.0),
            ],
        )

    service = translator_pb2.DESCRIPTOR.services_by_name["TranslatorService"].full_name
    handler = grpc.unary_unary_rpc_method_handler(
        translate,
        request_deserializer=translator_pb2.TranslateRequest.FromString,
        response_serializer=translator_pb2.TranslateResponse.SerializeToString,
    )
    server = grpc.server(futures.ThreadPoolExecutor(max_workers=1))
    server.add_generic_rpc_handlers(
        (grpc.method_handlers_generic_handler(service, {"Translate": handler}),)
    )
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    client = TranslatorClient(f"127.0.0.1:{port}")
    try:
        understood = client.translate("go to the window", ["window", "oven", "fridge"], 3)
    finally:
        client.close()
        server.stop(grace=None)
    assert understood.kind == Kind.INSTRUCTION
    assert understood.formulas == [parse("F window & G !oven"), parse("F fridge")]
    assert understood.log_probabilities == [-0.5, -3.0]


def test_an_unknown_place_is_said_to_the_trainer_in_the_field_that_named_it() -> None:
    unknown = Understood(Kind.INSTRUCTION, [], [], ("bathroom", "garage"))
    with pytest.raises(InvalidArgument) as refused:
        unknown.check_places("text", "kuri-1", LIVING_ROOM)
    assert refused.value.field == "text"
    assert "kuri-1 does not know 'bathroom', 'garage' here: the living_room has charger" in str(
        refused.value
    )
    Understood(Kind.INSTRUCTION, [parse("F fridge")], [-0.1]).check_places("text", "k", LIVING_ROOM)


def test_a_finish_is_answered_with_a_question_the_trainer_answers() -> None:
    session = make()
    walk(session, 3)
    assert session.finish() is None and session.status == Status.ASKING
    question = session.question
    assert question is not None and session.remark == question.text and not session.acting
    with pytest.raises(SessionError):
        session.next_action()  # it waits for the answer
    resumed = TeachingSession.from_bytes(session.to_bytes())
    assert resumed.status == Status.ASKING and resumed.question == question
    before = session.learner.reward.copy()
    session.answer(True)
    yes = session.learner.hypotheses.answers(question)
    assert np.all(session.learner.reward[~yes] < before[~yes])
    assert np.array_equal(session.learner.reward[yes], before[yes])
    assert session.feedback_count == 1 and session.question != question
    while session.status == Status.ASKING:
        session.answer(False)
    with pytest.raises(SessionError, match="asked no question"):
        session.answer(True)


def test_replacing_the_robot_instead_of_answering_goes_on_teaching() -> None:
    session = make()
    walk(session, 3)
    session.finish()
    assert session.status == Status.ASKING
    session.begin_episode((0, 4))
    assert (session.status, session.question, session.acting) == (Status.RUNNING, None, True)
    assert session.learner.question is None and session.remark == ""
