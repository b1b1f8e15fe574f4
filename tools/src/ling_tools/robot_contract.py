"""The contract every robot adapter must keep on the bus, checked from outside (like
gymnasium's environment checker, but over Zenoh).

``check_robot(session, robot_id)`` drives a live robot through its contract and returns the
violations it found (an empty list when the robot keeps it):

1. ``.../env`` answers with a valid Environment;
2. a RobotState arrives on ``.../state``, its cell inside the grid and its propositions those
   of the cell, with a ``boot_id`` that every later state repeats (the robot did not restart);
3. every action, and a walk into a corner and against both edges, gives an ActionResult with
   the command's session and sequence number, DONE and the expected cell, or BLOCKED and the
   same cell at an edge; a RobotState follows with that cell, ``last_session_id`` and
   ``last_sequence`` and a step count one higher;
4. a repeated sequence number, a lower one, a jump of more than ``MAX_SEQUENCE_GAP``, the last
   number of the range, an unknown action and another robot's id are each REFUSED with a
   reason, and nothing moves;
5. a command of another session is executed, and the checker's session, coming back after it,
   counts anew from 1 (what a learner does after a forged command of another session);
6. ``.../state`` answers the RobotState now; ``.../place`` with a Cell puts the robot there and
   answers the RobotState in that cell; a cell outside the grid is answered with an error.

The expected cells come from the grid model of the environment the robot itself reports.
"""

from __future__ import annotations

import logging
import queue
from dataclasses import dataclass, field
from typing import Any, cast

import zenoh

from ling.bus import (
    action_to_proto,
    ask,
    environment_from_proto,
    put,
    robot_key,
    serve_channel,
)
from ling.env import Action, Cell, Environment
from ling.limits import MAX_SEQUENCE, MAX_SEQUENCE_GAP
from ling.robot.v1 import robot_pb2
from ling.waiting import poll

log = logging.getLogger(__name__)
SESSION = "contract-check"
OTHER_SESSION = "contract-check-other"


@dataclass
class _Feed:
    """Messages of one key, read on a thread of our own (never in a Zenoh callback)."""

    subscriber: zenoh.Subscriber[zenoh.Handler[zenoh.Sample]]
    kind: type[robot_pb2.RobotState] | type[robot_pb2.ActionResult]
    messages: queue.Queue[object] = field(default_factory=queue.Queue)

    def __post_init__(self) -> None:
        where = str(self.subscriber.key_expr)
        serve_channel(self.subscriber.handler, self._on_sample, where, log)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        try:
            self.messages.put(self.kind.FromString(sample.payload.to_bytes()))
        except Exception as exc:  # a malformed message is itself a violation
            self.messages.put(exc)

    def next(self, timeout: float) -> object | None:
        try:
            return self.messages.get(timeout=timeout)
        except queue.Empty:
            return None

    def drain(self) -> None:
        while not self.messages.empty():
            self.messages.get_nowait()


