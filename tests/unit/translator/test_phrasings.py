"""Commands composed from constructions (translator.phrasings) and their place in the corpus."""

from __future__ import annotations

from collections import Counter

from ling.gltl.formula import propositions, to_infix
from translator.corpus import corpus
from translator.lifting import PLACEHOLDERS, words
from translator.phrasings import KINDS, composed


def test_every_kind_is_composed_over_the_places_it_names() -> None:
    drawn = list(composed(per_kind=30, seed=4))
    assert Counter(pattern for *_, pattern in drawn) == {f"composed:{k}": 30 for k in KINDS}
    for text, formula, places, _ in drawn:
        named = propositions(formula)
        assert named <= set(places) <= set(PLACEHOLDERS)
        assert all(place in words(text) for place in named), (text, to_infix(formula))


def test_an_avoidance_on_the_way_ends_there_and_a_never_holds_for_good() -> None:
    for text, formula, _, pattern in composed(per_kind=40, seed=5):
        shown = to_infix(formula)
        if pattern in ("composed:avoid_until", "composed:avoid_two"):
            assert " U " in shown and "G" not in shown, text
        if pattern == "composed:visit_and_never":
            assert shown.startswith("F ") and "& G !" in shown, text


def test_one_seed_composes_the_same_commands() -> None:
    assert list(composed(per_kind=5, seed=1)) == list(composed(per_kind=5, seed=1))
    assert list(composed(per_kind=5, seed=1)) != list(composed(per_kind=5, seed=2))


def test_the_corpus_holds_the_composed_pairs_of_every_kind() -> None:
    pairs = corpus()
    kinds = Counter(p.pattern for p in pairs if p.pattern.startswith("composed:"))
    assert set(kinds) == {f"composed:{k}" for k in KINDS}
    assert min(kinds.values()) >= 150  # of 200 drawn: repeats are dropped
