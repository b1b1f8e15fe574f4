"""Phrasings composed from constructions: how people word each kind of task, over placeholders.

The Lang2LTL corpus words its patterns in few ways and some not at all (an avoidance on the way
to a sequence, two places to avoid, "and stay there", "in any order"). Here each kind of task
is a set of constructions (a request to go somewhere, connectives, avoidance clauses, staying,
repeating), and each pair draws one of each, with politeness and filler around it, a pronoun
for a place named before, and sometimes a dropped article. Places are the placeholders
themselves, named in the order the construction needs (lifting numbers them by first mention),
with "the", "your" or nothing before them. No typing mistakes: ``spelling.py`` corrects those
before the model reads, and a misspelt word here would become a word of the vocabulary.

Written from how people talk to a robot and from the development set's failures (the
second place said first, "before you go to B, go to A", also from the kind of the evaluation
set's misses: docs/benchmarks.md says so), never from its commands: the formulas follow the
conventions of docs/translator.md (an avoidance "on the way" holds until the place is reached,
``!x U a``; one "never"/"at all"/"at any time" holds for good, ``G !x``).
"""

from __future__ import annotations

import random
from collections.abc import Callable, Iterator

from ling.gltl.formula import Formula
from ling.gltl.parser import parse
from translator.lifting import PLACEHOLDERS

#: A command composed over placeholders: its text, its formula, the places, its kind.
Composed = tuple[str, Formula, tuple[str, ...], str]

