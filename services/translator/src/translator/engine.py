"""Translation as the service offers it: text and allowed propositions in, ranked formulas out.

Writes out the text's contractions and corrects its misspellings against the model's words and
the environment's places (``spelling.py``), lifts it (``lifting.py``), decodes with the
grammar-constrained beam of the ensemble (``decode.py``), puts the propositions back, and
returns candidates unique after canonical printing of their normal form (``a & b`` and
``b & a`` are one candidate), best first, each with its score: its log-probability under the
members' mixture. Text that names no allowed proposition still gets candidates, over ``true``
and ``false`` only, with low scores: never an error.
"""

from __future__ import annotations

import copy
import random
import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ling.errors import InvalidArgument, quote
from ling.gltl.formula import Formula, FormulaError, check_limits, normal_form, to_infix, to_prefix
from ling.gltl.parser import parse, parse_prefix
from ling.limits import MAX_CANDIDATES, check_range, check_text
from translator.calibration import confidences
from translator.corpus import Pair, lifted_pair, rename
from translator.decode import Grammar, beam_search
from translator.ensemble import Ensemble
from translator.lifting import SYNONYMS, lift, place_words, words
from translator.macros import NUMBER_WORDS, normalise_numbers
from translator.model import UNK, Seq2Seq, Vocabulary, parameter_count
from translator.spelling import Speller, expand_contractions
from translator.training import fit, load, save, source_ids
from translator.unknown import unknown_places


@dataclass(frozen=True)
class Candidate:
    formula: Formula
    log_probability: float
    confidence: float  # calibrated: the chance that it is the formula meant (calibration.py)

    @property
    def text(self) -> str:
        return to_infix(self.formula)

    @property
    def prefix(self) -> str:
        return to_prefix(self.formula)


#: The candidates a beam is decoded for at the least (and calibrated for): a request for fewer
#: gets the first of the same beam, with the same confidences.
CALIBRATED_K = 5


def beam_width(k: int) -> int:
    """Beams for k candidates: two spare, for hypotheses that turn out one formula in normal
    form (rare since the targets are in normal form). Against a beam of 2k: the same top-1 on
    every split and the same top-5 by sentence, 3 points less top-5 by pattern type, a third
    less time at k = 5 (docs/benchmarks.md)."""
    return k + 2


class Translator:
    """An ensemble of models over one pair of vocabularies (``training.train_ensemble``)."""

    def __init__(
        self,
        models: list[Seq2Seq],
        source: Vocabulary,
        target: Vocabulary,
        meta: dict[str, Any],
    ) -> None:
        self.models, self.source, self.target, self.meta = models, source, target, meta
        self.grammar, self.ensemble = Grammar(target), Ensemble(models)
        self.speller = Speller([*source.tokens, *NUMBER_WORDS])
        self._learned_keys: set[tuple[str, str]] | None = None

    @property
    def parameters(self) -> int:
        return sum(parameter_count(model) for model in self.models)

    @classmethod
    def load(cls, path: Path) -> Translator:
        return cls(*load(path))

    def save(self, path: Path) -> None:
        save(path, self.models, self.source, self.target, self.meta)

    @property
    def learned(self) -> list[tuple[str, str]]:
        """The (text, formula) pairs it was fine-tuned on since the checkpoint it started from,
        each once (``learn``)."""
        return [(text, formula) for text, formula in self.meta.get("learned", [])]

    def knows(self, text: str, formula: Formula) -> bool:
        """Whether it learned (text, formula), by ``learned_key``: the same pair shared again,
        or confirmed once more, is not learned twice."""
        if self._learned_keys is None:
            self._learned_keys = {learned_key(t, parse(f)) for t, f in self.learned}
        return learned_key(text, formula) in self._learned_keys

    def normalised(self, text: str, propositions: Iterable[str]) -> str:
        """``text`` as the model reads it: contractions written out, misspelt words corrected
        to the model's words and the places of ``propositions``."""
        tokens = words(expand_contractions(text))
        return " ".join(self.speller.correct(tokens, place_words(propositions)))

    def taught_pair(self, text: str, formula: Formula, propositions: list[str]) -> Pair:
        """The lifted training pair of a taught (text, formula), normalised as a request is;
        InvalidArgument when the formula names a place the text never mentions, for there is
        then nothing to learn from it."""
        normalised = self.normalised(text, propositions)
        pair = lifted_pair(
            normalised, formula, propositions, "taught", synonyms=dict(SYNONYMS), plurals=True
        )
        if pair is None:
            raise InvalidArgument(
                "formula",
                f"{to_infix(formula)!r} uses a proposition that {quote(text)} never mentions",
            )
        return pair

    def unknown_places(
        self, text: str, propositions: Iterable[str], acted_on: bool = False
    ) -> list[str]:
        """The places ``text`` names that ``propositions`` lack (``unknown.py``; with
        ``acted_on``, those it says to go to, touch or keep off), clause by clause: "the
        garage, the fridge" is two places, not a fridge described."""
        propositions = list(propositions)
        found: list[str] = []
        for clause in _CLAUSES.split(text):
            lifted = lift(self.normalised(clause, propositions), propositions)
            tokens = normalise_numbers(lifted.tokens)
            found += unknown_places(tokens, self.source.ids, acted_on)
        return list(dict.fromkeys(found))

    def translate(self, text: str, propositions: Iterable[str], k: int = 5) -> list[Candidate]:
        """The k best candidates; InvalidArgument names the TranslateRequest field that is
        wrong (``text``, ``top_k``)."""
        check_text("text", text)
        check_range("top_k", k, 1, MAX_CANDIDATES)
        return self.readings(text, propositions, beam_width(max(k, CALIBRATED_K)))[:k]

    def readings(self, text: str, propositions: Iterable[str], width: int) -> list[Candidate]:
        """Every formula of a beam of ``width``, best first, each with its confidence: the
        softmax of their scores at the model's temperature (``calibration.py``)."""
        propositions = list(propositions)
        lifted = lift(self.normalised(text, propositions), propositions)
        ids = source_ids(self.source, lifted.tokens) or [self.source.id(UNK)]
        atoms = set(lifted.placeholders) | {"true", "false"}
        hypotheses = beam_search(self.ensemble, ids, self.target, self.grammar, atoms, width=width)
        seen: dict[str, tuple[Formula, float]] = {}
        for hyp in hypotheses:
            formula = normal_form(rename(parse_prefix(" ".join(hyp.tokens)), lifted.placeholders))
            try:  # merging chains can nest a candidate one level deeper than it was decoded
                check_limits(formula)
            except FormulaError:
                continue
            seen.setdefault(to_infix(formula), (formula, hyp.log_probability))
        scores = [score for _, score in seen.values()]
        sure = confidences(scores, float(self.meta.get("temperature", 1.0)))
        return [
            Candidate(formula, score, confidence)
            for (formula, score), confidence in zip(seen.values(), sure, strict=True)
        ]