class _Check:
    def __init__(self, session: zenoh.Session, robot_id: str, timeout: float) -> None:
        self.session, self.robot_id, self.timeout = session, robot_id, timeout
        self.problems: list[str] = []
        self.states = _Feed(
            session.declare_subscriber(robot_key(robot_id, "state")), robot_pb2.RobotState
        )
        self.results = _Feed(
            session.declare_subscriber(robot_key(robot_id, "result")), robot_pb2.ActionResult
        )
        self.action_key = robot_key(robot_id, "action")
        self.sequence = 0
        self.step: int | None = None
        self.boot_id: str | None = None  # of the first state

    def close(self) -> None:
        self.states.subscriber.undeclare()
        self.results.subscriber.undeclare()

    def environment(self) -> Environment | None:
        """Ask until the robot answers: a robot that just started may not be routed yet."""
        reply = ask(self.session, robot_key(self.robot_id, "env"), timeout=self.timeout)
        if reply is None:
            self.problems.append(f"env query got no answer within {self.timeout} s")
            return None
        if reply.ok is None:
            self.problems.append(f"env query answered with an error: {reply.err}")
            return None
        try:
            message = robot_pb2.Environment.FromString(reply.ok.payload.to_bytes())
            return environment_from_proto(message)
        except Exception as exc:
            self.problems.append(f"env query answered with no valid Environment: {exc}")
            return None

    def first_state(self, env: Environment) -> robot_pb2.RobotState | None:
        state = self.states.next(self.timeout)
        if not isinstance(state, robot_pb2.RobotState):
            self.problems.append(f"no valid RobotState within {self.timeout} s ({state!r})")
            return None
        self.check_state(env, state, None, "first state")
        self.step = state.step
        if not state.boot_id:
            self.problems.append("first state: no boot_id")
        self.boot_id = state.boot_id
        return state

    def check_state(
        self, env: Environment, state: robot_pb2.RobotState, expected: Cell | None, what: str
    ) -> None:
        cell = (state.cell.x, state.cell.y)
        if not (0 <= cell[0] < env.width and 0 <= cell[1] < env.height):
            self.problems.append(f"{what}: cell {cell} is outside the grid")
            return
        if expected is not None and cell != expected:
            self.problems.append(f"{what}: robot in {cell}, expected {expected}")
        if set(state.propositions) != env.label(cell):
            self.problems.append(
                f"{what}: propositions {sorted(state.propositions)} in {cell}, "
                f"expected {sorted(env.label(cell))}"
            )
        if state.robot_id != self.robot_id:
            self.problems.append(f"{what}: state names robot {state.robot_id!r}")
        if self.boot_id is not None and state.boot_id != self.boot_id:
            self.problems.append(f"{what}: boot_id {state.boot_id!r}, not {self.boot_id!r}")

    def send(
        self, action: int, sequence: int, robot_id: str | None = None, session_id: str = SESSION
    ) -> None:
        command = robot_pb2.ActionCommand(
            robot_id=robot_id or self.robot_id,
            action=cast(Any, action),  # any number: unknown actions are part of the check
            sequence=sequence,
            session_id=session_id,
        )
        put(self.session, self.action_key, command.SerializeToString())

    def result_for(
        self, sequence: int, what: str, session_id: str = SESSION
    ) -> robot_pb2.ActionResult | None:
        def matching(left: float) -> robot_pb2.ActionResult | None:
            result = self.results.next(left)
            if isinstance(result, Exception):
                self.problems.append(f"{what}: malformed ActionResult: {result}")
            if (
                isinstance(result, robot_pb2.ActionResult)
                and result.sequence == sequence
                and result.session_id == session_id
            ):
                return result
            return None

        found = poll(matching, self.timeout, interval=0.0)
        if found is None:
            self.problems.append(
                f"{what}: no ActionResult for sequence {sequence} of session {session_id!r} "
                f"within {self.timeout} s"
            )
        return found

    def state_after(self, sequence: int, session_id: str) -> robot_pb2.RobotState | None:
        def matching(left: float) -> robot_pb2.RobotState | None:
            state = self.states.next(left)
            if (
                isinstance(state, robot_pb2.RobotState)
                and state.last_session_id == session_id
                and state.last_sequence >= sequence
            ):
                return state
            return None

        return poll(matching, self.timeout, interval=0.0)

    def act(self, env: Environment, cell: Cell, action: Action, session_id: str = SESSION) -> Cell:
        """Execute one action, the next of the check's count (the first of another session);
        check the result and the state after it; return the cell."""
        if session_id == SESSION:
            self.sequence += 1
        sequence = self.sequence if session_id == SESSION else 1
        what = f"{action.name} from {cell} (seq {sequence} of session {session_id!r})"
        self.states.drain()
        self.send(action_to_proto(action), sequence, session_id=session_id)
        expected = env.move(cell, action)
        result = self.result_for(sequence, what, session_id)
        if result is None:
            return cell
        at_edge = expected == cell and action != Action.STAY
        allowed = {robot_pb2.ACTION_STATUS_BLOCKED} if at_edge else {robot_pb2.ACTION_STATUS_DONE}
        if result.status not in allowed:
            name = robot_pb2.ActionStatus.Name(result.status)
            self.problems.append(
                f"{what}: status {name} ({result.reason!r}), expected "
                f"{'BLOCKED' if at_edge else 'DONE'}"
            )
        if at_edge and not result.reason:
            self.problems.append(f"{what}: BLOCKED without a reason")
        self.check_state(env, result.state, expected, f"{what}, result")
        state = self.state_after(sequence, session_id)
        if state is None:
            self.problems.append(
                f"{what}: no RobotState with last_sequence {sequence} of that session"
            )
            return (result.state.cell.x, result.state.cell.y)
        self.check_state(env, state, expected, f"{what}, state")
        if self.step is not None and state.step != self.step + 1:
            self.problems.append(f"{what}: step went from {self.step} to {state.step}")
        self.step = state.step
        return (state.cell.x, state.cell.y)

    def ask(self, topic: str, payload: bytes, what: str) -> zenoh.Reply | None:
        replies = list(
            self.session.get(robot_key(self.robot_id, topic), payload=payload, timeout=self.timeout)
        )
        if len(replies) != 1:
            self.problems.append(f"{what}: {len(replies)} replies, expected one")
            return None
        return replies[0]

    def state_of(self, reply: zenoh.Reply | None, what: str) -> robot_pb2.RobotState | None:
        if reply is None:
            return None
        if reply.ok is None:
            self.problems.append(f"{what}: answered with an error: {reply.err}")
            return None
        try:
            return robot_pb2.RobotState.FromString(reply.ok.payload.to_bytes())
        except Exception as exc:
            self.problems.append(f"{what}: no valid RobotState: {exc}")
            return None

    def queries(self, env: Environment, cell: Cell) -> None:
        state = self.state_of(self.ask("state", b"", "state query"), "state query")
        if state is not None:
            self.check_state(env, state, cell, "state query")
        corner = (env.width - 1, env.height - 1)
        placing = robot_pb2.Cell(x=corner[0], y=corner[1]).SerializeToString()
        state = self.state_of(self.ask("place", placing, "place"), f"place at {corner}")
        if state is not None:
            self.check_state(env, state, corner, f"place at {corner}")
        outside = robot_pb2.Cell(x=env.width, y=0).SerializeToString()
        reply = self.ask("place", outside, "place outside the grid")
        if reply is not None and reply.err is None:
            self.problems.append("place outside the grid: answered without an error")

    def refused(
        self,
        env: Environment,
        cell: Cell,
        what: str,
        action: int,
        sequence: int,
        robot_id: str | None = None,
    ) -> None:
        self.send(action, sequence, robot_id)
        result = self.result_for(sequence, what)
        if result is None:
            return
        if result.status != robot_pb2.ACTION_STATUS_REFUSED or not result.reason:
            name = robot_pb2.ActionStatus.Name(result.status)
            self.problems.append(
                f"{what}: {name} ({result.reason!r}), expected REFUSED with a reason"
            )
        if (result.state.cell.x, result.state.cell.y) != cell:
            self.problems.append(f"{what}: the robot moved")


