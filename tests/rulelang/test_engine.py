"""The production system (design.md §3): frozen states, conflicts, sequences, statistics."""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from rulelang import strategies as rst
from rulelang.ast import Action, Condition, Rule, Setting
from rulelang.engine import (
    CoverConfig,
    Engine,
    EngineConfig,
    FrozenPolicy,
    make_cover_rule,
)
from rulelang.inference import BatchInference
from rulelang.resolution import Strategy, registered
from rulelang.schema import Domain, Schema, Variable

SCHEMA = Schema(
    (
        Variable("a", Domain(0, 100, 10, (220,))),
        Variable("b", Domain(0, 4, 1)),
        Variable("t", Domain(0, 50, 1)),
    ),
    (Variable("turn", Domain(-10, 10, 10)), Variable("accel", Domain(-5, 5, 5))),
)


def act(**settings: int) -> Action:
    return Action(tuple(Setting(k, v) for k, v in settings.items()))


def rule(strength: float, *actions: Action, **conds: tuple[int, int]) -> Rule:
    return Rule(
        tuple(Condition(k, lo, hi) for k, (lo, hi) in conds.items()),
        actions or (act(turn=10),),
        strength,
    )


def row(a: int, b: int, t: int = 0) -> list[int]:
    return [a, b, t]


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


# ------------------------------------------------------------- frozen states


def test_frozen_state_recursion_into_r0_succeeds() -> None:
    current = [rule(0.9, act(turn=10), a=(0, 30))]
    r0 = [rule(0.1, act(turn=-10), a=(40, 60)), rule(0.5, act(accel=5), a=(50, 100))]
    eng = Engine(current, SCHEMA, r0=r0)
    d = eng.decide({"a": 50, "b": 0, "t": 0})
    assert (d.source, d.winner, d.rule) == ("r0", 1, r0[1])
    assert d.r0_matching == (0, 1) and d.matching == ()
    assert d.action == {"turn": 0, "accel": 5}
    assert "reintroduction" in d.reason

    run = BatchInference(eng, 2, rng())
    out = run.step(np.array([row(50, 0), row(10, 0)]))
    assert out.tolist() == [[0, 5], [10, 0]]
    s = run.stats
    assert s.origin == ("set", "r0") and s.rules[1] == r0[1]
    assert s.firings.tolist() == [[0, 1], [1, 0]] and s.total.tolist() == [1, 1]
    assert run.reintroduced == (r0[1],) and run.new_rules == ()
    assert len(run.engine.rules) == 1  # a reintroduction candidate is not added


def test_recursion_also_frozen_leads_to_covering() -> None:
    eng = Engine([rule(0.9, a=(0, 30))], SCHEMA, r0=[rule(0.5, a=(90, 100))])
    state = {"a": 50, "b": 3, "t": 7}
    d = eng.decide(state, rng(1))
    assert d.source == "cover" and d.winner == -1 and d.new_rule is d.rule
    assert d.rule is not None and d.rule.strength == 0.0 and d.rule.matches(state)
    assert "R0 is frozen too" in d.reason
    for name, value in d.action.items():
        assert value in SCHEMA.action(name).domain  # type: ignore[union-attr]
    assert len(eng.rules) == 1  # decide() does not add it

    run = BatchInference(eng, 1, rng(1))
    first = run.step(np.array([row(50, 3, 7)]))
    assert first.tolist() == [[d.action["turn"], d.action["accel"]]]  # same draws as decide
    assert run.new_rules == (d.rule,)
    run.step(np.array([row(50, 3, 7)]))  # the covering rule now matches: no second cover
    s = run.stats
    assert s.origin == ("set", "cover") and s.firings.tolist() == [[0, 2]]
    assert len(run.episode_engine(0).rules) == 2 and len(run.engine.rules) == 1
    assert len(eng.rules) == 1


def test_depth_bound_zero_skips_the_subtask() -> None:
    r0 = [rule(0.5, a=(0, 100))]
    eng = Engine([rule(0.9, b=(4, 4))], SCHEMA, r0=r0, config=EngineConfig(max_depth=0))
    d = eng.decide({"a": 50, "b": 0, "t": 0}, rng())
    assert d.source == "cover" and "depth bound" in d.reason
    deep = Engine([rule(0.9, b=(4, 4))], SCHEMA, r0=r0, config=EngineConfig(max_depth=5))
    assert deep.decide({"a": 50, "b": 0, "t": 0}).source == "r0"


