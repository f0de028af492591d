"""The racing learner's rule operators (zeigler.refine) and proposals, as properties.

Every operator's child validates against the schema, reads back from its printed
form, and differs from its parent; proposals are only ever made from rules that fired
on the recorded problems, and never duplicate a rule of the list.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rulelang.ast import Action, Condition, Header, Rule, RuleSet, Setting
from rulelang.parser import parse
from rulelang.printer import format_rule_set
from rulelang.schema import Schema
from rulelang.strategies import conditions, schemas, sensor_states
from rulelang.validate import find_errors
from zeigler import refine
from zeigler.edits import Delete, Insert, InsertGroup, Move, Replace, apply_edit, ranked
from zeigler.operators import rule_key
from zeigler.pools import ProblemPool, Record
from zeigler.proposals import KINDS, ProposalContext, propose
from zeigler.task import PursuitTask


@st.composite
def parent_rules(draw: st.DrawFn, schema: Schema) -> Rule:
    conds = draw(conditions(schema, max_size=3))
    var = draw(st.sampled_from(schema.actions))
    act = Action((Setting(var.name, draw(st.sampled_from(var.domain.values))),))
    return Rule(conds, (act,), draw(st.floats(0, 1)))


def _check_child(child: Rule | None, parent: Rule, schema: Schema) -> None:
    if child is None:
        return
    assert rule_key(child) != rule_key(parent), "a child must differ from its parent"
    rs = RuleSet((child,), Header("s", "t"))
    assert find_errors(rs, schema) == []
    assert parse(format_rule_set(rs), schema=schema).rules == (child,)


Op = Callable[[Rule, Schema, dict[str, int], np.random.Generator], Rule | None]

OPERATORS: dict[str, Op] = {
    "shift_bound": lambda r, s, st_, g: refine.shift_bound(r, s, g),
    "widen": lambda r, s, st_, g: refine.widen(r, s, g),
    "narrow": lambda r, s, st_, g: refine.narrow(r, s, g),
    "drop_condition": lambda r, s, st_, g: refine.drop_condition(r, g),
    "add_condition": lambda r, s, st_, g: refine.add_condition(r, s, st_, g, s.sensor_names),
    "exclude_state": lambda r, s, st_, g: refine.exclude_state(r, s, st_),
    "include_state": lambda r, s, st_, g: refine.include_state(r, s, st_),
    "change_action": lambda r, s, st_, g: refine.change_action(r, s, g),
    "swap_sensor": lambda r, s, st_, g: refine.swap_sensor(r, s, g, s.sensor_names),
    "hold_memory": lambda r, s, st_, g: refine.hold_memory(
        r, s, st_, {s.sensor_names[0]: s.action_names[0]}
    ),
}


@settings(max_examples=60, deadline=None)
@pytest.mark.parametrize("name", sorted(OPERATORS))
@given(data=st.data(), seed=st.integers(0, 2**32 - 1))
def test_operator_children_are_valid_new_rules(name: str, data: st.DataObject, seed: int) -> None:
    schema = data.draw(schemas(max_sensors=4, max_actions=2))
    parent = data.draw(parent_rules(schema))
    state = data.draw(sensor_states(schema))
    child = OPERATORS[name](parent, schema, state, np.random.default_rng(seed))
    _check_child(child, parent, schema)


@settings(max_examples=60, deadline=None)
@given(data=st.data(), seed=st.integers(0, 2**32 - 1))
def test_state_rules_match_their_state(data: st.DataObject, seed: int) -> None:
    schema = data.draw(schemas(max_sensors=4, max_actions=2))
    state = data.draw(sensor_states(schema))
    rule = refine.state_rule(state, schema, np.random.default_rng(seed), schema.sensor_names)
    assert rule is not None and rule.matches(state)
    rs = RuleSet((rule,), Header("s", "t"))
    assert find_errors(rs, schema) == []


def test_exclude_and_include_by_hand() -> None:
    task = PursuitTask()
    r = Rule((Condition("offset", -2, 2),), (Action((Setting("move", 1),)),))
    cut = refine.exclude_state(r, task.schema, {"offset": 0, "noise": 0})
    assert cut is not None and not cut.matches({"offset": 0, "noise": 0})
    narrow = Rule((Condition("offset", 1, 1),), r.actions)
    assert refine.exclude_state(narrow, task.schema, {"offset": 1, "noise": 0}) is None
    grown = refine.include_state(narrow, task.schema, {"offset": -1, "noise": 3})
    assert grown == Rule((Condition("offset", -1, 1),), r.actions)


def _pool(task: PursuitTask, rules: tuple[Rule, ...], n: int, seed: int) -> ProblemPool:
    seeds = np.random.SeedSequence(seed).spawn(n)
    ev = task.evaluate(rules, rules, seeds, record=True)
    assert ev.states is not None and ev.success is not None
    recs = [
        Record(k, s, float(c), bool(ok), st_)
        for k, (s, c, ok, st_) in enumerate(
            zip(seeds, ev.credit, ev.success, ev.states, strict=True)
        )
    ]
    pool = ProblemPool(recs)
    pool.index(rules, task.schema)
    return pool


@st.composite
def pursuit_lists(draw: st.DrawFn) -> tuple[Rule, ...]:
    task = PursuitTask()
    rules = draw(st.lists(parent_rules(task.schema), min_size=1, max_size=6, unique_by=rule_key))
    return ranked(rules)


@settings(max_examples=40, deadline=None)
@given(pursuit_lists(), st.integers(0, 2**32 - 1))
def test_proposals_come_from_rules_that_fired_and_add_no_duplicates(
    rules: tuple[Rule, ...], seed: int
) -> None:
    task = PursuitTask(max_step=12)
    pool = _pool(task, rules, 20, seed)
    fired = np.bincount(pool.table.first[pool.table.first >= 0], minlength=len(rules))
    ctx = ProposalContext(rules, pool, task.schema, task.schema.sensor_names)
    props = propose(ctx, np.random.default_rng(seed), 40)
    have = {rule_key(r) for r in rules}
    for p in props:
        assert p.kind in KINDS
        if p.parent is not None:
            assert fired[p.parent] > 0, f"{p.kind} made a child of a rule that never fired"
        e = p.edit
        if isinstance(e, Replace | Delete | Move):
            assert fired[e.index] > 0
        new = (
            (e.rule,)
            if isinstance(e, Replace | Insert)
            else (e.rules if isinstance(e, InsertGroup) else ())
        )
        assert not {rule_key(r) for r in new} & have
        assert apply_edit(rules, e) != rules
