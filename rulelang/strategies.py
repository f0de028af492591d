"""Hypothesis strategies for the rule language: schemas, rules, rule sets, states, token soup.

Public API for property tests (docs/language.md). The strategies build ASTs
directly, valid against the schema they are given, so
``parse(format_rule_set(rs), schema=s) == rs`` can be tested on them.
:func:`token_soup` makes mostly-invalid text from the grammar's vocabulary, for
crash fuzzing only.

``_hypothesis_setup_hook`` is run by Hypothesis through the ``hypothesis``
entry point (pyproject.toml): it registers these strategies for
``st.from_type(Rule)``, ``st.from_type(RuleSet)`` and the other AST types.
"""

from __future__ import annotations

import functools

from hypothesis import strategies as st

from rulelang.ast import Action, Condition, Header, Rule, RuleSet, Setting
from rulelang.parser import KEYWORDS
from rulelang.schema import Domain, Schema, Variable

__all__ = [
    "actions",
    "conditions",
    "names",
    "rule_sets",
    "rules",
    "schemas",
    "sensor_states",
    "token_soup",
]


def names() -> st.SearchStrategy[str]:
    """Names as the language allows them (not keywords), short and lower-case."""
    return st.from_regex(r"[a-z][a-z0-9_]{0,10}", fullmatch=True).filter(
        lambda n: n not in KEYWORDS
    )


@st.composite
def _grid_domain(draw: st.DrawFn) -> Domain:
    lo = draw(st.integers(-300, 300))
    step = draw(st.integers(1, 25))
    n = draw(st.integers(0, 12))
    hi = lo + step * n
    extra: tuple[int, ...] = ()
    if draw(st.booleans()):
        extra = (hi + step * draw(st.integers(2, 4)),)
    return Domain(lo, hi, step, extra)


@st.composite
def _value_domain(draw: st.DrawFn) -> Domain:
    values = draw(st.lists(st.integers(-50, 50), min_size=1, max_size=5, unique=True))
    return Domain.of_values(values)


@st.composite
def schemas(draw: st.DrawFn, *, max_sensors: int = 8, max_actions: int = 3) -> Schema:
    """Small schemas: 1..max_sensors sensors on grids, 1..max_actions actions on value sets."""
    n_s = draw(st.integers(1, max_sensors))
    n_a = draw(st.integers(1, max_actions))
    all_names = draw(st.lists(names(), min_size=n_s + n_a, max_size=n_s + n_a, unique=True))
    sensors = tuple(Variable(n, draw(_grid_domain())) for n in all_names[:n_s])
    acts = tuple(Variable(n, draw(_value_domain())) for n in all_names[n_s:])
    return Schema(sensors, acts)


def _interval(domain: Domain) -> st.SearchStrategy[tuple[int, int]]:
    vals = domain.values
    return st.tuples(st.sampled_from(vals), st.sampled_from(vals)).map(lambda p: (min(p), max(p)))


@st.composite
def conditions(
    draw: st.DrawFn, schema: Schema, *, max_size: int | None = None
) -> tuple[Condition, ...]:
    """Conditions on distinct sensors of ``schema``, each an interval on the sensor's domain."""
    chosen = draw(
        st.lists(
            st.sampled_from(schema.sensors),
            unique_by=lambda v: v.name,
            max_size=len(schema.sensors) if max_size is None else max_size,
        )
    )
    out = []
    for var in chosen:
        lo, hi = draw(_interval(var.domain))
        out.append(Condition(var.name, lo, hi))
    return tuple(out)


@st.composite
def actions(draw: st.DrawFn, schema: Schema) -> Action:
    """One action: distinct variables of ``schema`` (at least one), each set to a domain value."""
    chosen = draw(st.lists(st.sampled_from(schema.actions), unique_by=lambda v: v.name, min_size=1))
    return Action(tuple(Setting(v.name, draw(st.sampled_from(v.domain.values))) for v in chosen))


def _strengths() -> st.SearchStrategy[float]:
    return st.one_of(
        st.sampled_from([0.0, 0.5, 1.0]),
        st.floats(0.0, 1.0),
        st.floats(allow_nan=False, allow_infinity=False),
    )


