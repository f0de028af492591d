"""The dissertation's rule table (section 4.4.1) as an import/export format."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rulelang.ast import Action, Condition, Rule, RuleSet, Setting
from rulelang.errors import ErrorList, RuleSemanticError, RuleSyntaxError, ZeiglerError
from rulelang.parser import parse
from rulelang.schema import Schema
from rulelang.strategies import rule_sets, rules, schemas, sensor_states
from rulelang.table import (
    DONT_CARE,
    action_cell,
    default_labels,
    from_table,
    read_table,
    sensor_cell,
    table_rows,
    to_table,
)

# Section 4.4.1 as printed: the column line broken after "Δ-", tab-separated rows,
# the bold-face rows marked * and #.
DISSERTATION_TABLE = """\
[speed|sonar_1|sonar_2|sonar_3|sonar_4|sonar_5|sonar_6|sonar_7|o_s_1|o_s_2|o_s_3]/[Δspeed|Δ-
direction]

10	220	100	220	100	120	220	220	220	100	220	+5	0
10*	220	100	140	150	220	180	220	220	220	100	+5	-10
10	130	220	220	180	220	70	220	220	220	20	0	-10
10	220	220	50	80	220	220	220	120	220	220	0	0
20#	220	220	220	220	220	220	220	220	40	220	+5	0
20	220	110	150	220	220	220	180	100	220	220	+5	0
20	220	220	30	220	100	130	220	80	220	220	-5	0
20	40	220	220	220	120	80	60	220	30	220	+5	0
25	10	220	20	20	220	220	220	220	40	220	-5	-10
25	120	220	140	80	20	220	220	100	220	220	+5	+10
25	220	130	220	30	220	120	220	220	70	220	0	0
25	220	100	220	220	110	220	220	220	90	220	0	0
"""


def normalise(table: str) -> list[list[str]]:
    """Rows of cells, the column line joined and its "Δ-" spelling unified."""
    lines = [ln for ln in table.splitlines() if ln.strip()]
    head = lines[0] + lines[1] if lines[0].endswith("-") else lines[0]
    rest = lines[2:] if lines[0].endswith("-") else lines[1:]
    return [[head.replace("Δ-", "Δ")], *[ln.split() for ln in rest]]


def test_dissertation_table_imports_as_12_rules(schema: Schema) -> None:
    table = read_table(DISSERTATION_TABLE, schema, file="4.4.1")
    rs = table.rule_set
    assert len(rs) == 12
    assert table.marks == ("", "*", "", "", "#", "", "", "", "", "", "", "")
    # The row the text explains: speed 10, sonar_2 = 100, sonar_3 = 140, ... turn -10 (clockwise).
    second = rs.rules[1]
    assert second.condition_for("speed") == Condition("speed", 10, 10)
    assert second.condition_for("asonar_3") == Condition("asonar_3", 140, 140)
    assert second.condition_for("o_s_3") == Condition("o_s_3", 100, 100)
    assert second.actions == (
        Action((Setting("change_in_angle", -10), Setting("change_in_speed", 5))),
    )
    assert all(len(r.conditions) == 11 and r.strength == 0.0 for r in rs.rules)
    assert second.span is not None and second.span.line == 5


def test_dissertation_table_exports_back(schema: Schema) -> None:
    table = read_table(DISSERTATION_TABLE, schema)
    out = to_table(table.rule_set, schema, marks=table.marks)
    assert normalise(out) == normalise(DISSERTATION_TABLE)
    # Without the marks, the same table but for the two marks.
    plain = to_table(table.rule_set, schema)
    unmarked = DISSERTATION_TABLE.replace("10*", "10").replace("20#", "20")
    assert normalise(plain) == normalise(unmarked)
    assert read_table(out, schema).rule_set == table.rule_set


def test_table_to_rules_and_back(schema: Schema) -> None:
    rs = from_table(DISSERTATION_TABLE, schema)
    from rulelang.printer import format_rule_set

    assert parse(format_rule_set(rs), schema=schema) == rs
    assert from_table(to_table(rs, schema), schema) == rs


def test_strength_column_only_when_needed(schema: Schema) -> None:
    rs = from_table(DISSERTATION_TABLE, schema)
    rs = rs.with_rules(r.with_strength(i / 7) for i, r in enumerate(rs.rules))
    out = to_table(rs, schema)
    assert out.splitlines()[0].endswith("]/[strength]")
    assert from_table(out, schema) == rs


def test_header_lines_and_comments(schema: Schema) -> None:
    text = "# evolved rules\nspecies avoider\ntask avoid\n" + DISSERTATION_TABLE.replace(
        "10\t130", "# third row\n10\t130"
    )
    t = read_table(text, schema)
    assert t.rule_set.header.species == "avoider" and t.rule_set.header.task == "avoid"
    assert t.comments.preamble == ("evolved rules",) and t.comments.rules == {2: ("third row",)}
    out = to_table(t.rule_set, schema, marks=t.marks, comments=t.comments)
    again = read_table(out, schema)
    assert again == t


def test_canonical_and_label_names_both_accepted(schema: Schema) -> None:
    labels = default_labels(schema)
    assert labels["asonar_3"] == "sonar_3" and labels["change_in_angle"] == "Δdirection"
    a = "[speed|asonar_1]/[change_in_speed|change_in_direction]\n10 220 +5 0\n"
    b = "[speed|sonar_1]/[Δspeed|Δdirection]\n10 220 5 0\n"
    assert from_table(a, schema) == from_table(b, schema)


@pytest.mark.parametrize(
    ("text", "line", "column", "pattern"),
    [
        ("10 220 +5 0\n", 1, 1, "no column line"),
        ("[speed|sonar_9]/[Δspeed]\n", 1, 8, "unknown sensor column 'sonar_9'"),
        ("[speed]/[Δspeed]\n10 5 5\n", 2, 6, "row has 3 cells, expected 2"),
        ("[speed]/[Δspeed]\n10\n", 2, 3, "row has 1 cell, expected 2"),
        ("[speed]/[Δspeed]\n10 x\n", 2, 4, "bad cell 'x'"),
        ("[speed]/[Δspeed]\n12 5\n", 2, 1, "12 is not on the grid for speed"),
        ("[speed]/[Δspeed]\n10 +10\n", 2, 4, "10 is out of range for change_in_speed"),
        ("[speed]/[Δspeed]\n10** 5\n", 2, 1, "bad cell"),
        ("[speed]/[Δspeed]\n 30-10 5\n", 2, 2, "empty interval 30-10 for speed"),
        ("[speed]/[Δspeed]\n10-5-0 5\n", 2, 1, "bad cell '10-5-0'"),
        ("[speed]/[Δspeed]\n0-12 5\n", 2, 3, "12 is not on the grid for speed"),
        ("[speed]/[Δspeed]\n·· 5\n", 2, 1, "bad cell '··'"),
        ("[speed]/[Δspeed]\n10 0-5\n", 2, 4, "bad cell '0-5': expected an integer or ·"),
        ("[speed]/[Δspeed]\n. .\n", 2, 3, "rule has no action"),
        ("[speed|speed]/[Δspeed]\n", 1, 1, "appears twice"),
        ("[speed]\n", 1, 1, "bad column line"),
    ],
    ids=["no-header", "unknown-column", "cells", "too-few", "bad-cell", "grid", "range",
         "two-marks", "empty-interval", "two-dashes", "interval-grid", "two-dots",
         "action-interval", "no-action",
         "twice", "no-actions"],
)  # fmt: skip
def test_table_errors(schema: Schema, text: str, line: int, column: int, pattern: str) -> None:
    with pytest.raises(ZeiglerError) as info:
        read_table(text, schema, file="t.table")
    e = info.value
    errs = e.errors if isinstance(e, ErrorList) else (e,)
    assert any(pattern in x.message for x in errs), [x.message for x in errs]
    first = errs[0]
    assert (first.line, first.column) == (line, column)  # type: ignore[attr-defined]


def test_intervals_and_dont_care_cells_export(schema: Schema) -> None:
    text = (
        "if ((speed is [10])) then ((change_in_speed is [5]) (change_in_angle is [0]))\n"
        "if ((speed is [10 20])) then ((change_in_speed is [5]) (change_in_angle is [0]))\n"
        "if ((speed is [10]) (asonar_1 is 50)) then ((change_in_speed is [5]))\n"
    )
    rs = parse(text, file="r.rule", schema=schema)
    out = to_table(rs, schema)
    assert out.splitlines() == [
        "[speed|sonar_1]/[Δspeed|Δdirection]",
        "10\t·\t+5\t0",
        "10-20\t·\t+5\t0",
        "10\t50\t+5\t·",
    ]
    assert from_table(out, schema) == rs


def test_table_rows_give_the_columns_and_cells(schema: Schema) -> None:
    rs = parse(
        "if ((asonar_4 is [0 80]) (last_turn is [-10])) then ((change_in_angle is [10]))\n"
        "strength 0.5\n",
        schema=schema,
    )
    rows = table_rows(rs, schema)
    assert rows.sensors == ("asonar_4", "last_turn")
    assert rows.actions == ("change_in_speed", "change_in_angle")
    assert rows.headings == ("sonar_4", "last_turn", "Δspeed", "Δdirection")
    assert rows.cells == (("0-80", "-10", DONT_CARE, "+10"),)
    assert rows.strength
    assert sensor_cell(None) == action_cell(None) == "·"
    names = table_rows(rs, schema, labels={}).headings  # no labels: the names head the columns
    assert names == ("asonar_4", "last_turn", "change_in_speed", "change_in_angle")


def test_negative_intervals(schema: Schema) -> None:
    own = "sensor t -20..20 step 5\naction a -1 0 1\n"
    rs = from_table(own + "[t]/[a]\n-10-10 -1\n-10--5 +1\n-20 0\n5-15 +1\n", schema)
    assert [r.conditions for r in rs.rules] == [
        (Condition("t", -10, 10),),
        (Condition("t", -10, -5),),
        (Condition("t", -20, -20),),
        (Condition("t", 5, 15),),
    ]
    assert rs.rules[1].actions == (Action((Setting("a", 1),)),)
    out = to_table(rs, schema)
    assert out.splitlines()[2:] == ["[t]/[a]", "-10-10\t-1", "-10--5\t+1", "-20\t0", "5-15\t+1"]
    assert from_table(out, schema) == rs


def test_dont_care_cells_and_ascii_dot(schema: Schema) -> None:
    a = from_table("[speed|sonar_4]/[Δspeed|Δdirection]\n· 0-80 · +10\n", schema)
    b = from_table("[speed|sonar_4]/[Δspeed|Δdirection]\n.* 0-80 . +10\n", schema)
    assert a == b
    (rule,) = a.rules
    assert rule.conditions == (Condition("asonar_4", 0, 80),)
    assert rule.actions == (Action((Setting("change_in_angle", 10),)),)
    t = read_table("[speed|sonar_4]/[Δspeed|Δdirection]\n.* 0-80 . +10\n", schema)
    assert t.marks == ("*",)
    # speed, which no rule mentions, is no column of the export
    assert to_table(t.rule_set, schema, marks=t.marks).splitlines()[1:] == ["0-80*\t·\t+10"]
    full = "[speed|sonar_4]/[Δspeed|Δdirection]\n5\t·\t+5\t·\n·*\t0-80\t·\t+10\n"
    t = read_table(full, schema)
    assert t.marks == ("", "*") and to_table(t.rule_set, schema, marks=t.marks) == full


def test_rules_that_are_not_rows_are_named(schema: Schema) -> None:
    text = (
        "if ((speed is [10])) then ((change_in_speed is [5]))\n"
        "if ((speed is [10 20])) then ((change_in_speed is [5]))\n"
        "and then ((change_in_angle is 0))\n"
        "if ((speed is [5])) then ((change_in_speed is [5]))\n"
        "and then ((change_in_angle is 0)) and then ((change_in_angle is 10))\n"
    )
    rs = parse(text, file="r.rule")
    with pytest.raises(ErrorList) as info:
        to_table(rs, schema)
    msgs = [(e.line, e.message) for e in info.value.errors]
    assert msgs == [
        (2, "rule 2 cannot be a table row: it is a sequence of 2 actions"),
        (4, "rule 3 cannot be a table row: it is a sequence of 3 actions"),
    ]
    unknown = RuleSet((Rule((Condition("sped", 5, 5),), (Action((Setting("go", 5),)),)),))
    with pytest.raises(RuleSemanticError, match="rule 1 cannot be a table row: unknown sensor"):
        to_table(unknown, schema)


@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_single_action_rules_round_trip(data: st.DataObject) -> None:
    schema = data.draw(schemas())
    head = data.draw(rule_sets(schema, max_rules=0))
    rs = head.with_rules(data.draw(st.lists(rules(schema, max_steps=1), max_size=8)))
    text = to_table(rs, schema)
    back = from_table(text, schema)
    assert back == rs  # conditions, actions, strengths, header and declarations
    assert [r.strength for r in back.rules] == [r.strength for r in rs.rules]
    assert to_table(back, schema) == text


@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_full_state_rules_round_trip(data: st.DataObject, schema: Schema) -> None:
    states = data.draw(st.lists(sensor_states(schema), min_size=1, max_size=6))
    rules = []
    for state in states:
        conds = tuple(Condition(k, v, v) for k, v in state.items())
        act = Action(
            tuple(
                Setting(v.name, data.draw(st.sampled_from(v.domain.values))) for v in schema.actions
            )
        )
        rules.append(Rule(conds, (act,), data.draw(st.sampled_from([0.0, 0.25, 1.0]))))
    rs = RuleSet(tuple(rules))
    marks = data.draw(st.lists(st.sampled_from(["", "*", "#"]), min_size=len(rs), max_size=len(rs)))
    t = read_table(to_table(rs, schema, marks=marks), schema)
    assert t.rule_set == rs and list(t.marks) == marks


def test_bad_preamble_is_a_syntax_error(schema: Schema) -> None:
    with pytest.raises(RuleSyntaxError):
        read_table("species\n[speed]/[Δspeed]\n10 5\n", schema)


def test_declaration_clash_in_table_preamble(schema: Schema) -> None:
    with pytest.raises(RuleSemanticError) as info:
        read_table(
            "sensor change_in_speed 0..5\n[change_in_speed]/[Δdirection]\n", schema, file="t"
        )
    assert info.value.line == 1 and info.value.source_line == "sensor change_in_speed 0..5"
