"""Translator pieces: lifting, grammar-constrained decoding, checkpoints, feedback kinds."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from ling.errors import InvalidArgument, ResourceExhausted
from ling.gltl.formula import normal_form
from ling.gltl.parser import parse, parse_prefix
from ling.knowledge.v1 import knowledge_pb2
from ling.limits import MAX_DEPTH
from translator.bus import shared_with_the_fleet
from translator.corpus import corpus
from translator.decode import ARITY, Grammar, Hypothesis, OpenMacro, beam_search
from translator.engine import Translator, learn
from translator.ensemble import Ensemble
from translator.feedback import Kind, classify
from translator.lifting import PLACEHOLDERS, lift
from translator.macros import COUNTING, END, LENGTH, compress, expand, normalise_numbers, written
from translator.model import ModelConfig, Seq2Seq, Vocabulary
from translator.served import ServedModel
from translator.training import fit, load, save, source_ids, train, train_ensemble, vocabularies

PAIRS = corpus()
SOURCE, TARGET = vocabularies(PAIRS)


def random_model(seed: int) -> Seq2Seq:
    torch.manual_seed(seed)
    model = Seq2Seq(ModelConfig(len(SOURCE), len(TARGET), embedding=16, hidden=32, copy=True))
    model.link(SOURCE, TARGET)
    return model


def test_lifting_round_trip() -> None:
    lifted = lift(
        "Go to the kitchen island, then the FRIDGE and the windows!", ["table", "fridge", "window"]
    )
    assert lifted.tokens == ("go", "to", "the", "p0", "then", "the", "p1", "and", "the", "p2")
    assert lifted.placeholders == {"p0": "table", "p1": "fridge", "p2": "window"}
    assert [lifted.unlift(t) for t in lifted.tokens][3] == "table"
    assert lift("go to the sofa", ["table"]).placeholders == {}


def test_the_corpus_is_lifted_and_well_formed() -> None:
    assert len(PAIRS) > 1_400
    for pair in PAIRS:
        parse_prefix(" ".join(pair.target))  # raises on a malformed formula
        assert not {"a", "b", "c", "d", "h"} & set(pair.target)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    words=st.lists(st.sampled_from(SOURCE.tokens[4:]), min_size=1, max_size=12),
    atoms=st.sets(st.sampled_from(["p0", "p1", "p2", "true", "false"]), min_size=1),
)
def test_constrained_decoding_never_emits_an_invalid_formula(
    seed: int, words: list[str], atoms: set[str]
) -> None:
    model = random_model(seed % 5)
    for hyp in beam_search(
        Ensemble([model]),
        SOURCE.encode(words),
        TARGET,
        Grammar(TARGET),
        atoms,
        width=4,
        max_length=30,
    ):
        formula = parse_prefix(" ".join(hyp.tokens))
        assert {t for t in hyp.tokens if t[0].islower()} <= atoms
        assert formula is not None and len(hyp.tokens) <= 30


def test_checkpoint_round_trip_gives_identical_outputs(tmp_path: Path) -> None:
    members = [random_model(1), random_model(2)]
    for model in members:
        fit(model, PAIRS[:64], SOURCE, TARGET, epochs=1, seed=0)
    path = tmp_path / "model.pt"
    save(path, members, SOURCE, TARGET, {"version": 3})
    again, source, target, meta = load(path)
    assert meta["version"] == 3 and source.tokens == SOURCE.tokens and len(again) == 2
    words = SOURCE.encode(["go", "to", "the", "p0"])
    grammar = Grammar(TARGET)
    assert beam_search(Ensemble(members), words, TARGET, grammar, {"p0"}) == (
        beam_search(Ensemble(again), words, target, grammar, {"p0"})
    )


def test_the_stacked_ensemble_steps_as_its_members_do() -> None:
    members = [random_model(1), random_model(2), random_model(3)]
    for model in members:
        fit(model, PAIRS[:64], SOURCE, TARGET, epochs=1, seed=0)
    ensemble = Ensemble(members)
    words = SOURCE.encode(["go", "to", "p1", "then", "p0"])
    tokens = torch.tensor([TARGET.id("F"), TARGET.id("&"), TARGET.id("p1")])  # three beams
    memory, (h, c) = ensemble.encode(words)
    state = (h.expand(-1, 3, -1), c.expand(-1, 3, -1))
    for _ in range(2):  # from the encoder's state, then from a state of the step's own
        logp, (h1, c1) = ensemble.step(tokens, state, memory)
        expected = []
        with torch.no_grad():
            for i, model in enumerate(members):
                src = torch.tensor([words]).expand(3, -1)
                s, k, m, _ = model.encode(src, torch.tensor([5, 5, 5]))
                logits, (h2, c2) = model.decoder.step(
                    tokens, (state[0][i], state[1][i]), s, k, m, model.copies(src)
                )
                expected.append(torch.log_softmax(logits, dim=-1))
                assert torch.allclose(h1[i], h2, atol=1e-5)
                assert torch.allclose(c1[i], c2, atol=1e-5)
        mixture = torch.stack(expected).exp().mean(dim=0).log()
        assert torch.allclose(logp, mixture, atol=1e-5)
        state = (h1, c1)


def test_learning_serves_the_fine_tuned_weights_and_leaves_the_original() -> None:
    # (the engine's "taught pair comes out first" needs a real model: bench/translate_eval.py)
    members = [random_model(4), random_model(5)]
    always = [p for p in PAIRS if p.target[:1] == ("G",)][:64]  # so that "G fridge" is ranked
    for model in members:
        fit(model, always, SOURCE, TARGET, epochs=3, seed=0)
    translator = Translator(members, SOURCE, TARGET, {"version": 1})
    text, props = "guard the fridge", ["fridge"]

    def ranked(t: Translator) -> dict[str, float]:
        return {c.text: c.log_probability for c in t.translate(text, props, k=20)}

    before = ranked(translator)
    updated = learn(translator, [(text, parse("G fridge"), props)], PAIRS[:200], max_rounds=3)
    after = ranked(updated)
    assert after == ranked(Translator(updated.models, SOURCE, TARGET, {}))  # not stale
    assert after["G fridge"] > before["G fridge"]
    assert updated.meta["version"] == 2 and ranked(translator) == before


def test_translate_puts_propositions_back_and_refuses_bad_requests(tmp_path: Path) -> None:
    model = random_model(2)
    fit(model, [p for p in PAIRS if p.target == ("F", "p0")][:80], SOURCE, TARGET, epochs=3, seed=0)
    translator = Translator([model], SOURCE, TARGET, {})
    candidates = translator.translate("go to the kitchen island", ["table", "fridge"], k=3)
    assert candidates and all(c.formula is not None for c in candidates)
    assert len({c.text for c in candidates}) == len(candidates)
    assert all("p0" not in c.text for c in candidates)
    assert translator.translate("xyzzy plugh", ["table"], k=2)  # nonsense: candidates anyway
    for text, k, field in (
        ("", 1, "text"),
        (" ", 1, "text"),
        ("a" * 1001, 1, "text"),
        ("go", 0, "top_k"),
        ("go", 99, "top_k"),
    ):
        with pytest.raises(InvalidArgument) as refused:
            translator.translate(text, ["table"], k=k)
        assert refused.value.field == field


@pytest.mark.parametrize(
    ("text", "kind"),
    [
        ("good job", Kind.PRAISE),
        ("keep going", Kind.PRAISE),
        ("yes!", Kind.PRAISE),
        ("Great!", Kind.PRAISE),
        ("no", Kind.BLAME),
        ("this is wrong", Kind.BLAME),
        ("go back", Kind.BLAME),
        ("No, it's the wrong way.", Kind.BLAME),
        ("turn left, two more steps", Kind.INSTRUCTION),
        ("One more step!", Kind.INSTRUCTION),
        ("go to the fridge", Kind.INSTRUCTION),
    ],
)
def test_feedback_kinds(text: str, kind: Kind) -> None:
    assert classify(text, ["fridge", "window"]) == kind


def test_the_trainers_own_examples_win() -> None:
    assert classify("whoo hoo!", praise=["whoo hoo"]) == Kind.PRAISE
    assert classify("meh", blame=["meh"]) == Kind.BLAME


@pytest.mark.parametrize(
    ("kind", "scope", "learned"),
    [
        (knowledge_pb2.CHANGE_KIND_PUT, knowledge_pb2.SCOPE_FLEET, True),
        (knowledge_pb2.CHANGE_KIND_SCOPE, knowledge_pb2.SCOPE_FLEET, True),  # a later Share
        (knowledge_pb2.CHANGE_KIND_PUT, knowledge_pb2.SCOPE_PRIVATE, False),
        (knowledge_pb2.CHANGE_KIND_SCOPE, knowledge_pb2.SCOPE_PRIVATE, False),  # a Revoke
        (knowledge_pb2.CHANGE_KIND_DELETE, knowledge_pb2.SCOPE_FLEET, False),
    ],
)
def test_what_the_fleet_shares_is_learned(
    kind: knowledge_pb2.ChangeKind, scope: knowledge_pb2.Scope, learned: bool
) -> None:
    change = knowledge_pb2.KnowledgeChange(
        kind=kind,
        entry=knowledge_pb2.KnowledgeEntry(command="patrol", formula="G F window", scope=scope),
    )
    assert shared_with_the_fleet(change) is learned


_LIST_PATTERNS = {
    "visit": "#visit",
    "patrolling": "#patrol",
    "global_avoidance": "#avoid",
    "sequenced_visit": "#sequence",
    "ordered_visit": "#ordered",
    "strictly_ordered_visit": "#strict",
}


def test_macros_write_out_the_corpus_formulas() -> None:
    atoms = ("p0", "p1", "p2", "p3", "p4", "true", "false")
    for pair in PAIRS:
        short = compress(pair.target, atoms)
        assert expand(short) == pair.target
        if pair.pattern.endswith("restricted_avoidance"):
            assert short[0] in COUNTING or short == ("F", "p0")  # at least once
            assert len(short) in (2, 3)
        places = len({t for t in pair.target if t in atoms})
        if pair.pattern in _LIST_PATTERNS and places > 1:
            assert short == (_LIST_PATTERNS[pair.pattern], *short[1:-1], END)
            assert len(short) == places + 2
    written = "& F & p1 U p1 & ! p1 U ! p1 F p1 F p0"
    assert " ".join(expand(("&", "#ge", "2", "p1", "F", "p0"))) == written
    assert " ".join(expand(("#ordered", "p2", "p0", END))) == "& U ! p0 p2 F p0"
    for malformed in (("#visit", "p0", "p0", END), ("#visit", "p0", END), ("#ge", "3", "#end")):
        assert expand(malformed) == malformed  # left as is: it will not parse
    # order-free patterns keep their places sorted, ordered ones in order
    visit, sequence = ("&", "F", "p0", "F", "p1"), ("F", "&", "p1", "F", "p0")
    assert compress(visit, atoms) == ("#visit", "p0", "p1", END)
    assert compress(sequence, atoms) == ("#sequence", "p1", "p0", END)


def open_macro(
    grammar: Grammar, macro: str, args: tuple[str, ...], room: int = 120
) -> torch.Tensor:
    """(V,) bool: what may follow a macro opened at depth 1 with these arguments."""
    state = OpenMacro(macro, (), 1)
    for arg in args:
        grown, _ = grammar.advance(state, TARGET.id(arg))
        assert grown is not None
        state = grown
    atoms = grammar.atoms({"p0", "p1", "p2", "p3", "p4", "true"})
    return grammar.allowed([[]], room - state.charged(), atoms, [state])[0]


def test_a_counting_macro_takes_a_count_that_fits_then_an_atom() -> None:
    grammar = Grammar(TARGET)
    ge = TARGET.id("#ge")
    p0 = grammar.atoms({"p0"})
    assert grammar.allowed([[1]], torch.tensor([LENGTH["#ge"][2]]), p0)[0, ge]
    assert not grammar.allowed([[1]], LENGTH["#ge"][2] - 1, p0)[0, ge]
    deep = grammar.allowed([[MAX_DEPTH - 3]], 120, p0)
    assert deep[0, TARGET.id("F")] and not deep[0, ge]
    counts = open_macro(grammar, "#ge", (), room=LENGTH["#ge"][3])
    assert counts.nonzero().flatten().tolist() == [TARGET.id("2"), TARGET.id("3")]
    atom = open_macro(grammar, "#ge", ("3",))
    assert atom[TARGET.id("p0")] and atom[TARGET.id("true")] and not atom[TARGET.id("F")]
    done, added = grammar.advance(OpenMacro("#ge", ("3",), 1), TARGET.id("p0"))
    assert done is None and added == 0
    assert grammar.advance(OpenMacro("#ge", (), 1), TARGET.id("3"))[1] == (
        LENGTH["#ge"][3] - LENGTH["#ge"][2]
    )


def test_a_list_macro_takes_two_to_five_distinct_places() -> None:
    grammar = Grammar(TARGET)
    atoms = grammar.atoms({"p0", "p1", "p2", "p3", "p4", "true"})
    strict, end = TARGET.id("#strict"), TARGET.id(END)
    fits = LENGTH["#strict"][2]
    assert grammar.allowed([[1]], fits, atoms)[0, strict]
    assert not grammar.allowed([[1]], fits - 1, atoms)[0, strict]
    assert not grammar.allowed([[1]], 120, grammar.atoms({"p0", "true"}))[0, strict]
    one = open_macro(grammar, "#strict", ("p0",))
    assert one[TARGET.id("p1")] and not one[TARGET.id("p0")] and not one[end]
    assert not one[TARGET.id("true")] and not one[TARGET.id("F")] and not one[grammar.eos]
    two = open_macro(grammar, "#strict", ("p0", "p1"))
    assert two[end] and two[TARGET.id("p2")]
    tight = open_macro(grammar, "#strict", ("p0", "p1"), room=LENGTH["#strict"][3] - 1)
    assert tight.nonzero().flatten().tolist() == [end]
    five = open_macro(grammar, "#strict", ("p0", "p1", "p2", "p3", "p4"))
    assert five.nonzero().flatten().tolist() == [end]


def test_the_corpus_and_the_macros_are_in_normal_form() -> None:
    for pair in PAIRS:
        formula = parse_prefix(" ".join(pair.target))
        assert normal_form(formula) == formula
    for macro, sizes in LENGTH.items():
        for n in sizes:
            args = (str(n), "p0") if macro in COUNTING else PLACEHOLDERS[:n]
            formula = parse_prefix(" ".join(written(macro, args)))
            assert normal_form(formula) == formula


def test_a_candidate_too_deep_once_normalized_is_left_out(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # (F p0 & F p1) & G...G p2 is 40 deep as decoded, 41 once its chains merge
    deep = ("&", "&", "F", "p0", "F", "p1", *["G"] * 38, "p2")
    found = [Hypothesis(deep, -0.1), Hypothesis(("F", "p0"), -0.5)]
    monkeypatch.setattr("translator.engine.beam_search", lambda *args, **kwargs: found)
    translator = Translator([random_model(0)], SOURCE, TARGET, {})
    got = translator.translate("the window, the fridge and the oven", ["window", "fridge", "oven"])
    assert [c.text for c in got] == ["F window"]


def test_a_macro_the_vocabulary_cannot_complete_is_never_opened() -> None:
    target = Vocabulary([*ARITY, "#ge", "#visit", *PLACEHOLDERS, "true", "false"])
    grammar = Grammar(target)
    allowed = grammar.allowed([[1]], 120, grammar.atoms({"p0", "p1"}))[0]
    assert not allowed[target.id("#ge")] and not allowed[target.id("#visit")]


def test_a_model_without_macro_tokens_learns_and_writes_formulas_out() -> None:
    # a checkpoint from before the macros, or with the one-token-per-count ones (#ge3)
    target = Vocabulary([*ARITY, "#ge3", *PLACEHOLDERS, "true", "false"])
    torch.manual_seed(0)
    model = Seq2Seq(ModelConfig(len(SOURCE), len(target), embedding=8, hidden=8, copy=True))
    model.link(SOURCE, target)
    pairs = [p for p in PAIRS if p.pattern in ("visit", "lower_restricted_avoidance")][:32]
    fit(model, pairs, SOURCE, target, epochs=1, seed=0)
    words = SOURCE.encode(["visit", "p0", "and", "p1"])
    hyps = beam_search(Ensemble([model]), words, target, Grammar(target), {"p0", "p1"}, width=3)
    assert hyps and not any(t.startswith("#") for h in hyps for t in h.tokens)


def test_number_words_read_alike() -> None:
    assert normalise_numbers(("visit", "p0", "twice")) == ("visit", "p0", "2", "times")
    assert source_ids(SOURCE, ["go", "to", "p0", "twice"]) == SOURCE.encode(
        ["go", "to", "p0", "2", "times"]
    )


def test_the_same_seed_trains_the_same_model() -> None:
    pairs = [p for p in corpus() if len(p.target) < 8][:40]
    first, _, _ = train(pairs, epochs=1, seed=3, embedding=8, hidden=8)
    again, _, _ = train(pairs, epochs=1, seed=3, embedding=8, hidden=8)
    for a, b in zip(first.state_dict().values(), again.state_dict().values(), strict=True):
        assert torch.equal(a, b)


def test_ensemble_members_train_in_processes_as_their_seeds_do_alone(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # three members on two cores: one process trains two of them in turn
    monkeypatch.setattr("translator.training.cores", lambda: 2)
    pairs = [p for p in corpus() if len(p.target) < 8][:40]
    lines: list[str] = []
    members, source, _ = train_ensemble(
        pairs, 3, epochs=1, seed=3, progress=lines.append, embedding=8, hidden=8
    )
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as a member trains
    try:
        alone = [train(pairs, epochs=1, seed=seed, embedding=8, hidden=8) for seed in (4, 5)]
    finally:
        torch.set_num_threads(threads)
    for member, (model, alone_source, _) in zip(members[1:], alone, strict=True):
        assert source.tokens == alone_source.tokens
        for a, b in zip(member.state_dict().values(), model.state_dict().values(), strict=True):
            assert torch.equal(a, b)
    assert not torch.equal(members[0].decoder.out.weight, members[1].decoder.out.weight)
    assert sorted(line.split(":")[0] for line in lines) == [f"member {i}/3" for i in (1, 2, 3)]


def test_learn_refuses_pairs_beyond_what_may_wait(monkeypatch: pytest.MonkeyPatch) -> None:
    """More taught pairs than MAX_LEARN_PENDING waiting is RESOURCE_EXHAUSTED at once, and
    nothing of the refused request is queued."""
    monkeypatch.setattr("translator.served.MAX_LEARN_PENDING", 2)
    served = ServedModel(Translator([random_model(3)], SOURCE, TARGET, {}), replay=lambda: [])
    try:
        taught = [("go to the table", parse("F table"), ["table"])] * 3
        with pytest.raises(ResourceExhausted, match="MAX_LEARN_PENDING"):
            served.learn(taught)
        assert not served.learning
    finally:
        served.stop()
