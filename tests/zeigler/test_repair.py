"""Repairs (zeigler.repair): a raced rule narrowed toward the problems it helped.

The interval search agrees with a plain search over every interval; a repaired rule
validates, reads back from its printed form, differs from its parent, takes only
states its parent took, and predicts exactly the gains of the states it keeps.
"""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from rulelang.ast import Action, Condition, Header, Rule, RuleSet, Setting
from rulelang.parser import parse
from rulelang.printer import format_rule_set
from rulelang.schema import Domain, Schema, Variable
from rulelang.strategies import conditions, schemas, sensor_states
from rulelang.validate import find_errors
from zeigler.operators import rule_key
from zeigler.repair import best_interval, narrow_to_gain, validated_repair

_gains = st.floats(-100, 100, allow_nan=False).map(lambda x: round(x, 3))


@settings(max_examples=200, deadline=None)
@given(st.lists(_gains, min_size=1, max_size=30))
def test_best_interval_is_the_widest_of_the_best_sums(xs: list[float]) -> None:
    bins = np.array(xs)
    a, b, total = best_interval(bins)
    sums = {(i, j): float(bins[i : j + 1].sum()) for i in range(len(xs)) for j in range(i, len(xs))}
    best = max(sums.values())
    assert np.isclose(total, best, atol=1e-6)
    assert np.isclose(sums[(a, b)], total, atol=1e-6)
    widest = max(j - i for (i, j), v in sums.items() if np.isclose(v, best, atol=1e-9))
    assert b - a == widest


def _parent(draw: st.DrawFn, schema: Schema) -> Rule:
    conds = draw(conditions(schema, max_size=2))
    var = schema.actions[0]
    return Rule(conds, (Action((Setting(var.name, var.domain.values[0]),)),), 0.5)


@settings(max_examples=100, deadline=None)
@given(data=st.data())
def test_a_repair_is_a_valid_narrower_rule_that_predicts_its_kept_gains(
    data: st.DataObject,
) -> None:
    schema = data.draw(schemas(max_sensors=4, max_actions=1))
    parent = _parent(data.draw, schema)
    states = [s for s in data.draw(st.lists(sensor_states(schema), min_size=1, max_size=25))]
    states = [s for s in states if parent.matches(s)]
    assume(states)
    gains = np.array(data.draw(st.lists(_gains, min_size=len(states), max_size=len(states))))
    names = schema.sensor_names
    arr = np.array([[s[n] for n in names] for s in states], dtype=np.int64)
    fix = narrow_to_gain(parent, schema, names, arr, gains)
    if fix is None:
        return
    child = fix.rule
    assert rule_key(child) != rule_key(parent)
    rs = RuleSet((child,), Header("s", "t"))
    assert find_errors(rs, schema) == []
    assert parse(format_rule_set(rs), schema=schema).rules == (child,)
    kept = [child.matches(s) for s in states]
    assert all(parent.matches(s) for s, k in zip(states, kept, strict=True) if k)
    assert fix.kept == sum(kept)
    assert np.isclose(fix.predicted, gains[np.array(kept)].sum())
    assert fix.predicted > gains.sum()


def test_a_repair_cuts_away_the_states_it_hurt() -> None:
    grid = Domain(0, 100, 10)
    schema = Schema(
        (Variable("near", grid), Variable("far", grid)), (Variable("turn", Domain(-1, 1, 1)),)
    )
    parent = Rule((Condition("near", 0, 100),), (Action((Setting("turn", 1),)),), 0.5)
    # it helped where "near" read 0..30 and hurt where it read 60..100
    near = np.array([0, 10, 20, 30, 60, 70, 80, 90, 100])
    gains = np.array([5.0, 4.0, 6.0, 3.0, -9.0, -8.0, -7.0, -9.0, -6.0])
    states = np.stack([near, np.full_like(near, 50)], axis=1)
    fix = narrow_to_gain(parent, schema, ("near", "far"), states, gains)
    assert fix is not None
    assert fix.rule.condition_for("near") == Condition("near", 0, 50)
    assert fix.predicted == 18.0 and fix.kept == 4


def test_a_validated_repair_must_gain_on_the_problems_it_was_not_fitted_on() -> None:
    grid = Domain(0, 100, 10)
    schema = Schema((Variable("near", grid),), (Variable("turn", Domain(-1, 1, 1)),))
    parent = Rule((Condition("near", 0, 100),), (Action((Setting("turn", 1),)),), 0.5)
    near = np.array([0, 10, 20, 30, 60, 70, 80, 90] * 2)
    states = near[:, None]
    fold = np.arange(16) < 8
    helps_low = np.array([5.0, 4.0, 6.0, 3.0, -9.0, -8.0, -7.0, -9.0])
    same = validated_repair(parent, schema, ("near",), states, np.tile(helps_low, 2), fold)
    assert same is not None and same.rule.condition_for("near") == Condition("near", 0, 50)
    assert same.predicted == 36.0 and same.kept == 8
    # the other fold says the opposite: no cut gains on the problems it was not fitted on
    flipped = np.concatenate([helps_low, -helps_low])
    assert validated_repair(parent, schema, ("near",), states, flipped, fold) is None
