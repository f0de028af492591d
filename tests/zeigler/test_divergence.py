"""The decision table's what-ifs (zeigler.divergence) against the plain reference, and edits."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rulelang.ast import Action, Condition, Rule, Setting
from rulelang.schema import Schema
from rulelang.strategies import conditions, schemas, sensor_states
from zeigler.divergence import DecisionTable, compact_states, effective_action, reference_changed
from zeigler.edits import (
    Delete,
    Edit,
    Insert,
    InsertGroup,
    Move,
    Rebase,
    Replace,
    apply_edit,
    ranked,
)
from zeigler.task import pursuit_schema


@st.composite
def single_action_rules(draw: st.DrawFn, schema: Schema) -> Rule:
    conds = draw(conditions(schema, max_size=3))
    var = draw(st.sampled_from(schema.actions))
    act = Action((Setting(var.name, draw(st.sampled_from(var.domain.values))),))
    return Rule(conds, (act,), 0.0)


@st.composite
def cases(draw: st.DrawFn) -> tuple[Schema, tuple[Rule, ...], Edit, list[dict[str, int]]]:
    schema = draw(schemas(max_sensors=4, max_actions=2))
    rules = ranked(draw(st.lists(single_action_rules(schema), max_size=7)))
    n = len(rules)
    kinds = ["insert", "group", "rebase"] + (["replace", "delete"] if n else [])
    kinds += ["move"] if n >= 2 else []
    kind = draw(st.sampled_from(kinds))
    edit: Edit
    if kind == "replace":
        edit = Replace(draw(st.integers(0, n - 1)), draw(single_action_rules(schema)))
    elif kind == "insert":
        edit = Insert(draw(st.integers(0, n)), draw(single_action_rules(schema)))
    elif kind == "group":
        new = tuple(draw(st.lists(single_action_rules(schema), min_size=1, max_size=3)))
        edit = InsertGroup(draw(st.integers(0, n)), new)
    elif kind == "delete":
        edit = Delete(draw(st.integers(0, n - 1)))
    elif kind == "move":
        i = draw(st.integers(0, n - 1))
        before = draw(st.integers(0, n).filter(lambda b: b not in (i, i + 1)))
        edit = Move(i, before)
    else:
        edit = Rebase(tuple(draw(st.lists(single_action_rules(schema), max_size=4))))
    states = draw(st.lists(sensor_states(schema), min_size=1, max_size=30))
    return schema, rules, edit, states


@settings(max_examples=300, deadline=None)
@given(cases())
def test_table_agrees_with_the_reference(
    case: tuple[Schema, tuple[Rule, ...], Edit, list[dict[str, int]]],
) -> None:
    schema, rules, edit, states = case
    x = np.array([[s[n] for n in schema.sensor_names] for s in states], dtype=np.int32)
    table = DecisionTable(rules, x, schema)
    assert table.changed(edit).tolist() == reference_changed(rules, edit, states, schema).tolist()


@settings(max_examples=100, deadline=None)
@given(st.lists(st.lists(st.integers(-(2**20), 2**20), min_size=3, max_size=3), max_size=20))
def test_compact_states_keep_every_reading(rows: list[list[int]]) -> None:
    x = np.array(rows, dtype=np.int32).reshape(-1, 3)
    y = compact_states(x)
    assert np.array_equal(x, y)
    fits = x.size == 0 or (x.min() >= -(2**15) and x.max() < 2**15)
    assert y.dtype == (np.int16 if fits and x.size else x.dtype)


@settings(max_examples=50, deadline=None)
@given(cases())
def test_table_state_is_the_recorded_row(
    case: tuple[Schema, tuple[Rule, ...], Edit, list[dict[str, int]]],
) -> None:
    schema, rules, _, states = case
    x = np.array([[s[n] for n in schema.sensor_names] for s in states], dtype=np.int32)
    table = DecisionTable(rules, x, schema)
    for k in range(len(states)):
        assert table.state(k).tolist() == x[k].tolist()


def test_a_sequence_rule_makes_every_state_count_as_changed() -> None:
    schema = pursuit_schema()
    seq = Rule((), (Action((Setting("move", 1),)), Action((Setting("move", -1),))))
    x = np.zeros((5, 2), dtype=np.int32)
    table = DecisionTable([seq], x, schema)
    assert not table.exact
    assert table.changed(Delete(0)).all()


def test_effective_action_fills_unset_variables_with_zero() -> None:
    r = Rule((), (Action((Setting("b", 3),)),))
    assert effective_action(r, ("a", "b")) == (0, 3)


def _r(lo: int, hi: int, move: int) -> Rule:
    return Rule((Condition("offset", lo, hi),), (Action((Setting("move", move),)),))


def test_edits_by_hand() -> None:
    a, b, c = _r(-2, -1, -1), _r(0, 0, 0), _r(1, 2, 1)
    rules = ranked([a, b, c])
    assert [r.strength for r in rules] == [1.0, round(2 / 3, 4), round(1 / 3, 4)]
    assert apply_edit(rules, Move(0, 3)) == ranked([b, c, a])
    assert apply_edit(rules, Move(2, 0)) == ranked([c, a, b])
    assert apply_edit(rules, Delete(1)) == ranked([a, c])
    assert apply_edit(rules, InsertGroup(1, (c, a))) == ranked([a, c, a, b, c])
    with pytest.raises(ValueError):
        Move(1, 2)
    with pytest.raises(IndexError):
        apply_edit(rules, Delete(3))


def test_changed_states_by_hand() -> None:
    schema = pursuit_schema()
    rules = ranked([_r(-2, -1, -1), _r(0, 0, 0), _r(1, 2, 1)])
    x = np.array([[v, 0] for v in (-2, -1, 0, 1, 2)], dtype=np.int32)
    t = DecisionTable(rules, x, schema)
    # deleting the middle rule leaves offset 0 to no rule
    assert t.changed(Delete(1)).tolist() == [False, False, True, False, False]
    # a catch-all on top that moves right changes every state that did not move right
    assert t.changed(Insert(0, _r(-2, 2, 1))).tolist() == [True, True, True, False, False]
    # the same catch-all at the end changes nothing: every state was decided above it
    assert not t.changed(Insert(3, _r(-2, 2, 1))).any()