def test_empty_current_set_recurses_and_empty_r0_covers() -> None:
    eng = Engine([], SCHEMA, r0=[rule(0.5, a=(0, 100))])
    assert eng.decide({"a": 50, "b": 0, "t": 0}).source == "r0"
    assert Engine([], SCHEMA).decide({"a": 50, "b": 0, "t": 0}, rng()).source == "cover"


def test_covering_needs_an_rng_in_decide() -> None:
    with pytest.raises(ValueError, match="rng"):
        Engine([], SCHEMA).decide({"a": 0, "b": 0, "t": 0})


def test_cover_rule_window_exclude_and_off_domain_readings() -> None:
    g = rng(3)
    exact = make_cover_rule({"a": 30, "b": 2, "t": 9}, SCHEMA, CoverConfig(), g)
    assert [(c.sensor, c.lo, c.hi) for c in exact.conditions] == [
        ("a", 30, 30),
        ("b", 2, 2),
        ("t", 9, 9),
    ]
    wide = make_cover_rule(
        {"a": 100, "b": 0, "t": 9}, SCHEMA, CoverConfig(window=1, exclude=("t",)), g
    )
    assert [(c.sensor, c.lo, c.hi) for c in wide.conditions] == [("a", 90, 220), ("b", 0, 1)]
    # off the grid: enclosed by its grid neighbours; out of range / missing: no condition.
    odd = make_cover_rule({"a": 35, "b": 9}, SCHEMA, CoverConfig(), g)
    assert [(c.sensor, c.lo, c.hi) for c in odd.conditions] == [("a", 30, 40)]
    assert odd.matches({"a": 35, "b": 9})
    assert len(odd.actions) == 1 and {s.variable for s in odd.actions[0].settings} == {
        "turn",
        "accel",
    }
    with pytest.raises(ValueError):
        CoverConfig(window=-1)


def test_covering_in_one_step_goes_by_ascending_episode_and_is_reproducible() -> None:
    eng = Engine([rule(0.9, b=(4, 4))], SCHEMA)
    states = np.array([row(10, 0), row(20, 4), row(30, 1), row(40, 2)])
    runs = [BatchInference(eng, 4, rng(11)) for _ in range(2)]
    outs = [r.step(states) for r in runs]
    assert np.array_equal(outs[0], outs[1])
    covers = runs[0].new_rules
    assert covers == runs[1].new_rules
    assert [c.condition_for("a").lo for c in covers] == [10, 30, 40]  # type: ignore[union-attr]
    mirror = rng(11)
    expect = [
        make_cover_rule({"a": a, "b": b, "t": 0}, SCHEMA, CoverConfig(), mirror)
        for a, b in ((10, 0), (30, 1), (40, 2))
    ]
    assert list(covers) == expect


def test_partial_policy_picks_most_satisfied_conditions() -> None:
    rules = [
        rule(0.9, act(turn=10), a=(0, 10), b=(0, 0), t=(0, 0)),
        rule(0.1, act(turn=-10), a=(50, 60), b=(2, 2), t=(30, 30)),
        rule(0.5, act(accel=5), a=(50, 60), b=(0, 0), t=(30, 30)),
    ]
    eng = Engine(rules, SCHEMA, config=EngineConfig(frozen_policy="partial"))
    d = eng.decide({"a": 50, "b": 2, "t": 0})  # rule 1 satisfies 2 of 3, others 1
    assert (d.source, d.winner) == ("partial", 1) and "2 of 3" in d.reason
    d = eng.decide({"a": 50, "b": 1, "t": 5})  # rules 1 and 2 tie on 1 condition: strength
    assert (d.source, d.winner) == ("partial", 2)
    d = eng.decide({"a": 200, "b": 4, "t": 50}, rng())  # nothing satisfied at all
    assert d.source == "cover"
    run = BatchInference(eng, 1, rng())
    run.step(np.array([row(50, 2, 0)]))
    assert run.stats.firings.tolist() == [[0, 1, 0]]


def test_policy_none_fires_nothing_and_sends_the_default() -> None:
    eng = Engine(
        [rule(0.9, a=(0, 10))],
        SCHEMA,
        config=EngineConfig(frozen_policy=FrozenPolicy.NONE),
        default_action={"accel": 5},
    )
    d = eng.decide({"a": 50, "b": 0, "t": 0})
    assert d.source == "none" and d.rule is None and d.action == {"turn": 0, "accel": 5}
    run = BatchInference(eng, 2, rng())
    out = run.step(np.array([row(50, 0), row(0, 0)]))
    assert out.tolist() == [[0, 5], [10, 5]]
    assert run.stats.total.tolist() == [0, 1]