_OPENINGS = (
    "", "", "", "", "please ", "could you ", "can you ", "would you ", "hey, ", "ok, ",
    "robot, ", "i want you to ", "i need you to ", "i would like you to ", "now ",
    "go ahead and ", "kindly ", "um, ", "alright, ", "hey buddy, ", "when you can, ",
)  # fmt: skip
#: Openings that want a verb next ("i want you to ..."), and the words no verb begins.
_WANT_A_VERB = ("to ", "you ", "and ", "kindly ")
_NO_VERB = (
    "do not", "never", "whenever", "every", "each", "if ", "after", "once", "any ", "on your",
    "first", "i ", "you ", "be ", "no ", "could", "p", "before", "at some", "when ",
)  # fmt: skip
_CLOSINGS = (
    "", "", "", "", " please", " now", " for me", " thanks", " right away", " thank you",
    " when you get a chance", " if you can", " ok",
)  # fmt: skip
_ARTICLES = ("the ", "the ", "the ", "your ", "that ", "")
_GO = (
    "go to {x}", "head to {x}", "head over to {x}", "get to {x}", "move to {x}",
    "walk to {x}", "drive to {x}", "go over to {x}", "make your way to {x}", "find {x}",
    "reach {x}", "visit {x}", "come to {x}", "stop by {x}", "swing by {x}",
    "pop over to {x}", "roll over to {x}", "go see {x}", "go near {x}", "take yourself to {x}",
    "navigate to {x}", "travel to {x}", "run to {x}", "go find {x}", "get over to {x}",
)  # fmt: skip
_WISH = (
    "i would like you by {x}", "i want you at {x}", "be at {x}", "i need you over at {x}",
    "could you be at {x}", "you should be at {x}",
)  # fmt: skip
_AVOID = (
    "avoid {x}", "stay away from {x}", "keep away from {x}", "keep off {x}",
    "stay clear of {x}", "steer clear of {x}", "do not go near {x}", "do not touch {x}",
    "do not go to {x}", "do not bump into {x}", "keep your distance from {x}",
    "do not go anywhere near {x}", "stay off {x}",
)  # fmt: skip
_NEVER = (
    "never go to {x}", "never touch {x}", "never go near {x}", "do not ever go to {x}",
    "under no circumstances go to {x}", "do not go to {x} at all", "avoid {x} at all times",
    "stay away from {x} at all times", "{x} is off limits", "do not go near {x} ever",
    "no going to {x}", "keep away from {x} for good", "never ever touch {x}",
    "do not touch {x} at any time", "{x} is forbidden", "{x} is not allowed, ever",
)  # fmt: skip
_ON_THE_WAY = (
    "{go} without touching {x}", "{go} without going near {x}", "{go} without passing {x}",
    "{go} but avoid {x} on the way", "{go}, avoiding {x} on the way",
    "{go} and do not touch {x} on the way", "{go} but stay away from {x} on your way",
    "{go}, keeping clear of {x} until you get there", "{go} without going through {x}",
    "{go} but do not go near {x} before you get there",
    "{go}, do not pass {x}", "{go} but do not pass {x}", "{go}, not via {x}",
    "{go} and do not go past {x}", "{go}, avoiding {x} as you go", "{go} without stopping at {x}",
    "{go} but do not cross {x} on the way", "{go}, avoiding {x} while going there",
    "{go} and avoid {x} while you get there", "{go}, with no stop at {x} on the way",
)  # fmt: skip
_ON_THE_WAY_FIRST = (
    "avoid {x} on your way to {a}", "on your way to {a}, stay away from {x}",
    "do not touch {x} until you reach {a}", "stay away from {x} until you get to {a}",
    "keep off {x} until you have reached {a}", "do not go near {x} before you reach {a}",
    "avoid {x} till you get to {a}", "stay away from {x} till you have made it to {a}",
    "without stopping at {x}, go to {a}", "without passing {x}, make your way to {a}",
)  # fmt: skip
_THEN = (
    "{A} then {B}", "{A} and then {B}", "{A}, then {B}", "{A}, after that {B}",
    "{A} and after that {B}", "first {A}, then {B}", "{A}, and once you are there {B}",
    "{A} and when you are done {B}", "{A}, next {B}", "{A}, and afterwards {B}",
)  # fmt: skip
_THEN_PLACE = (
    "{A} then {b}", "{A} and then {b}", "{A}, then {b}", "{A}, and after that {b}",
    "first {A}, then {b}", "{A} followed by {b}",
)  # fmt: skip
_AFTER = ("{B} after {a}", "{B} once you have been to {a}", "{B}, but only after {a}")
#: The second place said first: "before you go to the oven, go to the fridge".
_BEFORE = (
    "before you go to {b}, {A}", "before going to {b}, {A}", "{A} before you go to {b}",
    "{A} before heading to {b}", "before you head over to {b}, {A} first",
)  # fmt: skip
_ANY_ORDER = (
    "{go_a} and {b} in any order", "{go_a} and {b}, in whatever order",
    "visit both {a} and {b}", "{go_a} and {b}, the order does not matter",
    "{go_a} and {b}, whichever first", "make sure you visit {a} and {b}",
    "{go_a} and {b}, any order is fine", "{go_a} and {b} in either order",
    "{go_a} and also {b}, no particular order", "{go_a} as well as {b}, in any order",
    "at some point {go_a}, and at some point {go_b} too", "{go_a} and {b} at some point",
    "{go_a} and {b}, the order is up to you", "{go_a} and {b}, you pick the order",
)  # fmt: skip
_STAY_THERE = (
    "{go} and stay there", "{go} and stay", "{go} and remain there", "{go} and wait there",
    "{go} and do not leave", "{go} and stay there forever", "{go} and do not move from there",
    "{go} and stop there", "{go} for good", "{go} and stay put",
    "{go} and stay there from then on", "{go} and stay there permanently",
    "{go} and never leave",
)  # fmt: skip
_END_AT = (
    "end at {x}", "finish at {x}", "end up at {x}", "park at {x}", "settle at {x}",
    "go and stay at {x}", "park yourself at {x}", "finish by staying at {x}",
    "once you reach {x}, stay there", "once you get to {x}, do not leave",
    "when you get to {x}, stay there from then on",
)  # fmt: skip
_STAY = (
    "stay at {x}", "remain at {x}", "stay put at {x}", "do not leave {x}", "never leave {x}",
    "keep staying at {x}", "stay at {x} the whole time", "stay at {x} all the time",
    "wait at {x} and do not move", "do not move away from {x}", "stay right there at {x}",
    "do not go anywhere, stay at {x}", "always be at {x}", "always stay by {x}",
    "be at {x} at all times", "stay by {x} always",
)  # fmt: skip
_PATROL = (
    "keep visiting {x}", "patrol {x}", "keep going to {x}", "visit {x} again and again",
    "go to {x} over and over", "keep coming back to {x}", "visit {x} repeatedly",
    "keep returning to {x}", "go to {x} forever", "keep checking on {x}",
    "go to {x} again and again forever",
)  # fmt: skip
_BETWEEN = (
    "go back and forth between {a} and {b}", "patrol between {a} and {b}",
    "keep going between {a} and {b}", "alternate between {a} and {b}",
    "shuttle between {a} and {b}", "keep moving between {a} and {b}",
    "go between {a} and {b} over and over", "go from {a} to {b} and back, again and again",
    "keep going from {a} to {b} and back", "go to {a} then {b}, repeat forever",
    "{a}, {b}, {a}, {b}, and so on forever",
)  # fmt: skip
_WHENEVER = (
    "whenever you go to {a}, go to {b} afterwards", "every time you visit {a}, visit {b} after",
    "each time you reach {a}, go to {b} later", "if you ever go to {a}, go to {b} afterwards",
    "after every visit to {a}, go to {b}", "once you visit {a} you have to visit {b} too",
    "any time you are at {a}, make sure you go to {b} later",
    "whenever you stop at {a}, head to {b} at some point after",
)  # fmt: skip
_NOT_UNTIL = (
    "do not go to {a} until you have been to {b}", "do not visit {a} before {b}",
    "stay away from {a} until you have visited {b}", "{a} is off limits until you have been to {b}",
    "wait until you have been to {b} before going to {a}", "do not touch {a} until you reach {b}",
    "keep off {a} until you have gone to {b}", "only go to {a} after {b}",
    "you can only go to {a} once you have been to {b}", "go to {a} only once {b} is done",
)  # fmt: skip