def learned_key(text: str, formula: Formula) -> tuple[str, str]:
    """What tells two learned pairs apart: the text's words (lowercase, contractions written
    out, punctuation dropped) and the formula's normal form."""
    return " ".join(words(expand_contractions(text))), to_infix(normal_form(formula))


#: What ends a clause: a describing word never reaches across it.
_CLAUSES = re.compile(r"[,;:.!?]")

#: Per taught pair and round of ``learn``: its copies, and the corpus pairs replayed with it.
#: With 28 replayed rather than 4, the taught pair came out first in 4 rounds instead of 6, and
#: held-out top-1 lost under a point on three splits (docs/benchmarks.md).
_COPIES, _REPLAYED = 4, 28


def learn(
    translator: Translator,
    taught: list[tuple[str, Formula, list[str]]],
    replay: list[Pair],
    seed: int = 0,
    max_rounds: int = 20,
) -> Translator:
    """A fine-tuned copy that ranks each taught (text, formula, propositions) first.

    Trains on copies of the taught pairs mixed with seven times as many replayed corpus pairs
    (so that what was known is not forgotten), one step per taught pair a round, until every
    taught text translates top-1 to its formula or ``max_rounds`` pass; each pair is recorded as
    learned (``Translator.learned``) either way, once, for one the model cannot take in
    ``max_rounds`` would cost as much again each time it came. The original is untouched: the
    caller swaps the copy in when it is ready.
    """
    models = [copy.deepcopy(model) for model in translator.models]
    lifted_pairs = [translator.taught_pair(text, formula, props) for text, formula, props in taught]
    rng = random.Random(seed)
    wanted = [(text, to_infix(normal_form(formula)), props) for text, formula, props in taught]
    meta = {**translator.meta, "version": int(translator.meta.get("version", 0)) + 1}
    candidate = Translator(models, translator.source, translator.target, meta)

    def first(text: str, want: str, props: list[str]) -> bool:
        found = candidate.translate(text, props, k=1)
        return bool(found) and found[0].text == want

    for round_ in range(max_rounds):
        if all(first(text, want, props) for text, want, props in wanted):
            break
        batch = lifted_pairs * _COPIES + rng.sample(
            replay, min(len(replay), _REPLAYED * len(lifted_pairs))
        )
        for model in models:
            fit(
                model,
                batch,
                translator.source,
                translator.target,
                epochs=1,
                seed=seed + round_,
                lr=1e-3,
                batch_size=_COPIES + _REPLAYED,
            )
        candidate.ensemble = Ensemble(models)  # the stacked weights are copies: restack
    learned, added = [list(pair) for pair in translator.learned], set()
    for (text, want, _), (_, formula, _) in zip(wanted, taught, strict=True):
        key = learned_key(text, formula)
        if key not in added and not translator.knows(text, formula):
            added.add(key)
            learned.append([text, want])
    meta["learned"] = learned
    return candidate
