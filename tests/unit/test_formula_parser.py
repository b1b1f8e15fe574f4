"""Parsing and canonical printing of formulas: round trips, Lang2LTL conversion, bad input."""

from __future__ import annotations

import csv

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ling.gltl.formula import (
    Always,
    And,
    Const,
    Eventually,
    Formula,
    FormulaError,
    Implies,
    Next,
    Not,
    Or,
    Prop,
    Until,
    is_temporal,
    map_children,
    normal_form,
    propositions,
    size,
    to_infix,
    to_prefix,
)
from ling.gltl.parser import from_lang2ltl, parse, parse_prefix
from ling.limits import MAX_DEPTH
from translator.corpus import data_dir

DATA = data_dir()

probabilities = st.one_of(st.none(), st.floats(0.01, 0.99))
atoms = st.one_of(
    st.sampled_from(["a", "b", "window", "fridge_2"]).map(Prop), st.booleans().map(Const)
)
formulas: st.SearchStrategy[Formula] = st.recursive(
    atoms,
    lambda sub: st.one_of(
        sub.map(Not),
        sub.map(Next),
        st.builds(Eventually, sub, probabilities),
        st.builds(Always, sub, probabilities),
        st.builds(And, sub, sub),
        st.builds(Or, sub, sub),
        st.builds(Implies, sub, sub),
        st.builds(Until, sub, sub, probabilities),
    ),
    max_leaves=12,
)


@settings(max_examples=400)
@given(formulas)
def test_infix_round_trip(formula: Formula) -> None:
    text = to_infix(formula)
    assert parse(text) == formula
    assert to_infix(parse(text)) == text


@settings(max_examples=400)
@given(formulas)
def test_prefix_round_trip(formula: Formula) -> None:
    assert parse_prefix(to_prefix(formula)) == formula


def swap_operands(formula: Formula) -> Formula:
    """The formula with the operands of every & and | swapped (and nothing else changed)."""
    if isinstance(formula, (And, Or)):
        return type(formula)(swap_operands(formula.right), swap_operands(formula.left))
    return map_children(formula, swap_operands)


@settings(max_examples=400)
@given(formulas)
def test_normal_form_ignores_the_order_of_and_and_or_operands(formula: Formula) -> None:
    normal = normal_form(formula)
    assert normal_form(normal) == normal
    assert normal_form(swap_operands(formula)) == normal
    assert size(normal) == size(formula) and propositions(normal) == propositions(formula)


def test_normal_form_flattens_chains_and_keeps_reading_order() -> None:
    assert to_infix(normal_form(parse("F c & F a & F b"))) == "F a & (F b & F c)"
    assert to_infix(normal_form(parse("F (F fridge & window)"))) == "F (window & F fridge)"
    assert to_infix(normal_form(parse("G !oven & F a"))) == "F a & G !oven"


@pytest.mark.parametrize(
    ("text", "canonical"),
    [
        ("F(window&F fridge)", "F (window & F fridge)"),
        ("G F (table & F fridge)", "G F (table & F fridge)"),
        ("(!oven) U window", "!oven U window"),
        ("a & b & c", "a & b & c"),
        ("a & (b & c)", "a & (b & c)"),
        ("a -> b -> c", "a -> b -> c"),
        ("(a -> b) -> c", "(a -> b) -> c"),
        ("a U b U c", "a U b U c"),
        ("a | b & c", "a | b & c"),
        ("(a | b) & c", "(a | b) & c"),
        ("!(chair | table) U charger", "!(chair | table) U charger"),
        ("F[0.9] window", "F[0.9] window"),
        ("a U[0.8] b", "a U[0.8] b"),
        ("G !chair", "G !chair"),
    ],
)
def test_canonical_printing(text: str, canonical: str) -> None:
    assert to_infix(parse(text)) == canonical


def test_precedence() -> None:
    assert parse("a & b U c") == And(Prop("a"), Until(Prop("b"), Prop("c")))
    assert parse("!a U b") == Until(Not(Prop("a")), Prop("b"))
    assert parse("a -> b | c") == Implies(Prop("a"), Or(Prop("b"), Prop("c")))


