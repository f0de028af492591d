"""Stacked rule tables (rulelang.stacked) and the kernels that decide from them
(rulelang._jit.table_match, decide, add_cover) against CompiledMatcher and
BatchInference, decision for decision (docs/design.md §3)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rulelang import _jit
from rulelang.ast import Action, Condition, Rule, Setting
from rulelang.engine import CoverConfig, Engine, EngineConfig, FrozenPolicy, make_cover_rule
from rulelang.inference import BatchInference
from rulelang.matcher import CompiledMatcher
from rulelang.resolution import Strategy
from rulelang.schema import Domain, Schema, Variable
from rulelang.stacked import CoverBuilder, StackedRules, supported
from tests.rulelang.test_engine import _random_states, engines
from tests.rulelang.test_matcher import as_array, rules_for, schemas, state_for

pytestmark = pytest.mark.skipif(not _jit.AVAILABLE, reason="numba is not installed")


def table_winners(st_: StackedRules, t: int, x: np.ndarray) -> list[int]:
    tab = st_.tables
    g = np.zeros(max(st_.max_cols, 1), dtype=np.int64)
    args = (tab[0], *tab[2:12], g)  # the tables but t_rules
    return [int(_jit.table_match(t, x, b, *args)) for b in range(len(x))]


@settings(max_examples=120, deadline=None)
@given(data=st.data())
def test_tables_answer_as_compiled_matchers(data: Any) -> None:
    """Several rule sets sharing rules (one set, its halves, its reverse, nothing) in one
    stack: each table's winner is its CompiledMatcher's, off-grid states included."""
    schema = data.draw(schemas())
    rules = data.draw(rules_for(schema, max_rules=20))
    sets = [rules, rules[::2], rules[1::2], rules[::-1], [], rules + rules[:3]]
    cfg = EngineConfig()
    built = StackedRules.build([(s, s, cfg) for s in sets], schema)
    assert built is not None
    states = data.draw(st.lists(state_for(schema), min_size=1, max_size=10))
    x = as_array(schema, states)
    g_table = built.groups[0]
    for k, s in enumerate(sets):
        want = CompiledMatcher(s, schema).match_batch(x).tolist()
        assert table_winners(built, int(g_table[k]), x) == want


def test_many_words_and_shared_tables() -> None:
    """A 300-rule set (five words), its prefix, and the same set twice (one table)."""
    schema = Schema(
        tuple(Variable(f"s{i}", Domain(0, 200, 10, (220,))) for i in range(4)),
        (Variable("turn", Domain(-10, 10, 10)),),
    )
    g = np.random.default_rng(3)
    rules = []
    for _ in range(300):
        conds = []
        for v in schema.sensors:
            if g.random() < 0.6:
                i, j = sorted(g.integers(len(v.domain.values), size=2).tolist())
                conds.append(Condition(v.name, v.domain.values[i], v.domain.values[j]))
        rules.append(
            Rule(tuple(conds), (Action((Setting("turn", 10),)),), float(g.choice([0.0, 0.5])))
        )
    cfg = EngineConfig()
    built = StackedRules.build(
        [(rules, rules, cfg), (rules[:70], (), cfg), (rules, (), cfg)], schema
    )
    assert built is not None
    assert built.groups[0][0] == built.groups[0][2]  # one table for the same rules
    x = _random_states(schema, g, 400)
    for k, s in ((0, rules), (1, rules[:70])):
        want = CompiledMatcher(s, schema).match_batch(x).tolist()
        assert table_winners(built, int(built.groups[0][k]), x) == want


def test_what_the_tables_do_not_take() -> None:
    schema = Schema((Variable("a", Domain(0, 10, 1)),), (Variable("turn", Domain(-10, 10, 10)),))
    ok = Rule((Condition("a", 0, 5),), (Action((Setting("turn", 10),)),), 0.5)
    stranger = Rule((Condition("zz", 0, 5),), (Action((Setting("turn", 10),)),), 0.5)
    foreign = Rule((Condition("a", 0, 5),), (Action((Setting("speed", 1),)),), 0.5)
    cfg = EngineConfig()
    assert StackedRules.build([((ok,), (ok,), cfg)], schema) is not None
    assert StackedRules.build([((ok, stranger), (), cfg)], schema) is None
    assert StackedRules.build([((ok,), (foreign,), cfg)], schema) is None
    for strategy, policy in ((Strategy.RANDOM, "recursion"), ("strength", FrozenPolicy.PARTIAL)):
        bad = EngineConfig(strategy=strategy, frozen_policy=policy)
        assert not supported(bad)
        assert StackedRules.build([((ok,), (ok,), bad)], schema) is None
    huge = Schema((Variable("a", Domain(0, 10**6, 1)),), schema.actions)
    wide = Rule((Condition("a", 0, 10**6 - 1),), ok.actions, 0.5)
    assert StackedRules.build([((wide,), (), cfg)], huge) is None


def run_stacked(
    schema: Schema,
    groups: list[tuple[list[Rule], list[Rule], EngineConfig]],
    sizes: list[int],
    steps: list[tuple[np.ndarray, np.ndarray]],
    seed: int,
) -> tuple[list[list[list[int]]], Any]:
    """Step the stacked kernels by hand (decide, then add_cover with the episode's own
    generator's draws, as make_cover_rule draws them); returns the actions per step
    and the final arrays."""
    built = StackedRules.build(groups, schema)
    assert built is not None
    n_b = sum(sizes)
    n_s, n_a = len(schema.sensor_names), len(schema.action_names)
    ep_group = np.repeat(np.arange(len(groups)), sizes).astype(np.int64)
    n_of = built.n_rules[ep_group]
    base = np.concatenate([[0], np.cumsum(n_of)[:-1]]).astype(np.int64)
    eps = (
        ep_group,
        np.full(n_b, -1, np.int64),
        np.zeros(n_b, np.int64),
        np.zeros(n_b, np.int64),
        base,
        np.zeros(int(n_of.sum()), np.int64),
        np.zeros(int(built.n_r0.sum()), np.bool_),
        np.full(n_b, -1, np.int64),
        np.full(n_b, -1, np.int64),
    )
    cap = n_b * len(steps) + 1
    covers = (
        np.zeros((cap, n_s), np.int64),
        np.zeros((cap, n_s), np.int64),
        np.full(cap, -1, np.int64),
        np.zeros((cap, n_a), np.int64),
        np.zeros(cap, np.int64),
        np.zeros(1, np.int64),
        np.zeros(cap, np.int64),
    )
    gens = [np.random.default_rng(seed + e) for e in range(n_b)]
    g = np.zeros(max(built.max_cols, 1), np.int64)
    adom = [len(v.domain.values) for v in schema.actions]
    outs = []
    for x, active in steps:
        out = np.zeros((n_b, n_a), np.int64)
        for b in np.flatnonzero(active).tolist():
            if _jit.decide(x, b, out, b, built.tables, built.acts, built.groups, eps, covers, g):
                picks = np.array([gens[b].integers(n) for n in adom], dtype=np.int64)
                _jit.add_cover(x, b, out, b, picks, built.domains, built.groups, eps, covers)
        outs.append(out.tolist())
    return outs, (built, eps, covers)


@settings(max_examples=150, deadline=None)
@given(case=engines(), seed=st.integers(0, 2**31))
def test_decisions_equal_batch_inference(case: Any, seed: int) -> None:
    """Two groups (the case's set with its R0, and its first half with R0 = itself):
    every action, firing count, covering rule and R0 firing as BatchInference's."""
    schema, rules, r0, cfg = case
    if not supported(cfg):
        cfg = EngineConfig(
            frozen_policy=FrozenPolicy.RECURSION
            if cfg.frozen_policy is FrozenPolicy.PARTIAL
            else cfg.frozen_policy,
            max_depth=cfg.max_depth,
            cover=cfg.cover,
        )
    half = rules[: len(rules) // 2]
    groups = [(rules, r0, cfg), (half, half, cfg)]
    sizes = [4, 3]
    g = np.random.default_rng(seed)
    steps = []
    for _ in range(12):
        steps.append((_random_states(schema, g, 7), g.random(7) < 0.85))
    outs, (built, eps, covers) = run_stacked(schema, groups, sizes, steps, seed)
    build = CoverBuilder(schema)
    lo = 0
    for k, ((rs, r0_k, c), n) in enumerate(zip(groups, sizes, strict=True)):
        gens = [np.random.default_rng(seed + lo + e) for e in range(n)]

        class Streams:
            def __getitem__(self, i: int, gens: list[np.random.Generator] = gens) -> Any:
                return gens[i]

        run = BatchInference(Engine(rs, schema, r0=r0_k, config=c), n, Streams())
        for t, (x, active) in enumerate(steps):
            want = run.step(x[lo : lo + n], active[lo : lo + n])
            got = np.array(outs[t])[lo : lo + n]
            assert np.array_equal(got[active[lo : lo + n]], want[active[lo : lo + n]]), (k, t)
        s = run.stats
        total = eps[3][lo : lo + n]
        assert total.tolist() == s.total.tolist()
        nr = len(rs)
        base = int(eps[4][lo]) if n else 0
        assert eps[5][base : base + n * nr].reshape(n, nr).tolist() == s.firings[:, :nr].tolist()
        for e in range(n):
            mine, fired = [], []
            c_ = int(eps[7][lo + e])
            while c_ >= 0:
                mine.append(build.rule(covers[0][c_], covers[1][c_], covers[3][c_]))
                fired.append(int(covers[4][c_]))
                c_ = int(covers[2][c_])
            theirs = [i for i in s.indices("cover") if s.episode[i] == e]
            assert mine == [s.rules[i] for i in theirs]
            assert fired == [int(s.firings[e, i]) for i in theirs]
        r0b = int(built.r0_base[k])
        flags = eps[6][r0b : r0b + int(built.n_r0[k])]
        want_r0 = sorted({list(r0_k).index(s.rules[i]) for i in s.indices("r0")})
        assert np.flatnonzero(flags).tolist() == want_r0
        lo += n


@pytest.mark.parametrize("window", [0, 1, 3])
def test_cover_builder_makes_make_cover_rules_rule(window: int) -> None:
    schema = Schema(
        (
            Variable("a", Domain(0, 100, 10, (220,))),
            Variable("b", Domain(0, 4, 1)),
            Variable("c", Domain(-3, 3, 3)),
        ),
        (Variable("turn", Domain(-10, 10, 10)), Variable("accel", Domain(-5, 5, 5))),
    )
    cfg = CoverConfig(window=window, exclude=("c",))
    build = CoverBuilder(schema)
    g = np.random.default_rng(window)
    for a, b, c in [(0, 0, 0), (55, 4, 3), (220, 2, -3), (230, -1, 9), (100, 5, 1)]:
        rule = make_cover_rule({"a": a, "b": b, "c": c}, schema, cfg, g)
        lo = np.full(3, np.iinfo(np.int64).min)
        hi = np.full(3, np.iinfo(np.int64).max)
        for cond in rule.conditions:
            k = schema.sensor_names.index(cond.sensor)
            lo[k], hi[k] = cond.lo, cond.hi
        act = np.array([rule.actions[0].as_dict()[n] for n in schema.action_names])
        assert build.rule(lo, hi, act) == rule


@settings(max_examples=120, deadline=None)
@given(case=engines(), seed=st.integers(0, 2**31), shift=st.sampled_from([0.5, 1.0]))
def test_negative_strengths_decide_as_the_engine(case: Any, seed: int, shift: float) -> None:
    """Strengths shifted down (some negative): every action and firing as ``Engine.decide``
    per episode, its covering rules added to its own set — a cover (strength 0) made
    earlier in the episode outranks a matching rule of negative strength."""
    schema, rules, r0, cfg = case
    cfg = EngineConfig(
        frozen_policy=FrozenPolicy.RECURSION
        if cfg.frozen_policy is FrozenPolicy.PARTIAL
        else cfg.frozen_policy,
        max_depth=cfg.max_depth,
        cover=cfg.cover,
    )
    rules = [Rule(r.conditions, r.actions[:1], r.strength - shift) for r in rules]
    r0 = [Rule(r.conditions, r.actions[:1], r.strength) for r in r0]  # no sequences here
    n = 5
    g = np.random.default_rng(seed)
    steps = [(_random_states(schema, g, n), g.random(n) < 0.9) for _ in range(14)]
    outs, (_, eps, _) = run_stacked(schema, [(rules, r0, cfg)], [n], steps, seed)
    nr = len(rules)
    for e in range(n):
        eng = Engine(rules, schema, r0=r0, config=cfg)
        gen = np.random.default_rng(seed + e)
        fired = np.zeros(nr, dtype=np.int64)
        for t, (x, active) in enumerate(steps):
            if not active[e]:
                continue
            state = dict(zip(schema.sensor_names, x[e].tolist(), strict=True))
            d = eng.decide(state, gen)
            assert outs[t][e] == [d.action[a] for a in schema.action_names], (e, t)
            if d.source == "set" and d.winner < nr:
                fired[d.winner] += 1
            if d.new_rule is not None:
                eng.add_rules([d.new_rule])
        assert eps[5][e * nr : (e + 1) * nr].tolist() == fired.tolist()


def test_a_cover_outranks_a_negative_strength_rule() -> None:
    """The case in words: a state no rule matches makes a cover matching everything; then
    the shared rule at -1 matches too, and the cover fires (the engine's answer)."""
    schema = Schema((Variable("a", Domain(0, 0, 1, ())),), (Variable("b", Domain(0, 1, 1, ())),))
    shared = [Rule((Condition("a", 0, 0),), (Action((Setting("b", 0),)),), -1.0)]
    cfg = EngineConfig(frozen_policy=FrozenPolicy.RECURSION)
    steps = [(np.array([[a]], dtype=np.int64), np.ones(1, dtype=bool)) for a in (7, 0, 0)]
    outs, (_, eps, covers) = run_stacked(schema, [(shared, [], cfg)], [1], steps, 0)
    assert eps[5].tolist() == [0]  # the shared rule never fired
    assert int(covers[5][0]) == 1 and int(covers[4][0]) == 3  # one cover, fired three times
    eng, gen = Engine(shared, schema, config=cfg), np.random.default_rng(0)
    for (x, _), out in zip(steps, outs, strict=True):
        d = eng.decide({"a": int(x[0, 0])}, gen)
        if d.new_rule is not None:
            eng.add_rules([d.new_rule])
        assert out[0] == [d.action["b"]]