def walk(env: Environment, start: Cell) -> list[Action]:
    """Every action once, then into the bottom-left corner and against both of its edges."""
    plan = [Action.STAY, Action.UP, Action.RIGHT, Action.DOWN, Action.LEFT]
    x, y = start
    plan += [Action.LEFT] * (x + 1) + [Action.DOWN] * (y + 1)
    return plan


def check_robot(session: zenoh.Session, robot_id: str, timeout: float = 10.0) -> list[str]:
    """Drive the robot through its contract; the violations found (empty: it keeps it)."""
    check = _Check(session, robot_id, timeout)
    try:
        env = check.environment()
        if env is None:
            return check.problems
        state = check.first_state(env)
        if state is None:
            return check.problems
        cell = (state.cell.x, state.cell.y)
        if state.last_session_id == SESSION:  # the robot counts our session from a former check
            check.sequence = state.last_sequence
        for action in walk(env, cell):
            cell = check.act(env, cell, action)
        s = check.sequence
        up = action_to_proto(Action.UP)
        check.refused(env, cell, "a repeated sequence number", up, s)
        check.refused(env, cell, "a lower sequence number", up, s - 1)
        check.refused(
            env, cell, f"a jump of more than {MAX_SEQUENCE_GAP}", up, s + 1 + MAX_SEQUENCE_GAP
        )
        check.refused(env, cell, "the last sequence number of the range", up, MAX_SEQUENCE)
        check.refused(env, cell, "an unknown action", 99, s + 1)
        check.refused(
            env,
            cell,
            "another robot's id",
            action_to_proto(Action.UP),
            s + 2,
            robot_id=f"not-{robot_id}",
        )
        cell = check.act(env, cell, Action.STAY, OTHER_SESSION)
        check.sequence = 0  # back after another session: our count starts anew
        cell = check.act(env, cell, Action.STAY)
        check.queries(env, cell)
        return check.problems
    finally:
        check.close()
