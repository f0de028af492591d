"""The public Hypothesis strategies: valid by construction, and registered for st.from_type."""

from __future__ import annotations

from importlib.metadata import entry_points

from hypothesis import given, settings
from hypothesis import strategies as st

from rulelang.ast import Action, Condition, Rule, RuleSet, Setting
from rulelang.parser import KEYWORDS, parse
from rulelang.printer import format_rule_set
from rulelang.schema import Schema
from rulelang.strategies import (
    _hypothesis_setup_hook,
    names,
    rule_sets,
    rules,
    schemas,
    sensor_states,
)
from rulelang.validate import find_errors
from zeigler.robot_schema import robot_schema


def test_entry_point_is_declared_and_loads() -> None:
    [ep] = [e for e in entry_points(group="hypothesis") if e.value.startswith("rulelang.")]
    assert ep.load() is _hypothesis_setup_hook


@settings(max_examples=50, deadline=None)
@given(st.from_type(Rule), st.from_type(RuleSet), st.from_type(Schema))
def test_from_type_is_registered(rule: Rule, rule_set: RuleSet, schema: Schema) -> None:
    assert isinstance(rule, Rule) and rule.actions
    assert isinstance(rule_set, RuleSet) and isinstance(schema, Schema)


@settings(max_examples=30, deadline=None)
@given(st.from_type(Condition), st.from_type(Setting), st.from_type(Action))
def test_from_type_small_nodes(c: Condition, s: Setting, a: Action) -> None:
    assert c.lo <= c.hi and isinstance(s.value, int) and a.settings


@settings(max_examples=100, deadline=None)
@given(st.data())
def test_generated_rules_are_valid(data: st.DataObject) -> None:
    schema = data.draw(schemas())
    rs = data.draw(rule_sets(schema))
    assert find_errors(rs, schema) == []
    for rule in rs.rules:
        assert len({c.sensor for c in rule.conditions}) == len(rule.conditions)


@settings(max_examples=50, deadline=None)
@given(rules(robot_schema()))
def test_rules_on_the_robot_schema(rule: Rule) -> None:
    schema = robot_schema()
    assert find_errors(RuleSet((rule,)), schema) == []
    assert parse(format_rule_set(RuleSet((rule,))), schema=schema).rules == (rule,)


@settings(max_examples=50, deadline=None)
@given(st.data())
def test_sensor_states_are_on_the_domain(data: st.DataObject) -> None:
    schema = data.draw(schemas())
    state = data.draw(sensor_states(schema))
    assert set(state) == set(schema.sensor_names)
    for v in schema.sensors:
        assert state[v.name] in v.domain


@settings(max_examples=100, deadline=None)
@given(names())
def test_names_are_not_keywords(name: str) -> None:
    assert name.lower() not in KEYWORDS
    rs = parse(f"if (({name} is 1)) then (({name}_x is 1))")
    assert rs.rules[0].conditions[0].sensor == name