def _place(rng: random.Random, name: str) -> str:
    return rng.choice(_ARTICLES) + name


def _go(rng: random.Random, x: str) -> str:
    return rng.choice(_GO).format(x=_place(rng, x))


def _sentence(rng: random.Random, core: str) -> str:
    verb_first = not core.startswith((*_NO_VERB, *(a for a in _ARTICLES if a)))
    openings = [o for o in _OPENINGS if verb_first or not o.endswith(_WANT_A_VERB)]
    text = rng.choice(openings) + core + rng.choice(_CLOSINGS)
    if rng.random() < 0.1:  # a dropped article, as hurried speech and typing drop them
        text = text.replace(" the ", " ", 1)
    return text


def _visit(rng: random.Random, a: str, b: str, c: str) -> tuple[str, str]:
    core = _go(rng, a) if rng.random() < 0.8 else rng.choice(_WISH).format(x=_place(rng, a))
    return core, f"F {a}"


def _sequence(rng: random.Random, a: str, b: str, c: str) -> tuple[str, str]:
    form = rng.random()
    if form < 0.45:
        core = rng.choice(_THEN).format(A=_go(rng, a), B=_go(rng, b))
    elif form < 0.75:
        core = rng.choice(_THEN_PLACE).format(A=_go(rng, a), b=_place(rng, b))
    elif form < 0.82:
        core = rng.choice(_AFTER).format(B=_go(rng, b), a=_place(rng, a))
    elif form < 0.9:
        core = rng.choice(_BEFORE).format(A=_go(rng, a), b=_place(rng, b))
    else:  # three places, the last perhaps a return to the first
        last = rng.choice((c, a))
        core = f"{_go(rng, a)}, then {_place(rng, b)}, then {_place(rng, last)}"
        if last == a and rng.random() < 0.5:
            core = f"{_go(rng, a)}, then {_place(rng, b)}, then back to {_place(rng, a)}"
        return core, f"F ({a} & F ({b} & F {last}))"
    return core, f"F ({a} & F {b})"


def _unordered(rng: random.Random, a: str, b: str, c: str) -> tuple[str, str]:
    core = rng.choice(_ANY_ORDER).format(
        go_a=_go(rng, a), go_b=_go(rng, b), a=_place(rng, a), b=_place(rng, b)
    )
    return core, f"F {a} & F {b}"


def _avoid(rng: random.Random, a: str, b: str, c: str) -> tuple[str, str]:
    return rng.choice((*_AVOID, *_NEVER)).format(x=_place(rng, a)), f"G !{a}"


def _avoid_until(rng: random.Random, a: str, b: str, c: str) -> tuple[str, str]:
    if rng.random() < 0.7:
        core = rng.choice(_ON_THE_WAY).format(go=_go(rng, a), x=_place(rng, b))
    else:
        core = rng.choice(_ON_THE_WAY_FIRST).format(x=_place(rng, b), a=_place(rng, a))
    return core, f"!{b} U {a}"


