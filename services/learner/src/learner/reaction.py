"""Which step a trainer's feedback is about: people react hundreds of milliseconds late.

A trainer's judgement of an action arrives some delay after the robot showed it: 0.2 to 0.8 s
(Knox 2012, quoted in sec. 3.3.1 for real-time COACH). The seed's account of TAMER (sec. 1.1)
credits each past step t-k with the probability that the delay fell in it,
c_{t-k} = integral of f over that step. Steps there last a fraction of a second; ours last as
long as the trainer's pause, and what a person reacts to is the change on screen, the moment a
step is shown, not any moment it stays. So the delay is measured from each step's showing: a
step shown between ``max_seconds`` and ``min_seconds`` before the feedback was given (its
arrival less the age its client measured) is one it may be about, and the uniform delay makes
each such step equally likely. When none is (the trainer was slower than ``max_seconds``, or
quicker than ``min_seconds`` about a step that stayed long), the step on screen
``min_seconds`` before it was given takes it all.

Feedback that says which step it is about (a console sends the step it showed) is credited to
that step alone, while the step was on screen within ``max_seconds`` of the feedback.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

MAX_REACTION_SECONDS = 10.0  # no judgement arrives later than this
# What a client adds before its feedback reaches the session, remembered for: a command line's
# start (``ling good``, 1 to 1.5 s), a translation, a turn's wait.
CLIENT_SECONDS = 2.0
MAX_REMEMBERED_STEPS = 16  # the steps a session keeps for late feedback, at most


@dataclass(frozen=True)
class Reaction:
    """A trainer's reaction time: uniform between ``min_seconds`` and ``max_seconds``."""

    min_seconds: float = 0.2
    max_seconds: float = 0.8

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_seconds <= self.max_seconds <= MAX_REACTION_SECONDS:
            raise ValueError(
                f"a reaction time needs 0 <= min ({self.min_seconds:g} s) <= max "
                f"({self.max_seconds:g} s) <= {MAX_REACTION_SECONDS:g} s"
            )

    def remembered_steps(self, step_seconds: float) -> int:
        """How many of the latest steps feedback may be about, when steps come at least
        ``step_seconds`` apart: those shown within ``max_seconds`` and ``CLIENT_SECONDS`` of
        its arrival, and the one before them (still on screen then)."""
        if step_seconds <= 0:
            return MAX_REMEMBERED_STEPS
        reach = self.max_seconds + CLIENT_SECONDS
        return min(math.floor(reach / step_seconds) + 2, MAX_REMEMBERED_STEPS)

    def before(self, shown: Sequence[float], at: float) -> bool:
        """Whether feedback given ``at`` may be about a step older than all of ``shown``."""
        return not shown or at - self.min_seconds < shown[0]

    def credits(self, shown: Sequence[float], at: float) -> dict[int, float]:
        """Steps ago (0: the latest) -> share of feedback given ``at``, given when each
        remembered step was shown (oldest first; times in seconds on one clock)."""
        latest = len(shown) - 1
        judged = [
            latest - i
            for i, t in enumerate(shown)
            if self.min_seconds <= at - t <= self.max_seconds
        ]
        if judged:
            return {ago: 1.0 / len(judged) for ago in judged}
        on_screen = [i for i, t in enumerate(shown) if t <= at - self.min_seconds]
        return {latest - on_screen[-1]: 1.0} if on_screen else {}

    def on_screen_within(self, shown: Sequence[float], ago: int, at: float) -> bool:
        """Whether the step ``ago`` steps back was on screen within ``max_seconds`` before
        ``at``: it is the latest, or the step after it came no earlier."""
        return ago == 0 or shown[len(shown) - ago] >= at - self.max_seconds
