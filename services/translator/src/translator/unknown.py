"""Knowing what it does not know: the places a command names that its environment lacks.

After spelling and lifting, a place the environment has is a placeholder, and the model knows
the corpus's other words; a word it does not know that stands where a place is named, right
after "the", "to", "by", "your" and the like (or one word after a determiner: "the front
door"), is taken for a place it does not have ("go to the bathroom", "the sofa" in a room with
no couch). Such a command gets that answer instead of formulas over the places it does know or
over true/false: the part it cannot place would otherwise be silently dropped. Words it does
not know elsewhere ("hey buddy, pop over to the fridge", "go to the fridge quickly", "try to
dodge the oven"), words that follow "the" without naming a place ("the whole time",
``NOT_PLACES``), and words before a place it has ("the kitchen table") are left to the model.
"""

from __future__ import annotations

from collections.abc import Container, Sequence

from translator.lifting import PLACEHOLDERS

#: Words after which a noun names a thing (articles and possessives), and words after which a
#: place or a verb may come ("to the bathroom", "to hit the oven").
DETERMINERS = frozenset(
    {"the", "this", "that", "these", "those", "my", "your", "our", "his", "her", "their"}
)
#: Verbs whose object is a place, in every form ("keep visiting the bathroom", "reached the
#: lamp"): a verb's place is the same place whatever its tense.
PLACE_VERBS = frozenset(
    {
        "visit", "visits", "visited", "visiting", "reach", "reaches", "reached", "reaching",
        "avoid", "avoids", "avoided", "avoiding", "touch", "touches", "touched", "touching",
    }
)  # fmt: skip
INTRODUCERS = DETERMINERS | PLACE_VERBS | {
    "to", "at", "by", "near", "from", "into", "onto", "toward", "towards", "past", "around",
    "beside", "behind", "of",
}  # fmt: skip


#: Words that follow "the" or "your" in commands without naming a place: time, manner, route,
#: the robot and its home (written from how commands are phrased, not from any test set).
NOT_PLACES = frozenset(
    {
        "time", "times", "moment", "while", "bit", "sec", "second", "seconds", "minute",
        "minutes", "hour", "day", "meantime", "end", "rest", "start", "beginning", "way",
        "route", "path", "trip", "journey", "order", "chance", "thing", "things", "one",
        "ones", "place", "places", "spot", "side", "corner", "middle", "area", "room",
        "house", "home", "floor", "whole", "entire", "same", "other", "next", "last", "first",
        "robot", "buddy", "friend", "job", "task", "point", "stuff", "lot", "rule", "rules",
    }
)  # fmt: skip


#: Places of a home that the corpus also words otherwise ("go through the door to p0", "move
#: through the hallway"): where a place is named, they name one the environment may lack, so
#: "go through the door to the fridge" is refused in a room without a door. The household
#: places of the model's vocabulary (the corpus has no kitchen, sofa or bathroom, which are
#: unknown words anyway; "exit" and "box" are as often things done or carried).
HOME_PLACES = frozenset({"hallway", "door"})


#: Words after which a place is one to go to, touch or keep off ("touch the lamp", "go near
#: the sink"): an unknown place after one (or after a determiner after one) makes an
#: instruction of what feedback's cue words would take for praise or blame ("never touch the
#: lamp" is no blame, but "no, not the bathroom" is).
ACTING = INTRODUCERS - DETERMINERS - {"of", "from"}


def unknown_places(
    tokens: Sequence[str], known: Container[str], acted_on: bool = False
) -> list[str]:
    """The phrases of unknown words of the lifted ``tokens`` that stand where a place is
    named, in order, each once (neighbouring unknown words are one phrase: "washing
    machine"); with ``acted_on``, only those after an ACTING word."""
    flagged = [
        _naming(tokens, i, known) and (not acted_on or _acted_on(tokens, i))
        for i in range(len(tokens))
    ]
    phrases: list[str] = []
    run: list[str] = []
    for i, token in enumerate(tokens):
        if flagged[i] or (run and not _known(token, known)):
            run.append(token)
            continue
        if run and token not in PLACEHOLDERS:  # "the kitchen p0": a place it has, described
            phrases.append(" ".join(run))
        run = []
    if run:
        phrases.append(" ".join(run))
    return list(dict.fromkeys(phrases))


def _acted_on(tokens: Sequence[str], i: int) -> bool:
    before = tokens[i - 1] if i > 0 else ""
    two = tokens[i - 2] if i > 1 else ""
    return before in ACTING or (before in DETERMINERS and two in ACTING)


def _known(token: str, known: Container[str]) -> bool:
    return (
        (token in known and token not in HOME_PLACES) or token in NOT_PLACES or not token.isalpha()
    )


def _naming(tokens: Sequence[str], i: int, known: Container[str]) -> bool:
    """Whether unknown ``tokens[i]`` stands where a place is named: right after an introducer
    (not a verb's place: "to hit the p0"), or after one word that follows a determiner and is
    no place it has ("the front door", not "the p0 quickly")."""
    if _known(tokens[i], known):
        return False
    before = tokens[i - 1] if i > 0 else ""
    after = tokens[i + 1] if i + 1 < len(tokens) else ""
    if before in INTRODUCERS:
        return before in DETERMINERS or not (after in DETERMINERS or after in PLACEHOLDERS)
    return i > 1 and tokens[i - 2] in DETERMINERS and before not in PLACEHOLDERS