def test_bad_configuration_raises() -> None:
    with pytest.raises(ValueError, match="default_action"):
        Engine([], SCHEMA, default_action={"nope": 1})
    with pytest.raises(ValueError, match="control variable"):
        Engine([Rule((), (act(nope=1),), 0.0)], SCHEMA)
    with pytest.raises(ValueError):
        EngineConfig(max_depth=-1)
    with pytest.raises(ValueError):
        EngineConfig(strategy="loudest")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="single-episode"):
        BatchInference(Engine([], SCHEMA), 2, rng(), trace=True)
    with pytest.raises(ValueError, match="shape"):
        BatchInference(Engine([], SCHEMA), 2, rng()).step(np.zeros((3, 3), dtype=np.int64))


# ------------------------------------------------------ conflict resolution


def test_strength_tie_broken_by_order_and_reported() -> None:
    rules = [rule(0.2, a=(0, 100)), rule(0.7, a=(0, 50)), rule(0.7, a=(0, 100))]
    d = Engine(rules, SCHEMA).decide({"a": 20, "b": 0, "t": 0})
    assert (d.winner, d.tie, d.matching) == (1, True, (0, 1, 2))
    assert "tie with rule(s) 2 broken by order" in d.reason
    d = Engine(rules, SCHEMA).decide({"a": 80, "b": 0, "t": 0})
    assert (d.winner, d.tie) == (2, False)


def test_specificity_then_strength_then_order() -> None:
    rules = [
        rule(0.9, a=(0, 100)),
        rule(0.1, a=(0, 100), b=(0, 4)),
        rule(0.3, a=(0, 100), b=(0, 4)),
        rule(0.3, b=(0, 4), a=(0, 100)),
    ]
    d = Engine(rules, SCHEMA, config=EngineConfig(strategy="specificity")).decide(
        {"a": 1, "b": 1, "t": 0}
    )
    assert (d.winner, d.tie) == (2, True) and "2 conditions" in d.reason


def test_random_strategy_draws_by_strength_and_uniform_when_zero() -> None:
    cfg = EngineConfig(strategy=Strategy.RANDOM)
    weighted = Engine([rule(1.0, a=(0, 100)), rule(3.0, a=(0, 100))], SCHEMA, config=cfg)
    s = {"a": 0, "b": 0, "t": 0}
    assert [weighted.decide(s, u=u).winner for u in (0.1, 0.3, 0.9)] == [0, 1, 1]
    zero = Engine([rule(0.0, a=(0, 100))] * 4, SCHEMA, config=cfg)
    assert [zero.decide(s, u=u).winner for u in (0.0, 0.26, 0.51, 0.99)] == [0, 1, 2, 3]
    g = rng(5)
    counts = Counter(weighted.decide(s, g).winner for _ in range(2000))
    assert 0.2 < counts[0] / 2000 < 0.3
    with pytest.raises(ValueError, match="rng"):
        weighted.decide(s)


# --------------------------------------------------------- action sequences


def test_action_sequences_run_over_successive_steps_without_matching() -> None:
    seq = rule(0.5, act(turn=10), act(accel=5), act(turn=-10, accel=-5), a=(0, 10))
    other = rule(0.9, act(accel=-5), b=(3, 3))
    eng = Engine([seq, other], SCHEMA)
    run = BatchInference(eng, 2, rng())
    both = np.array([row(0, 0), row(50, 3)])
    outs = [run.step(both).tolist()]
    assert run.pending.tolist() == [True, False]
    # now rule 1 would match episode 0 too: it is ignored while the sequence runs
    outs.append(run.step(np.array([row(0, 3), row(50, 3)])).tolist())
    outs.append(run.step(np.array([row(0, 3), row(50, 3)]), np.array([False, True])).tolist())
    outs.append(run.step(np.array([row(0, 3), row(50, 3)])).tolist())
    outs.append(run.step(np.array([row(0, 3), row(50, 3)])).tolist())
    assert [o[0] for o in outs] == [[10, 0], [0, 5], [0, 0], [-10, -5], [0, -5]]
    assert all(o[1] == [0, -5] for o in outs)
    s = run.stats
    assert s.firings.tolist() == [[1, 1], [0, 5]]  # a sequence is one firing
    assert s.total.tolist() == [2, 5]
    assert not run.pending.any()


def test_a_covering_rule_and_r0_rule_may_carry_sequences() -> None:
    r0 = [rule(0.5, act(turn=10), act(turn=-10), a=(0, 100))]
    run = BatchInference(Engine([rule(0.9, b=(4, 4))], SCHEMA, r0=r0), 1, rng())
    outs = [run.step(np.array([row(50, 0)])).tolist() for _ in range(3)]
    assert outs == [[[10, 0]], [[-10, 0]], [[10, 0]]]
    assert run.stats.firings.tolist() == [[0, 2]]