def test_prefix_form_of_the_design_example() -> None:
    assert to_prefix(parse("F (window & F fridge)")) == "F & window F fridge"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "empty formula"),
        ("   ", "empty formula"),
        ("F (a", "missing ')'"),
        ("a &", "operand was expected"),
        ("a b", "unexpected 'b'"),
        ("F", "operand was expected"),
        ("& a b", "expected an operand"),
        ("Window", "not a proposition"),
        ("a # b", "unexpected character '#'"),
        ("F[1.5] a", "outside the open interval"),
        ("F[0] a", "outside the open interval"),
        ("F[1] a", "outside the open interval"),
        ("F[x] a", "is not a number"),
        ("X[0.5] a", "takes no continuation probability"),
        ("a )", "unexpected ')'"),
    ],
)
def test_malformed_formulas_say_where_and_why(text: str, message: str) -> None:
    with pytest.raises(FormulaError, match=message.replace("(", r"\(").replace(")", r"\)")):
        parse(text)


def test_position_is_reported() -> None:
    with pytest.raises(FormulaError, match="column 5"):
        parse("F a @ b")


def test_unknown_propositions_are_refused() -> None:
    with pytest.raises(FormulaError, match=r"unknown proposition 'sofa' \(known: fridge, oven\)"):
        parse("F sofa", propositions={"fridge", "oven"})


@pytest.mark.parametrize(
    "text", ["(" * 5000 + "a" + ")" * 5000, "!" * 10_000 + "a", "F " * 1500 + "a"]
)
def test_deep_nesting_is_refused_without_recursion_error(text: str) -> None:
    with pytest.raises(FormulaError):
        parse(text)


def test_depth_limit_is_documented_and_exact() -> None:
    parse("F " * (MAX_DEPTH - 1) + "a")
    with pytest.raises(FormulaError, match="deep"):
        parse("F " * MAX_DEPTH + "a")


def test_size_limit() -> None:
    wide = " & ".join(["a"] * 150)
    with pytest.raises(FormulaError, match="nodes"):
        parse(wide)
    with pytest.raises(FormulaError, match="tokens"):
        parse_prefix("& " * 150 + "a " * 151)


@pytest.mark.parametrize("text", ["F", "& a", "a b", "( a )", "U a"])
def test_malformed_prefix(text: str) -> None:
    with pytest.raises(FormulaError):
        parse_prefix(text)


def test_lang2ltl_operators() -> None:
    assert from_lang2ltl("F & a F b") == parse("F (a & F b)")
    assert from_lang2ltl("G i a F b") == parse("G (a -> F b)")
    assert from_lang2ltl("G e a X b") == parse("G ((a -> X b) & (X b -> a))")
    assert from_lang2ltl("M a b") == parse("b U (a & b)")
    assert from_lang2ltl("U ! a b") == parse("!a U b")


@pytest.mark.parametrize("name", ["symbolic_batch12_noperm.csv", "cleanup_corlw.csv"])
def test_the_whole_lang2ltl_corpus_converts(name: str) -> None:
    with (DATA / name).open(newline="") as handle:
        rows = list(csv.reader(handle))[1:]
    formulas = {row[-1] for row in rows}
    for text in formulas:
        converted = from_lang2ltl(text)
        assert parse(to_infix(converted)) == converted
    assert len(rows) > 600


def test_temporal_classification() -> None:
    """Sec. 4.2: temporal iff every root-to-leaf path has a temporal operator."""
    assert is_temporal(parse("F a & G b"))
    assert is_temporal(parse("!a U b"))
    assert not is_temporal(parse("a & F b"))
    assert not is_temporal(parse("!a"))
    assert not is_temporal(parse("X a"))


def test_parentheses_are_not_levels_of_the_formula() -> None:
    # The canonical printing of a formula at the depth limit must parse again: the translator
    # emits such formulas, and the learner reads them back.
    nested = parse("a")
    for _ in range(MAX_DEPTH // 2 - 1):
        nested = parse(f"G ({to_infix(nested)} | b)")
    assert parse(to_infix(nested)) == nested
    with pytest.raises(FormulaError, match="deep"):
        parse("(" * (MAX_DEPTH + 1) + "a" + ")" * (MAX_DEPTH + 1))
