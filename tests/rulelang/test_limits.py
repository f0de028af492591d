"""Hostile rule text: the language's limits, the error cap, long lines, the fast path.

Every file is generated in memory or in a temporary directory; each check must end
with positioned errors, in time and memory that follow the text's length alone.
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rulelang import parser as parser_module
from rulelang.ast import RuleSet
from rulelang.errors import ErrorList, RuleLimitError, SourceError, excerpt
from rulelang.limits import (
    MAX_ACTION_VALUES,
    MAX_CONDITIONS,
    MAX_DOMAIN_VALUES,
    MAX_ERRORS,
    MAX_HEADER_ITEMS,
    MAX_INT_DIGITS,
    MAX_SETTINGS,
    MAX_STEPS,
)
from rulelang.parser import check, check_text, parse, parse_with_comments
from rulelang.printer import format_rule_set
from rulelang.schema import Schema
from rulelang.source import SourceText
from rulelang.strategies import rule_sets, schemas

ACT = "((change_in_angle is [10]))"


def _limit(text: str, schema: Schema | None = None) -> RuleLimitError:
    with pytest.raises(RuleLimitError) as info:
        parse(text, file="f", schema=schema)
    [err] = check(text, file="f", schema=schema)
    assert isinstance(err, RuleLimitError) and err.message == info.value.message
    return info.value


@pytest.mark.parametrize(
    ("text", "message", "column"),
    [
        (
            "if (" + "(speed is [10])" * (MAX_CONDITIONS + 5) + f") then {ACT}",
            f"more than {MAX_CONDITIONS} conditions",
            5 + 15 * MAX_CONDITIONS,
        ),
        (
            "if () then (" + "(change_in_angle is [10])" * (MAX_SETTINGS + 1) + ")",
            f"more than {MAX_SETTINGS} settings",
            13 + 25 * MAX_SETTINGS,
        ),
        (
            f"if () then {ACT}" + f" and then {ACT}" * MAX_STEPS,
            f"more than {MAX_STEPS} steps",
            None,
        ),
        ("task avoid\n" * (MAX_HEADER_ITEMS + 1), f"more than {MAX_HEADER_ITEMS} header", 1),
        (
            "action a" + " 1" * (MAX_ACTION_VALUES + 1),
            f"more than {MAX_ACTION_VALUES} values",
            10 + 2 * MAX_ACTION_VALUES,
        ),
    ],
    ids=["conditions", "settings", "steps", "header", "action-values"],
)
def test_a_rule_past_a_limit_stops_at_the_first_part_too_many(
    text: str, message: str, column: int | None
) -> None:
    err = _limit(text)
    assert message in err.message and "docs/language.md" in (err.hint or "")
    if column is not None:
        assert err.column == column


@pytest.mark.parametrize(
    "text",
    [
        "if ((speed is [" + "1" * 100_000 + "])) then ((change_in_angle is [10]))",
        "if ((speed is " + "1" * 100_000 + ")) then ((change_in_angle is [10]))",
        "if ((speed is [1 " + "1" * 5000 + "])) then ((change_in_angle is [10]))",
        "if ((speed is [10])) then ((change_in_angle is [10])) strength " + "1" * 5000,
        "sensor s 0.." + "9" * 5000,
        "if ((speed\n is [" + "1" * 100 + "])) then ((change_in_angle is [10]))",
    ],
    ids=["value", "bare", "interval", "strength", "declaration", "long-form"],
)
def test_an_integer_with_too_many_digits_is_an_error_at_it(text: str, schema: Schema) -> None:
    err = _limit(text, schema)
    assert f"at most {MAX_INT_DIGITS}" in err.message
    assert text.split("\n")[err.line - 1][err.column - 1].isdigit()
    assert len(err.format()) < 600


def test_digits_in_names_and_numbers_within_the_limit_are_fine() -> None:
    text = f"if ((asonar_{'1' * 30} is [{'9' * MAX_INT_DIGITS}])) then ((x is [1]))"
    assert len(parse(text).rules) == 1


def test_a_declared_domain_too_large_is_an_error_without_listing_it(schema: Schema) -> None:
    text = f"sensor s 0..{10**15}\nif ((s is [1])) then ((change_in_angle is [0]))"
    [err] = check(text, file="f", schema=schema)
    assert f"at most {MAX_DOMAIN_VALUES}" in err.message and err.line == 1
    ok = f"sensor s 0..{MAX_DOMAIN_VALUES - 1}\nif ((s is [3])) then ((change_in_angle is [0]))"
    assert check(ok, schema=schema) == []


def test_an_off_grid_value_of_a_huge_declared_domain_is_reported_quickly(
    schema: Schema,
) -> None:
    text = f"sensor s 0..{10**17} step {10**12}\nif ((s is [7])) then ((change_in_angle is [0]))"
    [err] = check(text, schema=schema)
    assert "not on the grid" in err.message and err.hint == "nearest allowed value: 0"


def test_irregular_action_values_far_apart_make_a_domain_without_a_range() -> None:
    schema = Schema((), ()).for_rule_set(parse(f"action a 0 1 {10**17}"))
    assert schema.actions[0].domain.extra == (1, 10**17)


def test_at_most_max_errors_are_held_and_all_are_counted(schema: Schema) -> None:
    n = 3 * MAX_ERRORS
    text = "if ((sped is [10])) then ((change_in_angle is [11]))\n" * n
    found = check_text(text, file="f", schema=schema)
    assert found.total == 2 * n and len(found.errors) == MAX_ERRORS
    assert [e.line for e in found.errors] == sorted(e.line for e in found.errors)
    assert found.errors[0].line == 1 and found.errors[-1].line == MAX_ERRORS // 2
    with pytest.raises(ErrorList) as info:
        parse(text, file="f", schema=schema)
    assert info.value.total == 2 * n and len(info.value.errors) == MAX_ERRORS
    assert info.value.format().endswith(f"f: {2 * n - MAX_ERRORS} more errors not shown")


def test_errors_of_one_huge_rule_are_capped_and_the_first_kept(schema: Schema) -> None:
    text = "if (" + "(sped is [11])" * (MAX_CONDITIONS - 1) + f") then {ACT}"
    found = check_text(text, file="f", schema=schema)
    assert found.total == 2 * (MAX_CONDITIONS - 1) - 1  # unknown each, twice from the second
    assert len(found.errors) == MAX_ERRORS
    assert found.errors[0].column == 6 and found.errors[0].hint == "did you mean speed?"
    assert [e.column for e in found.errors] == sorted(e.column for e in found.errors)


def test_a_long_line_is_shown_cut_around_the_column() -> None:
    text = "if ((speed is [10])) then ((change_in_angle is [10])) " + "x" * 5_000_000
    [err] = check(text, file="f")
    shown = err.format().splitlines()
    assert len(err.format()) < 500 and "'xxxxxxxx" in shown[0] and shown[0].endswith("…'")
    assert shown[1].startswith("    …") and shown[1].endswith("…")
    caret = shown[2].index("^")
    assert shown[1][caret:].startswith("xxx") and shown[1][caret - 2 : caret] == ") "


@pytest.mark.parametrize("column", [1, 40, 50, 51, 99, 150, 1000, 1001])
def test_excerpt_keeps_the_caret_under_its_character(column: int) -> None:
    line = "".join(chr(ord("a") + k % 26) for k in range(1000))
    shown, caret = excerpt(line, 0, len(line), column)
    assert len(shown) <= 102
    if column <= len(line):
        assert shown[caret - 1] == line[column - 1]
    else:
        assert caret == len(shown) + 1 - shown.endswith("…")


def test_a_long_name_is_cut_in_the_message_and_gets_no_suggestion(schema: Schema) -> None:
    name = "s" * 1_000_000
    [err] = check(f"if (({name} is [1])) then {ACT}", schema=schema)
    assert err.message == f"unknown sensor {'s' * 39}…" and err.hint is None


def test_source_text_lines_are_the_split_lines() -> None:
    text = "a\r\nbb\n\nccc\r\n"
    lines = SourceText(text)
    assert list(lines) == [x.rstrip("\r") for x in text.split("\n")]
    assert [lines.line_of(i) for i in range(len(text))] == [1, 1, 1, 2, 2, 2, 3, 4, 4, 4, 4, 4]
    assert lines.excerpt(2, 1) == ("bb", 1) and lines.excerpt(9, 1) is None


# ------------------------------------------------------------------ pieces and the fast path

SEVERAL = """species avoider
# a comment above
if ((speed is [30]) (o_sr_3 is [100]))
then ((change_in_speed is [-10]))
strength 0..37