@st.composite
def rules(draw: st.DrawFn, schema: Schema, *, max_steps: int = 3) -> Rule:
    """A rule valid against ``schema``: usually one action, sometimes up to ``max_steps``."""
    conds = draw(conditions(schema))
    n_steps = draw(st.sampled_from([1, 1, 1, *range(1, max_steps + 1)]))
    acts = tuple(draw(actions(schema)) for _ in range(n_steps))
    return Rule(conds, acts, draw(_strengths()))


@st.composite
def rule_sets(
    draw: st.DrawFn,
    schema: Schema,
    *,
    min_rules: int = 0,
    max_rules: int = 8,
    declare: bool | None = None,
) -> RuleSet:
    """A rule set valid against ``schema``, with an optional header.

    ``declare`` puts the schema's declarations in the file (``None``: sometimes).
    """
    rs = tuple(draw(st.lists(rules(schema), min_size=min_rules, max_size=max_rules)))
    species = draw(st.none() | names())
    task = draw(st.none() | names())
    if declare is None:
        declare = draw(st.booleans())
    sensors, acts = schema.declarations() if declare else ((), ())
    return RuleSet(rs, Header(species, task), sensors, acts)


def sensor_states(schema: Schema) -> st.SearchStrategy[dict[str, int]]:
    """A reading of every sensor of ``schema``: name → a value of its domain."""
    return st.fixed_dictionaries({v.name: st.sampled_from(v.domain.values) for v in schema.sensors})


#: Hand-picked pieces: near-misses the grammar alone would rarely produce, and junk.
_EXTRA = [
    "((", "))", "0..37", "o_sr_3", "change_in_direction", "ifx", "If", "IF", "iS",
    "99999999999999999999", "1e999", "-0.0", "(speed is [30])", "[100 150]", "# note\n",
    "=", "@", "{", "\"", "'", "é", "Δ", "\x00", "\ufeff", "\r\n", "\r", "\\", "*", "|", "/",
]  # fmt: skip


@functools.cache
def _grammar_pieces() -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The grammar's literal terminals (with upper-case forms of keywords) and regex terminals."""
    from lark.lexer import PatternStr

    from rulelang.parser import bare_lark

    literals: list[str] = []
    regexes: list[str] = []
    for t in bare_lark().terminals:
        if isinstance(t.pattern, PatternStr):
            literals.append(t.pattern.value)
            if "i" in t.pattern.flags:
                literals.append(t.pattern.value.upper())
        else:
            regexes.append(t.pattern.to_regexp())
    return tuple(literals), tuple(regexes)


def token_soup() -> st.SearchStrategy[str]:
    """Text made of the grammar's tokens (and some junk) in random order, for crash fuzzing.

    Literal terminals are taken from ``grammars/rule.lark`` as they are; regex
    terminals (names, numbers, comments, the one-token atoms) are drawn with
    ``st.from_regex`` of their patterns.
    """
    literals, regexes = _grammar_pieces()
    piece = st.one_of(
        st.sampled_from(literals + tuple(_EXTRA)),
        *(st.from_regex(r, fullmatch=True) for r in regexes),
    )
    seps = st.sampled_from(["", " ", "\n", "\t", "  "])
    return st.lists(st.tuples(piece, seps), max_size=60).map(
        lambda parts: "".join(tok + sep for tok, sep in parts)
    )


def _hypothesis_setup_hook() -> None:
    """Register the AST types for ``st.from_type`` (run by Hypothesis's entry point)."""
    st.register_type_strategy(Schema, schemas())
    st.register_type_strategy(RuleSet, schemas().flatmap(rule_sets))
    st.register_type_strategy(Rule, schemas().flatmap(rules))
    st.register_type_strategy(Action, schemas().flatmap(actions))
    st.register_type_strategy(Condition, schemas().flatmap(_one_condition))
    st.register_type_strategy(Setting, schemas().flatmap(_one_setting))


def _one_condition(schema: Schema) -> st.SearchStrategy[Condition]:
    return st.sampled_from(schema.sensors).flatmap(
        lambda v: _interval(v.domain).map(lambda p: Condition(v.name, p[0], p[1]))
    )


def _one_setting(schema: Schema) -> st.SearchStrategy[Setting]:
    return st.sampled_from(schema.actions).flatmap(
        lambda v: st.sampled_from(v.domain.values).map(lambda x: Setting(v.name, x))
    )
