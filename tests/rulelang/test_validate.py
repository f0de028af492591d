"""Validation: structure and schema checks, every error with its position (design.md §1, D1, D2)."""

from __future__ import annotations

import pytest

from rulelang.ast import Action, ActionDecl, Condition, Rule, RuleSet, SensorDecl, Setting
from rulelang.errors import ErrorList, RuleSemanticError
from rulelang.parser import check, parse
from rulelang.schema import Domain, Schema
from rulelang.validate import describe_domain, find_errors, validate


def errors_of(text: str, schema: Schema | None) -> list[tuple[int, int, str]]:
    return [(e.line, e.column, e.message) for e in check(text, file="t", schema=schema)]


@pytest.mark.parametrize(
    ("text", "where", "message"),
    [
        ("if ((speed is [33])) then ((change_in_speed is [5]))", (1, 16),
         "33 is not on the grid for speed (allowed: 0, 5, 10, 15, 20, 25, 30, 35, 40)"),
        ("if ((speed is [45])) then ((change_in_speed is [5]))", (1, 16),
         "45 is out of range for speed (allowed: 0, 5, 10, 15, 20, 25, 30, 35, 40)"),
        ("if ((asonar_1 is [100 230])) then ((change_in_speed is [5]))", (1, 23),
         "230 is out of range for asonar_1 (allowed: 0..200 step 10 or 220)"),
        ("if ((asonar_1 is [100 210])) then ((change_in_speed is [5]))", (1, 23),
         "210 is not on the grid for asonar_1 (allowed: 0..200 step 10 or 220)"),
        ("if ((speed is [10])) then ((change_in_speed is [-10]))", (1, 49),
         "-10 is out of range for change_in_speed (allowed: -5, 0, 5)"),
        ("if ((speed is [10])) then ((change_in_angle is [5]))", (1, 49),
         "5 is not on the grid for change_in_angle (allowed: -10, 0, 10)"),
        ("if ((o_sr_3 is [10])) then ((change_in_angle is [0]))", (1, 6),
         "unknown sensor o_sr_3"),
        ("if ((speed is [10])) then ((change_in_speeed is [0]))", (1, 29),
         "unknown action variable change_in_speeed"),
        ("if ((speed is [20 10])) then ((change_in_angle is [0]))", (1, 16),
         "empty interval [20 10] for speed: the low end exceeds the high end"),
        ("if ((speed is [10]) (speed is [20])) then ((change_in_angle is [0]))", (1, 22),
         "sensor speed appears twice in this rule"),
        ("if ((speed is [10])) then ((change_in_angle is [0]) (change_in_angle is [10]))", (1, 54),
         "variable change_in_angle is set twice in one action"),
        ("if ((speed is [10])) then ((change_in_angle is [0]) (change_in_direction is [10]))",
         (1, 54), "variable change_in_angle is set twice in one action"),
        ("if ((speed is [10])) then ()", (1, 27),
         "rule has no action: its action sets no variable"),
        ("if ((speed is [10])) then ((change_in_angle is [0 10]))", (1, 51),
         "an action sets one value, not an interval"),
        ("if ((speed is [10])) then ((change_in_angle is [0])) strength 1e999", (1, 63),
         "strength must be a finite number, not inf"),
    ],
    ids=["off-grid", "out-of-range", "interval-hi", "between-grid-and-extra", "d1-change-in-speed",
         "angle-grid",
         "typo-sensor", "typo-action", "empty-interval", "sensor-twice", "variable-twice",
         "alias-twice", "no-action", "action-interval", "infinite-strength"],
)  # fmt: skip
def test_one_error(schema: Schema, text: str, where: tuple[int, int], message: str) -> None:
    assert errors_of(text, schema) == [(*where, message)]


def test_hints(schema: Schema) -> None:
    [e] = check("if ((o_sr_3 is [10])) then ((change_in_angle is [0]))", schema=schema)
    assert e.hint == "did you mean o_s_3?"
    [e] = check("if ((speed is [33])) then ((change_in_angle is [0]))", schema=schema)
    assert e.hint == "nearest allowed value: 35"
    [e] = check("if ((speed is [12])) then ((change_in_angle is [0]))", schema=schema)
    assert e.hint == "nearest allowed value: 10"
    [e] = check("if ((speed is [10])) then ((chnage_in_angle is [0]))", schema=schema)
    assert e.hint == "did you mean change_in_angle?"


