"""``python -m robot_adapter``: one simulated robot on the bus (no gRPC server).

Its liveliness token is ``ling/v1/alive/robot-adapter/<LING_ROBOT_ID>``.
"""

from __future__ import annotations

import sys

from ling.service import Parts, run
from robot_adapter.body import Body, GridBody
from robot_adapter.bridge import RobotBridge
from robot_adapter.config import RobotAdapterSettings


def build(parts: Parts[RobotAdapterSettings]) -> None:
    settings = parts.settings
    body: Body
    if settings.robot_body == "pybullet":
        from robot_adapter.kuri import KuriSim

        body = KuriSim(settings.environment, settings.start, settings.real_time_factor)
    else:
        body = GridBody(settings.environment, settings.start)
    parts.on_close(body.close)
    bridge = RobotBridge(
        parts.session,
        settings.robot_id,
        body,
        settings.state_period,
        settings.queue_limit,
        settings.fleet,
    )
    bridge.start()
    parts.on_close(bridge.stop)


def main() -> int:
    return run(RobotAdapterSettings, build, __doc__ or "")


if __name__ == "__main__":
    sys.exit(main())
