"""Compiled bitset matcher against the plain reference (design.md §3 match and conflict resolution).

The Hypothesis strategies below build rule sets directly from ``rulelang.ast``
over small random schemas; ``test_engine.py`` imports them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rulelang.ast import Action, Condition, Rule, Setting
from rulelang.matcher import (
    CompiledMatcher,
    ReferenceMatcher,
    lowest_set_bit,
    priority_order,
    reference_matching,
    reference_winner,
)
from rulelang.resolution import Strategy, random_pick, registered
from rulelang.schema import Domain, Schema, Variable

ACTIONS = (
    Variable("turn", Domain(-10, 10, 10)),
    Variable("accel", Domain(-5, 5, 5)),
)


@st.composite
def schemas(draw: st.DrawFn, max_sensors: int = 5) -> Schema:
    """Small schemas: grids with a step, sometimes an extra 'nothing seen' value."""
    n = draw(st.integers(1, max_sensors))
    sensors = []
    for i in range(n):
        lo = draw(st.integers(-20, 20))
        step = draw(st.sampled_from([1, 5, 10]))
        hi = lo + step * draw(st.integers(0, 8))
        extra = draw(st.sampled_from([(), (hi + 2 * step,)]))
        sensors.append(Variable(f"s_{i}", Domain(lo, hi, step, extra)))
    return Schema(tuple(sensors), ACTIONS)


def interval(dom: Domain) -> st.SearchStrategy[tuple[int, int]]:
    vals = dom.values
    return st.tuples(st.sampled_from(vals), st.sampled_from(vals)).map(
        lambda ab: (min(ab), max(ab))
    )


@st.composite
def rules_for(
    draw: st.DrawFn, schema: Schema, max_rules: int = 12, min_rules: int = 0
) -> list[Rule]:
    """Rules conditioning on random sensor subsets; few strengths, so ties are common."""
    out = []
    for _ in range(draw(st.integers(min_rules, max_rules))):
        conds = []
        for v in schema.sensors:
            if draw(st.booleans()):
                lo, hi = draw(interval(v.domain))
                conds.append(Condition(v.name, lo, hi))
        k = draw(st.integers(1, 2))
        acts = tuple(
            Action((Setting(a.name, draw(st.sampled_from(a.domain.values))),)) for a in ACTIONS[:k]
        )
        strength = draw(st.sampled_from([0.0, 0.25, 0.5, 0.5, 1.0]))
        out.append(Rule(tuple(conds), acts, strength))
    return out


def state_for(schema: Schema, *, off_domain: bool = True) -> st.SearchStrategy[dict[str, int]]:
    """States on the grid, and (when ``off_domain``) off the grid and out of range."""
    parts: dict[str, st.SearchStrategy[int]] = {}
    for v in schema.sensors:
        on = st.sampled_from(v.domain.values)
        anyv = st.integers(v.domain.min - 15, v.domain.max + 15)
        parts[v.name] = st.one_of(on, anyv) if off_domain else on
    return st.fixed_dictionaries(parts)


@st.composite
def cases(
    draw: st.DrawFn, off_domain: bool = True
) -> tuple[Schema, list[Rule], list[dict[str, int]]]:
    schema = draw(schemas())
    rules = draw(rules_for(schema))
    states = draw(st.lists(state_for(schema, off_domain=off_domain), min_size=1, max_size=8))
    return schema, rules, states


def as_array(schema: Schema, states: list[dict[str, int]]) -> np.ndarray:
    return np.array([[s[n] for n in schema.sensor_names] for s in states], dtype=np.int64)


#: the registered strategies that are orders (the random one has its own tests)
STRATEGIES = [s for s in registered() if not s.draws]


@pytest.mark.parametrize("strategy", STRATEGIES, ids=lambda s: s.name)
@settings(max_examples=150, deadline=None)
@given(case=cases())
def test_compiled_agrees_with_reference(strategy: Strategy, case: Any) -> None:
    schema, rules, states = case
    m = CompiledMatcher(rules, schema, order=strategy)
    ref = ReferenceMatcher(rules, strategy)
    batch = m.match_batch(as_array(schema, states)).tolist()
    for s, b in zip(states, batch, strict=True):
        want = ref.winner(s)
        assert reference_winner(rules, s, strategy) == want
        assert m.winner(s) == want
        assert b == want
        assert m.matching(s) == reference_matching(rules, s)


@settings(max_examples=150, deadline=None)
@given(case=cases(), us=st.lists(st.floats(0.0, 1.0, exclude_max=True), min_size=8, max_size=8))
def test_random_strategy_single_batch_and_reference_agree(case: Any, us: list[float]) -> None:
    schema, rules, states = case
    m = CompiledMatcher(rules, schema, order=Strategy.RANDOM)
    u = np.array(us[: len(states)])
    masks = m.match_mask_batch(as_array(schema, states))
    batch = m.pick_random_batch(masks, u).tolist()
    for s, uk, b in zip(states, u.tolist(), batch, strict=True):
        want = reference_winner(rules, s, Strategy.RANDOM, u=uk)
        assert m.pick_random(s, uk) == want
        assert b == want
        assert (want == -1) == (not reference_matching(rules, s))


@settings(max_examples=100, deadline=None)
@given(case=cases())
def test_mask_bits_are_the_matching_rules_in_priority_order(case: Any) -> None:
    schema, rules, states = case
    m = CompiledMatcher(rules, schema)
    masks = m.match_mask_batch(as_array(schema, states))
    assert masks.dtype == np.uint64 and masks.shape == (len(states), m.n_words)
    for s, row in zip(states, masks, strict=True):
        as_int = int.from_bytes(row.astype("<u8").tobytes(), "little")
        assert as_int == m.mask(s)
        got = sorted(m.order[p] for p in range(len(rules)) if as_int >> p & 1)
        assert got == reference_matching(rules, s)


def test_lowest_set_bit() -> None:
    w = np.array([[0, 0], [1, 0], [0, 1 << 63], [1 << 63, 1], [6, 0], [0, 0b1000]], dtype=np.uint64)
    assert lowest_set_bit(w).tolist() == [-1, 0, 127, 63, 1, 67]
    assert lowest_set_bit(np.zeros((3, 0), dtype=np.uint64)).tolist() == [-1, -1, -1]


def _rule(strength: float, **conds: tuple[int, int]) -> Rule:
    return Rule(
        tuple(Condition(k, lo, hi) for k, (lo, hi) in conds.items()),
        (Action((Setting("turn", 10),)),),
        strength,
    )


SCHEMA = Schema(
    (Variable("a", Domain(0, 100, 10, (220,))), Variable("b", Domain(0, 4, 1))), ACTIONS
)


def test_strength_ties_go_to_the_earlier_rule() -> None:
    rules = [_rule(0.5, a=(0, 50)), _rule(0.9, a=(0, 100)), _rule(0.9, a=(0, 30))]
    m = CompiledMatcher(rules, SCHEMA)
    assert m.winner({"a": 20, "b": 0}) == 1  # 1 and 2 tie on 0.9: first wins
    assert m.winner({"a": 60, "b": 0}) == 1
    assert priority_order(rules, Strategy.STRENGTH).tolist() == [1, 2, 0]


def test_specificity_prefers_more_conditions_then_strength() -> None:
    rules = [
        _rule(0.9, a=(0, 100)),
        _rule(0.1, a=(0, 100), b=(0, 4)),
        _rule(0.2, b=(0, 4), a=(0, 50)),
    ]
    m = CompiledMatcher(rules, SCHEMA, order="specificity")
    assert m.winner({"a": 20, "b": 1}) == 2
    assert m.winner({"a": 70, "b": 1}) == 1
    assert m.winner({"a": 70}) == 0  # b missing: rules on b do not match


def test_off_domain_and_missing_readings_never_crash() -> None:
    rules = [_rule(1.0, a=(200, 220)), _rule(0.5, b=(1, 2)), _rule(0.1)]
    m = CompiledMatcher(rules, SCHEMA)
    # 10**9 and -7 are outside every interval: only rules not on that sensor match.
    assert m.matching({"a": 10**9, "b": -7}) == [2]
    assert m.matching({"a": 215, "b": 1}) == [0, 1, 2]  # off the grid, inside [200 220]
    assert m.matching({}) == [2]
    x = np.array([[10**12, 1], [-(10**12), 9], [210, 2]], dtype=np.int64)
    assert m.match_batch(x).tolist() == [1, 2, 0]


def test_huge_domains_use_the_searchsorted_path() -> None:
    schema = Schema((Variable("big", Domain(0, 10**7, 1)), Variable("b", Domain(0, 4, 1))), ACTIONS)
    rules = [_rule(0.2, big=(0, 5 * 10**6)), _rule(0.7, big=(4 * 10**6, 10**7), b=(2, 4))]
    m = CompiledMatcher(rules, schema)
    assert not m._dense
    states = [{"big": v, "b": b} for v in (0, 4 * 10**6, 5 * 10**6 + 1, 10**8) for b in (0, 3)]
    got = m.match_batch(as_array(schema, states)).tolist()
    assert got == [reference_winner(rules, s) for s in states] == [0, 0, 0, 1, -1, 1, -1, -1]


def test_degenerate_rule_sets() -> None:
    empty = CompiledMatcher([], SCHEMA)
    assert empty.winner({"a": 0, "b": 0}) == -1
    assert empty.match_batch(np.zeros((2, 2), dtype=np.int64)).tolist() == [-1, -1]
    always = CompiledMatcher([_rule(0.0)], SCHEMA)
    assert always.match_batch(np.zeros((3, 2), dtype=np.int64)).tolist() == [0, 0, 0]
    never = CompiledMatcher([Rule((Condition("a", 50, 40),), (), 1.0)], SCHEMA)
    assert never.matching({"a": 45, "b": 0}) == []


def test_many_words() -> None:
    rng = np.random.default_rng(7)
    rules = [
        _rule(float(rng.integers(0, 3)), a=(10 * int(k), 100)) for k in rng.integers(0, 11, 300)
    ]
    m = CompiledMatcher(rules, SCHEMA)
    assert m.n_words == 5
    states = [{"a": int(a), "b": 0} for a in range(0, 111, 5)]
    ref = ReferenceMatcher(rules)
    assert m.match_batch(as_array(SCHEMA, states)).tolist() == [ref.winner(s) for s in states]
    assert [m.winner(s) for s in states] == [ref.winner(s) for s in states]


def test_bad_inputs_raise_value_error() -> None:
    with pytest.raises(ValueError, match="unknown sensor"):
        CompiledMatcher([_rule(0.0, zz=(0, 1))], SCHEMA)
    with pytest.raises(ValueError, match="permutation"):
        CompiledMatcher([_rule(0.0), _rule(0.0)], SCHEMA, order=[0, 0])
    with pytest.raises(ValueError, match="shape"):
        CompiledMatcher([_rule(0.0)], SCHEMA).match_batch(np.zeros((2, 3), dtype=np.int64))
    with pytest.raises(ValueError, match="uniform"):
        reference_winner([_rule(0.0)], {"a": 0}, Strategy.RANDOM)


def test_random_pick_is_proportional_and_uniform_when_all_zero() -> None:
    assert [random_pick([1.0, 3.0], u) for u in (0.0, 0.24, 0.26, 0.99)] == [0, 0, 1, 1]
    assert [random_pick([0.0, 0.0, 0.0, 0.0], u) for u in (0.0, 0.3, 0.6, 0.99)] == [0, 1, 2, 3]
    assert random_pick([-1.0, 2.0], 0.0) == 1
    assert random_pick([], 0.5) == -1


def test_random_draw_with_huge_strengths_does_not_overflow() -> None:
    rules = [_rule(1e308), _rule(1e308), _rule(5e307)]
    m = CompiledMatcher(rules, SCHEMA, order=Strategy.RANDOM)
    us = np.array([0.0, 0.3, 0.6, 0.999999, 1 - 2**-53])
    x = np.zeros((len(us), 2), dtype=np.int64)
    batch = m.pick_random_batch(m.match_mask_batch(x), us).tolist()
    single = [m.pick_random({"a": 0, "b": 0}, float(u)) for u in us]
    ref = [reference_winner(rules, {"a": 0, "b": 0}, Strategy.RANDOM, u=float(u)) for u in us]
    assert batch == single == ref == [0, 0, 1, 2, 2]


def test_lazy_word_blocks_find_deep_winners_and_frozen_states() -> None:
    rng = np.random.default_rng(11)
    rules = [
        _rule(float(rng.random()), a=(v, v), b=(int(k), int(k)))
        for v, k in zip(
            rng.choice(np.arange(0, 101, 10), 1500), rng.integers(0, 4, 1500), strict=True
        )
    ]
    m = CompiledMatcher(rules, SCHEMA)
    assert m.n_words == 24
    states = [{"a": a, "b": b} for a in range(0, 101, 10) for b in range(5)] * 3
    ref = ReferenceMatcher(rules)
    want = [ref.winner(s) for s in states]
    assert -1 in want and len(set(want)) > 20
    assert m.match_batch(as_array(SCHEMA, states)).tolist() == want


@pytest.mark.parametrize("p", [0.15, 0.4, 0.7], ids=["general", "mixed", "specific"])
def test_large_random_rule_sets_agree_with_reference(p: float) -> None:
    rng = np.random.default_rng(int(p * 100))
    schema = Schema(
        tuple(Variable(f"s_{i}", Domain(0, 100, 10, (120,))) for i in range(8)), ACTIONS
    )
    rules = []
    for _ in range(3000):
        conds = []
        for v in schema.sensors:
            if rng.random() < p:
                vals = v.domain.values
                i, j = sorted(rng.integers(len(vals), size=2).tolist())
                conds.append(Condition(v.name, vals[i], vals[j]))
        rules.append(Rule(tuple(conds), (), float(rng.integers(0, 20)) / 4))
    x = rng.choice(np.array(schema.sensors[0].domain.values), size=(300, 8))
    states = [dict(zip(schema.sensor_names, r, strict=True)) for r in x.tolist()]
    for strategy in STRATEGIES:
        m = CompiledMatcher(rules, schema, order=strategy)
        ref = ReferenceMatcher(rules, strategy)
        want = [ref.winner(s) for s in states]
        assert m.match_batch(x).tolist() == want
        assert [m.winner(s) for s in states] == want


@pytest.mark.parametrize("p", [0.15, 0.7], ids=["general", "specific"])
def test_numba_and_numpy_match_batch_agree(p: float, monkeypatch: pytest.MonkeyPatch) -> None:
    """The optional numba kernel (rulelang._jit) gives the numpy path's answers exactly."""
    from rulelang import _jit

    if not _jit.AVAILABLE:
        pytest.skip("numba not installed (the `fast` extra)")
    rng = np.random.default_rng(int(p * 1000))
    schema = Schema(
        tuple(Variable(f"s_{i}", Domain(0, 100, 10, (120,))) for i in range(6)), ACTIONS
    )
    for n in (1, 63, 64, 65, 700):
        rules = []
        for _ in range(n):
            conds = []
            for v in schema.sensors:
                if rng.random() < p:
                    vals = v.domain.values
                    i, j = sorted(rng.integers(len(vals), size=2).tolist())
                    conds.append(Condition(v.name, vals[i], vals[j]))
            rules.append(Rule(tuple(conds), (), float(rng.integers(0, 20)) / 4))
        x = rng.integers(-20, 140, size=(257, 6))  # off-domain readings too
        for strategy in STRATEGIES:
            m = CompiledMatcher(rules, schema, order=strategy)
            monkeypatch.setenv("RULELANG_JIT", "0")
            plain = m.match_batch(x)
            monkeypatch.setenv("RULELANG_JIT", "1")
            fast = m.match_batch(x)
            assert fast.tolist() == plain.tolist()