# --------------------------------------------------------------- statistics


def _random_states(schema: Schema, g: np.random.Generator, b: int) -> np.ndarray:
    cols = []
    for v in schema.sensors:
        vals = np.array((*v.domain.values, v.domain.max + 7), dtype=np.int64)
        cols.append(vals[g.integers(len(vals), size=b)])
    return np.stack(cols, axis=1)


def _numpy_rules(schema: Schema, g: np.random.Generator, n: int, p: float) -> list[Rule]:
    """Random rules: each sensor conditioned with probability p, random interval, 1-2 actions."""
    out = []
    for _ in range(n):
        conds = []
        for v in schema.sensors:
            if g.random() < p:
                vals = v.domain.values
                i, j = sorted(g.integers(len(vals), size=2).tolist())
                conds.append(Condition(v.name, vals[i], vals[j]))
        acts = tuple(
            act(**{a.name: int(g.choice(a.domain.values))})
            for a in schema.actions[: int(g.integers(1, 3))]
        )
        out.append(Rule(tuple(conds), acts, float(g.choice([0.0, 0.3, 0.3, 0.8]))))
    return out


@st.composite
def engines(draw: st.DrawFn) -> tuple[Schema, list[Rule], list[Rule], EngineConfig]:
    """``rulelang.strategies`` rule sets mixed with denser numpy-drawn ones (more frozen states)."""
    schema = draw(rst.schemas(max_sensors=4))
    if draw(st.booleans()):
        rules = list(draw(rst.rule_sets(schema, max_rules=12)).rules)
        r0 = list(draw(rst.rule_sets(schema, min_rules=1, max_rules=4)).rules)
    else:
        g = rng(draw(st.integers(0, 2**32 - 1)))
        rules = _numpy_rules(schema, g, draw(st.integers(0, 12)), 0.8)
        r0 = _numpy_rules(schema, g, draw(st.integers(1, 6)), 0.4)
    cfg = EngineConfig(
        strategy=draw(st.sampled_from(registered())),
        frozen_policy=draw(st.sampled_from(list(FrozenPolicy))),
        max_depth=draw(st.integers(0, 2)),
        cover=CoverConfig(window=draw(st.integers(0, 1))),
    )
    return schema, rules, r0, cfg


@settings(max_examples=60, deadline=None)
@given(case=engines(), seed=st.integers(0, 2**32 - 1))
def test_firings_sum_to_total_firings(case: Any, seed: int) -> None:
    schema, rules, r0, cfg = case
    g = rng(seed)
    b = 6
    run = BatchInference(Engine(rules, schema, r0=r0, config=cfg), b, g)
    decisions = np.zeros(b, dtype=np.int64)
    for _ in range(12):
        active = g.random(b) < 0.8
        decisions += active & ~run.pending
        run.step(_random_states(schema, g, b), active)
    s = run.stats
    assert s.firings.shape == (b, len(s.rules)) == (b, len(s.origin))
    assert np.array_equal(s.firings.sum(axis=1), s.total)  # Σ_i f_ip = tf_p
    assert s.origin[: len(rules)] == ("set",) * len(rules) and s.n_set == len(rules)
    assert len(s.indices("cover")) == len(run.new_rules)
    if cfg.frozen_policy is not FrozenPolicy.NONE:  # every decision fires some rule
        assert np.array_equal(s.total, decisions)
    else:
        assert (s.total <= decisions).all()
    assert len(run.engine.rules) == len(rules)  # covering rules are per episode
    per_episode = [len(run.episode_engine(e).rules) - len(rules) for e in range(b)]
    assert sum(per_episode) == len(run.new_rules)
    assert all(0 <= s.episode[i] < b for i in s.indices("cover"))


def test_a_covering_rule_beats_a_matching_rule_of_negative_strength_in_a_batch() -> None:
    """A cover (strength 0) made earlier in the episode outranks a shared rule at -1."""
    schema = Schema(
        sensors=(Variable("a", Domain(0, 0, 1, ())),),
        actions=(Variable("b", Domain(0, 1, 1, ())),),
        aliases={},
    )
    shared = [Rule((Condition("a", 0, 0),), (Action((Setting("b", 0),)),), -1.0)]
    cfg = EngineConfig(strategy=Strategy.STRENGTH, frozen_policy=FrozenPolicy.RECURSION)
    engine = Engine(shared, schema, config=cfg)
    run = BatchInference(engine, 1, rng(0))
    mirror, g = engine.copy(), rng(0)
    for a in (7, 0, 0):  # 7 is outside every rule: a cover is made; then a = 0 matches both
        out = run.step(np.array([[a]]))
        d = mirror.decide({"a": a}, g)
        if d.new_rule is not None:
            mirror.add_rules([d.new_rule])
        assert out[0].tolist() == [d.action["b"]]
    assert run.stats.firings[0].tolist() == [0, 3]  # the cover fired every time


