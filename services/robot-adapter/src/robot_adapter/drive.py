"""The differential-drive control law of one grid move (pure maths, unit-tested).

Turn in place until facing the move's heading, then drive toward the target cell's centre with
proportional speed and heading correction, and report arrival within a tolerance. Speeds are
the Kuri's: at most 0.3 m/s and 1.5 rad/s (docs/design.md); wheels 0.175 m apart, radius 0.035 m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from robot_adapter.body import Pose

WHEEL_RADIUS = 0.035
WHEEL_BASE = 0.175
MAX_SPEED = 0.3  # m/s
MAX_TURN = 1.5  # rad/s
FACING = 0.08  # rad: turn in place until the heading error is below this
K_TURN = 4.0
K_DRIVE = 1.5


@dataclass(frozen=True)
class WheelCommand:
    left: float  # wheel angular velocity, rad/s
    right: float


def wrap(angle: float) -> float:
    """An angle in (-pi, pi]."""
    return math.atan2(math.sin(angle), math.cos(angle))


def wheels(v: float, omega: float) -> WheelCommand:
    """Wheel speeds for body speed v (m/s) and turn rate omega (rad/s), within the limits."""
    v = max(-MAX_SPEED, min(MAX_SPEED, v))
    omega = max(-MAX_TURN, min(MAX_TURN, omega))
    return WheelCommand(
        (v - omega * WHEEL_BASE / 2) / WHEEL_RADIUS, (v + omega * WHEEL_BASE / 2) / WHEEL_RADIUS
    )


def control(
    pose: Pose, goal: tuple[float, float], heading: float, tolerance: float
) -> WheelCommand | None:
    """The wheel command now, or None once the robot is within ``tolerance`` of ``goal``."""
    dx, dy = goal[0] - pose.x, goal[1] - pose.y
    distance = math.hypot(dx, dy)
    if distance < tolerance:
        return None
    # Along the move, steer at the goal itself; aiming along ``heading`` keeps the turn in place
    # well defined when the robot starts exactly on the line.
    bearing = math.atan2(dy, dx) if distance > 0.05 else heading
    error = wrap(bearing - pose.heading)
    if abs(error) > FACING:
        return wheels(0.0, K_TURN * error)
    along = distance * math.cos(error)
    return wheels(K_DRIVE * along + 0.05, K_TURN * error)
