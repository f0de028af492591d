"""Fuzzing: no text, however broken, makes the parser raise anything but the project's errors."""

from __future__ import annotations

import contextlib

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from rulelang.errors import ZeiglerError
from rulelang.parser import check, parse, parse_with_comments
from rulelang.printer import format_rule_set
from rulelang.schema import Schema
from rulelang.strategies import token_soup
from rulelang.table import read_table
from zeigler.robot_schema import robot_schema

SCHEMA = robot_schema()


def must_not_crash(text: str, schema: Schema) -> None:
    try:
        rs = parse(text, schema=schema)
    except ZeiglerError as e:
        assert e.format()
        errors = check(text, schema=schema)
        assert errors, "parse failed but check found nothing"
        for err in errors:
            assert err.line >= 0 and err.format()
    else:
        assert check(text, schema=schema) == []
        # What parses also prints and parses back to itself.
        assert parse(format_rule_set(rs), schema=schema) == rs


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=200))
@example("\x00")
@example("if ((a is [1]) then")
@example("strength 0..37")
@example("if (" * 500)
@example("#" + "\n" * 3)
@example("if ((speed is 99999999999999999999999)) then ((change_in_speed is [5]))")
@example("if ((speed is 5)) then ((change_in_speed is [5])) strength 1e999")
@example("\ufeff\r\n\r")
def test_arbitrary_text(text: str) -> None:
    must_not_crash(text, SCHEMA)


@settings(max_examples=300, deadline=None)
@given(token_soup())
def test_token_soup(text: str) -> None:
    must_not_crash(text, SCHEMA)


@settings(max_examples=150, deadline=None)
@given(token_soup())
def test_token_soup_comments_and_tables(text: str) -> None:
    for fn in (
        lambda: parse_with_comments(text),
        lambda: read_table(text, SCHEMA),
        lambda: read_table("[speed|sonar_1]/[Δspeed]\n" + text, SCHEMA),
    ):
        with contextlib.suppress(ZeiglerError):
            fn()


@pytest.mark.parametrize("depth", [1, 50, 2000])
def test_deep_nesting(depth: int) -> None:
    with pytest.raises(ZeiglerError):
        parse("if " + "(" * depth + "a is 1" + ")" * depth)