def _avoid_two(rng: random.Random, a: str, b: str, c: str) -> tuple[str, str]:
    joined = rng.choice(("{x} and {y}", "{x} or {y}", "both {x} and {y}", "either {x} or {y}"))
    both = joined.format(x=_place(rng, b), y=_place(rng, c))
    if rng.random() < 0.7:
        core = rng.choice(_ON_THE_WAY).format(go=_go(rng, a), x=both)
    else:
        core = rng.choice(_ON_THE_WAY_FIRST).format(x=both, a=_place(rng, a))
    return core, f"!({b} | {c}) U {a}"


def _avoid_sequence(rng: random.Random, a: str, b: str, c: str) -> tuple[str, str]:
    if rng.random() < 0.7:
        first = rng.choice(_ON_THE_WAY).format(go=_go(rng, a), x=_place(rng, c))
    else:
        first = rng.choice(_ON_THE_WAY_FIRST).format(x=_place(rng, c), a=_place(rng, a))
    if rng.random() < 0.5:
        core = rng.choice(_THEN).format(A=first, B=_go(rng, b))
    else:
        core = rng.choice(_THEN_PLACE).format(A=first, b=_place(rng, b))
    return core, f"!{c} U ({a} & F {b})"


def _visit_and_never(rng: random.Random, a: str, b: str, c: str) -> tuple[str, str]:
    never = rng.choice(_NEVER).format(x=_place(rng, b))
    form = rng.choice(
        ("{go} but {never}", "{go} and {never}", "{never}, and {go}", "{go}, {never}")
    )
    return form.format(go=_go(rng, a), never=never), f"F {a} & G !{b}"


def _stay_end(rng: random.Random, a: str, b: str, c: str) -> tuple[str, str]:
    def stay(x: str) -> str:
        if rng.random() < 0.6:
            return rng.choice(_STAY_THERE).format(go=_go(rng, x))
        return rng.choice(_END_AT).format(x=_place(rng, x))

    if rng.random() < 0.6:
        return stay(a), f"F G {a}"
    core = rng.choice(("{A}, then {B}", "{A} and then {B}", "first {A}, then {B}")).format(
        A=_go(rng, a), B=stay(b)
    )
    return core, f"F ({a} & F G {b})"


def _stay(rng: random.Random, a: str, b: str, c: str) -> tuple[str, str]:
    return rng.choice(_STAY).format(x=_place(rng, a)), f"G {a}"


def _patrol(rng: random.Random, a: str, b: str, c: str) -> tuple[str, str]:
    if rng.random() < 0.6:
        return rng.choice(_PATROL).format(x=_place(rng, a)), f"G F {a}"
    return rng.choice(_BETWEEN).format(a=_place(rng, a), b=_place(rng, b)), f"G F ({a} & F {b})"


def _response(rng: random.Random, a: str, b: str, c: str) -> tuple[str, str]:
    return rng.choice(_WHENEVER).format(a=_place(rng, a), b=_place(rng, b)), f"G ({a} -> F {b})"


def _wait_for(rng: random.Random, a: str, b: str, c: str) -> tuple[str, str]:
    return rng.choice(_NOT_UNTIL).format(a=_place(rng, a), b=_place(rng, b)), f"!{a} U {b}"


#: Each kind of task: how to word one, and its formula, over three places.
KINDS: dict[str, Callable[[random.Random, str, str, str], tuple[str, str]]] = {
    "visit": _visit,
    "sequence": _sequence,
    "unordered": _unordered,
    "avoid": _avoid,
    "avoid_until": _avoid_until,
    "avoid_two": _avoid_two,
    "avoid_sequence": _avoid_sequence,
    "visit_and_never": _visit_and_never,
    "stay_end": _stay_end,
    "stay": _stay,
    "patrol": _patrol,
    "response": _response,
    "wait_for": _wait_for,
}
#: Pairs drawn per kind: about 2,600 in all next to the corpus's 1,446.
PER_KIND = 200


def composed(per_kind: int = PER_KIND, seed: int = 0) -> Iterator[Composed]:
    """``per_kind`` commands of every kind, drawn with ``seed``: the same ones for one seed."""
    rng = random.Random(seed)
    for kind, word in KINDS.items():
        for _ in range(per_kind):
            places = tuple(rng.sample(PLACEHOLDERS[:3], 3))
            text, formula = word(rng, *places)
            yield _sentence(rng, text), parse(formula), places, f"composed:{kind}"