@settings(max_examples=80, deadline=None)
@given(case=engines(), seed=st.integers(0, 2**32 - 1))
def test_decide_and_batch_inference_agree_decision_for_decision(case: Any, seed: int) -> None:
    schema, rules, r0, cfg = case
    rules = [Rule(r.conditions, r.actions[:1], r.strength) for r in rules]  # no sequences here
    r0 = [Rule(r.conditions, r.actions[:1], r.strength) for r in r0]
    engine = Engine(rules, schema, r0=r0, config=cfg)
    b = 5
    run = BatchInference(engine, b, rng(seed))
    # The mirror: one engine per episode (covering rules serve their own episode only).
    mirrors, g_mirror = [engine.copy() for _ in range(b)], rng(seed)
    own: list[list[int]] = [[] for _ in range(b)]  # global cover ids of each episode
    g_states = rng(seed + 1)
    fired: Counter[tuple[str, int]] = Counter()
    covers: list[Rule] = []
    r0_fired: Counter[Rule] = Counter()
    for _ in range(10):
        x = _random_states(schema, g_states, b)
        active = g_states.random(b) < 0.8
        out = run.step(x, active)
        dec = np.flatnonzero(active)
        us = g_mirror.random(dec.size) if cfg.strategy.draws and dec.size else None
        step_covers: list[tuple[int, Rule]] = []
        for k, p in enumerate(dec.tolist()):
            state = dict(zip(schema.sensor_names, x[p].tolist(), strict=True))
            d = mirrors[p].decide(state, g_mirror, u=None if us is None else float(us[k]))
            assert out[p].tolist() == [d.action[a] for a in schema.action_names]
            if d.source in ("set", "partial"):
                if d.winner < len(rules):
                    fired["set", d.winner] += 1
                else:
                    fired["cover", own[p][d.winner - len(rules)]] += 1
            elif d.source == "r0":
                assert d.rule is not None
                r0_fired[d.rule] += 1
            elif d.source == "cover":
                assert d.new_rule is not None
                fired["cover", len(covers) + len(step_covers)] += 1
                step_covers.append((p, d.new_rule))
        for p, r in step_covers:
            own[p].append(len(covers))
            covers.append(r)
            mirrors[p].add_rules([r])
        assert (out[~active] == 0).all()
    s = run.stats
    assert list(run.new_rules) == covers
    got: Counter[tuple[str, int]] = Counter()
    got_r0: Counter[Rule] = Counter()
    cover_ids = s.indices("cover")
    for i, (rl, o) in enumerate(zip(s.rules, s.origin, strict=True)):
        n = int(s.firings[:, i].sum())
        if o == "set":
            got["set", i] += n
        elif o == "cover":
            got["cover", cover_ids.index(i)] += n
        else:
            got_r0[rl] += n
    assert +got == +fired and +got_r0 == +r0_fired
    event(f"covers={min(len(covers), 3)} r0={min(sum(r0_fired.values()), 1)}")


@settings(max_examples=60, deadline=None)
@given(case=engines(), seed=st.integers(0, 2**32 - 1))
def test_numba_step_equals_the_numpy_step(case: Any, seed: int) -> None:
    """With numba, BatchInference's common path runs in a kernel (rulelang._jit.infer_step):
    actions, firings, totals, covers and R0 entries equal the numpy code's, step by step."""
    import os

    from rulelang import _jit

    if not _jit.AVAILABLE:
        pytest.skip("numba not installed (the `fast` extra)")
    schema, rules, r0, cfg = case
    b = 5
    runs = []
    old = os.environ.get("RULELANG_JIT")
    try:
        for flag in ("0", "1"):
            os.environ["RULELANG_JIT"] = flag
            g = rng(seed)
            run = BatchInference(Engine(rules, schema, r0=r0, config=cfg), b, rng(seed + 1))
            outs = []
            for _ in range(12):
                active = g.random(b) < 0.8
                outs.append(run.step(_random_states(schema, g, b), active).tolist())
            s = run.stats
            runs.append((outs, s.firings.tolist(), s.total.tolist(), s.origin, s.rules, s.episode))
    finally:
        if old is None:
            os.environ.pop("RULELANG_JIT", None)
        else:
            os.environ["RULELANG_JIT"] = old
    assert runs[0] == runs[1]
