"""Teach a robot a task with the learner's gRPC API: start, watch, praise, finish.

export LING_TOKEN="$(ling token issue ann)"
python examples/teach.py --learner 127.0.0.1:50053 kuri-1 "go to the fridge"
"""

from __future__ import annotations

import argparse
from datetime import timedelta

import grpc

from ling.learner.v1 import learner_pb2
from ling_client import LearnerClient, addresses, trainer_channel


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("robot", help="the robot's id")
    parser.add_argument("command", help="the task, in words")
    parser.add_argument("--learner", default=addresses.LEARNER, help="host:port")
    parser.add_argument("--steps", type=int, default=3, help="steps to watch and praise")
    args = parser.parse_args()
    channel = trainer_channel()  # this machine's certificate, as the trainer of LING_TOKEN

    with LearnerClient(args.learner, channel) as learner:
        request = learner_pb2.StartTaskRequest(
            robot_id=args.robot,
            command=args.command,  # the trainer is the token's
        )
        request.step_pause.FromTimedelta(timedelta(seconds=0.2))  # time to judge each step
        session = learner.start_task(request)
        print(f"session {session.session_id}, best guess {session.hypotheses[0].formula}")

        # WatchSession streams the session, then every step; cancel() ends the stream.
        events = learner.watch_session(session.session_id)
        steps = 0
        for event in events:
            if not event.HasField("step"):
                continue
            step = event.step
            print(f"step {step.step}: at ({step.arrived.x}, {step.arrived.y})")
            # Feedback names the step it is about: praise that comes longer after the robot
            # moved on than the trainer's slowest reaction (StartTask's reaction, 0.8 s unset)
            # is refused (FAILED_PRECONDITION) rather than credited to the wrong action.
            try:
                learner.feedback(session.session_id, text="good job!", step=step.step)
            except grpc.RpcError as exc:
                if exc.code() != grpc.StatusCode.FAILED_PRECONDITION:
                    raise
                print("  too late for that step")
            steps += 1
            if steps == args.steps:
                break
        events.cancel()  # type: ignore[no-untyped-call]  # grpc-stubs leave it untyped

        # Finish may ask for more episodes (RESTARTING), or ask a question about a place
        # (ASKING: learner.answer(session_id, yes) answers it); another Finish declines it.
        finished = learner.finish(session.session_id)
        while finished.status in (
            learner_pb2.SESSION_STATUS_RESTARTING,
            learner_pb2.SESSION_STATUS_ASKING,
        ):
            finished = learner.finish(session.session_id)
    print("learned:", " | ".join(finished.learned) or "nothing")


if __name__ == "__main__":
    main()
