"""Genetic operators (design.md §5 step 6): crossover, mutation, and-combination, as properties."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rulelang.ast import Action, Condition, Rule, Setting
from zeigler.operators import and_combine, crossover, generate_rules, mutate, rule_key
from zeigler.robot_schema import robot_schema

SCHEMA = robot_schema()
SENSORS = ("speed", "asonar_1", "asonar_2", "asonar_4", "o_s_2")


@st.composite
def conditions(draw: st.DrawFn) -> tuple[Condition, ...]:
    names = draw(st.lists(st.sampled_from(SENSORS), unique=True, max_size=4))
    out = []
    for n in names:
        var = SCHEMA.sensor(n)
        assert var is not None
        vals = var.domain.values
        i = draw(st.integers(0, len(vals) - 1))
        j = draw(st.integers(i, len(vals) - 1))
        out.append(Condition(n, vals[i], vals[j]))
    return tuple(out)


@st.composite
def actions(draw: st.DrawFn) -> Action:
    names = draw(
        st.lists(st.sampled_from(SCHEMA.action_names), unique=True, min_size=1, max_size=2)
    )
    settings_ = []
    for n in names:
        var = SCHEMA.action(n)
        assert var is not None
        settings_.append(Setting(n, draw(st.sampled_from(var.domain.values))))
    return Action(tuple(settings_))


@st.composite
def rules(draw: st.DrawFn) -> Rule:
    acts = tuple(draw(st.lists(actions(), min_size=1, max_size=3)))
    return Rule(draw(conditions()), acts, draw(st.floats(0, 1)))


def test_crossover_by_hand() -> None:
    a = Rule((Condition("speed", 0, 10),), (Action((Setting("change_in_speed", 5),)),), 0.5)
    b = Rule((Condition("asonar_4", 0, 50),), (Action((Setting("change_in_angle", 10),)),), 0.2)
    c1, c2 = crossover(a, b)
    assert c1 == Rule(a.conditions, b.actions, 0.5)
    assert c2 == Rule(b.conditions, a.actions, 0.2)


def test_and_combination_by_hand() -> None:
    a = Rule(
        (Condition("speed", 0, 20), Condition("asonar_1", 0, 100)),
        (Action((Setting("change_in_speed", 5),)),),
    )
    b = Rule((Condition("speed", 10, 40),), (Action((Setting("change_in_angle", -10),)),))
    c = and_combine(a, b)
    assert c is not None
    assert c.conditions == (Condition("asonar_1", 0, 100), Condition("speed", 10, 20))
    assert c.actions == a.actions + b.actions
    far = Rule((Condition("speed", 30, 40),), b.actions)
    assert and_combine(a, far) is None  # speed 0..20 and 30..40 never hold together


def test_mutation_needs_an_alternative() -> None:
    from rulelang.schema import Domain, Schema, Variable

    one = Schema((Variable("s", Domain(0, 1)),), (Variable("x", Domain(3, 3)),))
    r = Rule((), (Action((Setting("x", 3),)),))
    with pytest.raises(ValueError):
        mutate(r, one, np.random.default_rng(0))


@settings(max_examples=150, deadline=None)
@given(rules(), rules())
def test_crossover_children_hold_exactly_the_parents_parts(a: Rule, b: Rule) -> None:
    c1, c2 = crossover(a, b)
    assert Counter([c1.conditions, c2.conditions]) == Counter([a.conditions, b.conditions])
    assert Counter([c1.actions, c2.actions]) == Counter([a.actions, b.actions])
    assert c1.conditions == a.conditions and c1.actions == b.actions


@settings(max_examples=150, deadline=None)
@given(rules(), st.integers(0, 2**32 - 1))
def test_mutation_changes_only_the_action_within_its_domain(r: Rule, seed: int) -> None:
    m = mutate(r, SCHEMA, np.random.default_rng(seed))
    assert m.conditions == r.conditions and m.strength == r.strength
    assert len(m.actions) == len(r.actions)
    changed = [k for k in range(len(r.actions)) if m.actions[k] != r.actions[k]]
    assert len(changed) == 1
    new = m.actions[changed[0]]
    old = r.actions[changed[0]]
    assert [s.variable for s in new.settings] == [s.variable for s in old.settings]
    for s in new.settings:
        var = SCHEMA.action(s.variable)
        assert var is not None and s.value in var.domain


@settings(max_examples=150, deadline=None)
@given(rules(), rules(), st.data())
def test_and_combination_is_the_union_of_conditions(a: Rule, b: Rule, data: st.DataObject) -> None:
    c = and_combine(a, b)
    shared = {x.sensor for x in a.conditions} & {x.sensor for x in b.conditions}
    empty = any(
        max(x.lo, y.lo) > min(x.hi, y.hi)
        for x in a.conditions
        for y in b.conditions
        if x.sensor == y.sensor
    )
    if empty:
        assert c is None
        return
    assert c is not None
    assert {x.sensor for x in c.conditions} == {x.sensor for x in a.conditions + b.conditions}
    assert c.actions == a.actions + b.actions
    # complexity is the sum; a sensor both rules test is one (intersected) condition
    assert c.complexity == a.complexity + b.complexity - len(shared)
    if not shared:
        assert c.complexity == a.complexity + b.complexity
        assert set(c.conditions) == set(a.conditions) | set(b.conditions)
    # the combined condition holds exactly where both conditions hold
    state = {
        n: data.draw(st.sampled_from(SCHEMA.sensor(n).domain.values))  # type: ignore[union-attr]
        for n in SENSORS
    }
    assert c.matches(state) == (a.matches(state) and b.matches(state))


@settings(max_examples=60, deadline=None)
@given(st.lists(rules(), min_size=2, max_size=8), st.integers(0, 2**32 - 1), st.booleans())
def test_generated_rules_are_new_and_well_formed(
    space: list[Rule], seed: int, original: bool
) -> None:
    new = generate_rules(
        space,
        SCHEMA,
        np.random.default_rng(seed),
        crossover_pairs=4,
        mutation=0.25,
        and_combination=0.5 if original else 0.0,
    )
    keys = [rule_key(n.rule) for n in new]
    assert len(set(keys)) == len(keys)
    assert not set(keys) & {rule_key(r) for r in space}
    for n in new:
        assert n.origin in ("crossover", "mutation", "and")
        assert 0 <= n.parent < len(space)
        assert n.rule.conditions == space[n.parent].conditions or n.origin == "and"
        if not original:
            assert n.origin != "and"


def test_generate_rules_is_deterministic_for_a_seed() -> None:
    space = [
        Rule((Condition("speed", 0, 10),), (Action((Setting("change_in_speed", 5),)),)),
        Rule((Condition("asonar_4", 0, 50),), (Action((Setting("change_in_angle", 10),)),)),
        Rule((Condition("asonar_2", 0, 50),), (Action((Setting("change_in_angle", -10),)),)),
    ]
    kw = dict(crossover_pairs=5, mutation=0.25, and_combination=0.5)
    a = generate_rules(space, SCHEMA, np.random.default_rng(3), **kw)  # type: ignore[arg-type]
    b = generate_rules(space, SCHEMA, np.random.default_rng(3), **kw)  # type: ignore[arg-type]
    assert a == b and a
