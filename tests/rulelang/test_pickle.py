"""Rules cross to worker processes by pickle (issue 7): compact, exact, spans kept."""

from __future__ import annotations

import copy
import pickle

from hypothesis import given, settings
from hypothesis import strategies as st

from rulelang.ast import Action, Condition, Rule, Setting, Span
from rulelang.parser import parse
from rulelang.strategies import rule_sets, schemas
from zeigler.robot_schema import robot_schema

SOURCE = """\
if ((speed is [0 10]) (asonar_4 is [90 220]))
then ((change_in_speed is [5]) (change_in_angle is [-10]))
strength 0.5
"""


def _same(a: Rule, b: Rule) -> None:
    """Equal, and equal in the fields equality ignores (spans) and in field order."""
    assert a == b
    assert a.span == b.span
    assert [c.span for c in a.conditions] == [c.span for c in b.conditions]
    assert [x.span for x in a.actions] == [x.span for x in b.actions]
    assert [s.span for x in a.actions for s in x.settings] == [
        s.span for x in b.actions for s in x.settings
    ]
    assert [c.sensor for c in a.conditions] == [c.sensor for c in b.conditions]
    assert type(b.strength) is float


def test_parsed_rule_round_trips_with_its_positions() -> None:
    [rule] = parse(SOURCE, file="r.rule", schema=robot_schema()).rules
    assert isinstance(rule.span, Span) and rule.span.file == "r.rule"
    for protocol in range(2, pickle.HIGHEST_PROTOCOL + 1):
        _same(rule, pickle.loads(pickle.dumps(rule, protocol=protocol)))
    _same(rule, copy.deepcopy(rule))
    _same(rule, copy.copy(rule))


def test_restored_values_are_still_frozen_and_hashable() -> None:
    rule = Rule((Condition("b", 1, 2), Condition("a", 0, 5)), (Action((Setting("x", 1),)),), 1)
    back = pickle.loads(pickle.dumps(rule))
    assert [c.sensor for c in back.conditions] == ["a", "b"]  # normalised order kept
    assert hash(back) == hash(rule) and {back: 1}[rule] == 1
    try:
        back.strength = 2.0  # type: ignore[misc]
    except AttributeError:
        pass
    else:  # pragma: no cover - a frozen dataclass must refuse
        raise AssertionError("a restored rule is mutable")


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_any_rule_set_round_trips(data: st.DataObject) -> None:
    schema = data.draw(schemas())
    rs = data.draw(rule_sets(schema))
    back = pickle.loads(pickle.dumps(rs.rules, protocol=pickle.HIGHEST_PROTOCOL))
    assert len(back) == len(rs.rules)
    for a, b in zip(rs.rules, back, strict=True):
        _same(a, b)
