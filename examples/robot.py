"""Ask a robot adapter where it is and move it, over the bus (Zenoh), with the robot client.

python examples/robot.py --zenoh tls/127.0.0.1:7447 kuri-1
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from ling.bus import BusConfig, open_session
from ling.env import Action
from ling.robot.v1 import robot_pb2
from ling.security import pki
from ling_client import RobotClient


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("robot", help="the robot's id")
    parser.add_argument("--zenoh", default="tls/127.0.0.1:7447", help="a router's endpoint")
    parser.add_argument(
        "--pki",
        type=Path,
        default=Path(os.environ.get("LING_PKI_DIR", "var/pki")),
        help="the fleet's certificates: the learner's is learner.crt (ling certs init)",
    )
    args = parser.parse_args()

    # The caller owns the Zenoh session; the client asks the robot's queryables through it and
    # raises RobotUnreachable when the robot does not answer in time. The router lets only the
    # learner command a robot: this example joins with the learner's certificate, in its stead.
    bus = BusConfig(mode="client", connect=(args.zenoh,))
    with (
        open_session(bus, pki.credentials(args.pki, "learner")) as session,
        RobotClient(session, args.robot, timeout=20) as robot,
    ):
        env = robot.environment()
        print(f"{args.robot} is in {env.name}, {env.width} x {env.height} cells")
        state = robot.state()
        print(f"at ({state.cell.x}, {state.cell.y}), step {state.step}")
        placed = robot.place((0, 0))  # pick it up and put it in a corner
        print(f"placed at ({placed.cell.x}, {placed.cell.y})")
        # Commands count per session: ours goes on from the robot's count if it last executed
        # one of ours, else from 1. The result answers that session and number.
        ours = placed.last_sequence if placed.last_session_id == "example" else 0
        result = robot.execute(Action.UP, ours + 1, session_id="example")
        status = robot_pb2.ActionStatus.Name(result.status)
        print(f"UP: {status}, now at ({result.state.cell.x}, {result.state.cell.y})")


if __name__ == "__main__":
    main()