def test_structural_errors_need_no_schema() -> None:
    text = (
        "species a\nspecies b\n"
        "if ((s is [2 1]) (s is 3)) then ((x is 1) (x is 2))\n"
        "if ((s is 1)) then ((x is [1 2]))\n"
        "if ((s is 1)) then ()\n"
    )
    got = errors_of(text, None)
    assert [m for *_, m in got] == [
        "species is given twice",
        "empty interval [2 1] for s: the low end exceeds the high end",
        "sensor s appears twice in this rule",
        "variable x is set twice in one action",
        "an action sets one value, not an interval",
        "rule has no action: its action sets no variable",
    ]
    assert [(ln, col) for ln, col, _ in got] == [
        (2, 1),
        (3, 12),
        (3, 19),
        (3, 44),
        (4, 30),
        (5, 20),
    ]
    with pytest.raises(ErrorList):
        parse(text)


def test_aliases_resolve_to_canonical_names(schema: Schema) -> None:
    rs = parse("if ((speed is [10])) then ((change_in_direction is [10]))", schema=schema)
    assert rs.rules[0].actions[0].settings == (Setting("change_in_angle", 10),)
    # Without a schema the name stays as written.
    rs = parse("if ((speed is [10])) then ((change_in_direction is [10]))")
    assert rs.rules[0].actions[0].settings[0].variable == "change_in_direction"


def test_every_error_is_reported(schema: Schema) -> None:
    text = (
        "if ((speed is [33])\n"
        "    (o_sr_3 is [10])\n"
        "    (asonar_1 is [5]))\n"
        "then ((change_in_speed is [-10]) (change_in_angle is [3]))\n"
    )
    got = errors_of(text, schema)
    assert [(ln, col) for ln, col, _ in got] == [(1, 16), (2, 6), (3, 19), (4, 28), (4, 55)]


def test_file_declarations_replace_the_robot_schema(schema: Schema) -> None:
    text = (
        "sensor dist 0..100 step 10 nothing 255\naction turn -1 0 1\n"
        "if ((dist is [255])) then ((turn is [1]))\n"
        "if ((dist is [15])) then ((turn is [2]))\n"
        "if ((speed is [5])) then ((turn is [0]))\n"
    )
    got = errors_of(text, schema)
    assert [m for *_, m in got] == [
        "15 is not on the grid for dist (allowed: 0, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100, 255)",
        "2 is out of range for turn (allowed: -1, 0, 1)",
        "unknown sensor speed",
    ]


def test_bad_declarations(schema: Schema) -> None:
    text = "sensor a 10..0\nsensor b 0..10 step 0\nsensor a 0..1\naction a 1\n"
    got = [m for *_, m in errors_of(text, schema)]
    assert got == [
        "sensor a: empty range 10..0 (low end above high end)",
        "sensor b: step must be positive, not 0",
        "a is declared twice",
        "a is declared twice",
    ]


def test_validate_programmatic_rule_sets(schema: Schema) -> None:
    good = RuleSet(
        (Rule((Condition("speed", 0, 10),), (Action((Setting("change_in_speed", 5),)),)),)
    )
    assert validate(good, schema) == good
    bad = RuleSet((Rule((Condition("sped", 0, 10),), (Action(()),)),))
    errors = find_errors(bad, schema)
    assert [e.message for e in errors] == [
        "rule 1: unknown sensor sped",
        "rule 1: rule has no action: its action sets no variable",
    ]
    with pytest.raises(ErrorList):
        validate(bad, schema)
    no_actions = RuleSet((Rule((), ()),))
    with pytest.raises(RuleSemanticError, match="rule 1: rule has no action"):
        validate(no_actions)


def test_declared_schema_round_trip(schema: Schema) -> None:
    sensors, actions = schema.declarations()
    rs = RuleSet((), sensors=sensors, actions=actions)
    assert validate(rs, schema) == rs
    assert isinstance(sensors[0], SensorDecl) and isinstance(actions[0], ActionDecl)


def test_describe_domain() -> None:
    assert describe_domain(Domain(-5, 5, 5)) == "-5, 0, 5"
    assert describe_domain(Domain(0, 200, 10, (220,))) == "0..200 step 10 or 220"


def test_declared_name_clashing_with_the_kept_half_of_the_schema(schema: Schema) -> None:
    text = "sensor change_in_speed 0..5\nif ((change_in_speed is 1)) then ((change_in_angle is 0))"
    [e] = check(text, file="f", schema=schema)
    assert (e.line, e.column) == (1, 8)
    assert e.message == (
        "change_in_speed is already an action of the schema, which this file does not redeclare"
    )
    assert e.hint is not None
    # Declaring both halves is fine.
    both = "sensor change_in_speed 0..5\naction go 1\nif ((change_in_speed is 1)) then ((go is 1))"
    assert check(both, schema=schema) == []