if ((asonar_4 is [0 100]) then ((change_in_angle is [10]))
if ((asonar_1 is [0 35])) then ((change_in_angle is [-10])) # after
if ((asonar_2 is [0 30]))
if ((speed is [10])) then ((change_in_angle is [-10])) if ((speed is [5])) then ((x is [1]))
if (
    (asonar_1 is # inside
     [0 30]))
then ((change_in_angle is [-10])) strength 0.5
"""


def _key(e: SourceError) -> tuple[int, int, str, str | None]:
    return e.line, e.column, e.message, e.hint


def test_check_reports_the_same_whatever_the_piece_size(
    schema: Schema, monkeypatch: pytest.MonkeyPatch
) -> None:
    text = SEVERAL * 40
    want = check_text(text, file="f", schema=schema)
    assert want.total > 40
    for piece in (1, 50, 300, 5000):
        monkeypatch.setattr(parser_module, "_PIECE", piece)
        got = check_text(text, file="f", schema=schema)
        assert [_key(e) for e in got.errors] == [_key(e) for e in want.errors]
        assert (got.total, got.rules) == (want.total, want.rules)


def test_a_rule_cut_short_is_told_at_the_next_rule(schema: Schema) -> None:
    text = "if ((speed is [10]))\nIf ((speed is [5])) then ((change_in_angle is [10]))\n"
    [err] = check(text, schema=schema)
    assert (err.line, err.column, err.message) == (
        2,
        1,
        "unexpected keyword 'if': the rule above is incomplete",
    )
    with pytest.raises(SourceError) as info:  # one parse of the whole text says this
        parse(text, schema=schema)
    assert (info.value.line, info.value.column, info.value.message) == (
        2,
        1,
        "unexpected keyword 'If'",
    )
    assert "'then'" in info.value.expected


def _no_fast_path(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(parser_module, "fast_rule", lambda *a: None)


def _spans(rs: RuleSet) -> list[object]:
    out: list[object] = []
    for r in rs.rules:
        out.append(r.span)
        out.extend(c.span for c in r.conditions)
        for a in r.actions:
            out.append(a.span)
            out.extend(s.span for s in a.settings)
    return out


LAYOUTS = {
    "canonical": lambda t: t,
    "one-line": lambda t: t.replace("\nthen", " then").replace("\nstrength", " strength"),
    "spread": lambda t: t.replace(") (", ")\n   (").replace("((", "( ("),
    "long-form": lambda t: t.replace(" is [", " is\n [").replace("] ", "  ] "),
    "comments": lambda t: t.replace("((", "( # a note\n (").replace(") then", ") # x\nthen"),
}


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    rs=schemas().flatmap(lambda s: rule_sets(s)),
    layout=st.sampled_from(sorted(LAYOUTS)),
)
def test_the_fast_path_reads_what_the_parser_reads(rs: RuleSet, layout: str) -> None:
    text = LAYOUTS[layout](format_rule_set(rs))
    with pytest.MonkeyPatch.context() as mp:
        fast = parse_with_comments(text, file="f")
        fast_check = check_text(text, file="f")
        _no_fast_path(mp)
        slow = parse_with_comments(text, file="f")
        slow_check = check_text(text, file="f")
    assert fast == slow and _spans(fast[0]) == _spans(slow[0])
    assert [_key(e) for e in fast_check.errors] == [_key(e) for e in slow_check.errors]


def test_the_fast_path_gives_the_parsers_errors_and_positions(
    schema: Schema, monkeypatch: pytest.MonkeyPatch
) -> None:
    text = (
        "task avoid\n"
        + (
            "if ((sped is [10]) (asonar_1 is [30 10]) (asonar_1 is [35]))\n"
            "then ((change_in_angle is [11]) (change_in_angle is [5 10]))\n"
            "and then ((chnage_in_speed is [5])) strength 1e400\n"
            "if () then ()\n"
            "if ((sped\n is [10]) (asonar_1 # c\n is [ 30 10 ])) then ((change_in_angle is\n 11))\n"
        )
        * 3
    )
    fast = check_text(text, file="f", schema=schema)
    _no_fast_path(monkeypatch)
    slow = check_text(text, file="f", schema=schema)
    assert fast.total == slow.total == 42
    assert [(_key(e), e.source_line, e.caret) for e in fast.errors] == [
        (_key(e), e.source_line, e.caret) for e in slow.errors
    ]


def test_text_the_fast_path_does_not_take_goes_to_the_parser() -> None:
    from rulelang.fastpath import fast_rule

    for text in [
        "if ((speed is [10])) then ((x is [1]))\n# c\n",
        "if ((speed is [10])) then ((x is [1])) # c\nstrength 0.5",
        "if ((speed # c\n is\n [ 10 # d\n 20 ]) ) then ((x is 1))",
        "if () then ()",
    ]:
        assert fast_rule(text, "f", 1) is not None, text
    for text in [
        "if ((speed is [10])) then ((x is [1])) strength 0..5",
        "if ((speed is [10])) then ((x is [1])) if ((y is 1)) then ((x is [1]))",
        "if ( (speed is [10]) then ((x is [1]))",
        "if ((speed is [" + "1" * 30 + "])) then ((x is [1]))",
        "if ((speed is [1.5])) then ((x is [1]))",
        "if ((speed is 5e)) then ((x is [1]))",
        "if ((task is 5)) then ((x is [1]))",
        "if ((speed is [10])) then ((x is [1])) strength 5x",
        "if ((a is 1)) then ((x is [1]))" + " # # # # # # # # # # # # # #" * 20 + "\nx",
    ]:
        assert fast_rule(text, "f", 1) is None, text
