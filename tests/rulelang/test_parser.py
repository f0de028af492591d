"""Parser: syntax, AST, positions, error messages (design.md §1), the dissertation's samples."""

from __future__ import annotations

import pytest

from rulelang.ast import Action, Condition, Header, Rule, RuleSet, SensorDecl, Setting
from rulelang.errors import ErrorList, RuleSemanticError, RuleSyntaxError, SourceError, ZeiglerError
from rulelang.parser import (
    KEYWORDS,
    READABLE,
    _lark,
    _unmapped_rules,
    bare_lark,
    check,
    parse,
    parse_file,
    parse_with_comments,
)
from rulelang.schema import Schema
from rulelang.transform import ToAst

# Section 4.2.1, avoidance sample, with the "....." line removed.
AVOID_SAMPLE = """\
if ( (speed is [30])
      (asonar_1 is [100])
      (asonar_2 is [150])
      (asonar_3 is [220])
      (asonar_NO_OF_SENSORS is [100]))
then ((change_in_angle is [10]) (change_in_speed is [-10]))
strength 0.75
"""

# Section 4.2.1, tracking sample: "....." lines and the stray code fences removed.
TRACK_SAMPLE = """\
If((speed is [40])
    (o_s_1 is [30])
    (o_s_2 is [50])
    (o_s_3 is [220])
    (o_s_NO_OF_OBJECT_SENSORS is [110]))
then ((change_in_speed is [5])

(change_in_direction is [10]))

strength 0.50
"""

# Section 4.2.3, merged sample, "....." lines removed.
MERGED_SAMPLE = """\
if ( (speed is [ 40])
      (asonar_1 is [100])
      (asonar_2 is [150])
      (asonar_3 is 220)
      (asonar_NO_OF_SENSORS is [100])
      (o_s_1 is [10])
      (o_s_2 is [20])
      (o_s_3 is [5])
      (o_sr_NO_OF_OBJECT_SENSORS is [220]))
then ((change_in_speed is [10])
      (change_in_direction is [5]))
strength 0..37
"""


def one_rule(text: str, schema: Schema | None = None) -> Rule:
    rs = parse(text, schema=schema)
    assert len(rs) == 1
    return rs.rules[0]


# ----------------------------------------------------------------- the dissertation's samples


def test_avoidance_sample_parses_syntactically() -> None:
    rule = one_rule(AVOID_SAMPLE)
    assert rule.condition_for("speed") == Condition("speed", 30, 30)
    assert rule.condition_for("asonar_NO_OF_SENSORS") == Condition("asonar_NO_OF_SENSORS", 100, 100)
    assert rule.actions == (
        Action((Setting("change_in_angle", 10), Setting("change_in_speed", -10))),
    )
    assert rule.strength == 0.75


def test_avoidance_sample_fails_validation_at_change_in_speed(schema: Schema) -> None:
    errors = check(AVOID_SAMPLE, file="avoid.txt", schema=schema)
    by_message = {e.message: e for e in errors}
    assert len(errors) == 2, [str(e) for e in errors]
    d1 = next(e for e in errors if "change_in_speed" in e.message)
    # line 6: "then ((change_in_angle is [10]) (change_in_speed is [-10]))": the -10.
    assert (d1.line, d1.column) == (6, 54)
    assert "-10" in d1.message and "-5, 0, 5" in d1.message  # design.md D1: the domain is shown
    assert d1.source_line is not None and d1.source_line[d1.column - 1 :].startswith("-10")
    unknown = next(e for e in errors if "unknown sensor" in e.message)
    assert (unknown.line, unknown.column) == (5, 8)
    assert set(by_message) == {d1.message, unknown.message}
    # With the macro spelled out, the off-domain value is the only error.
    fixed = AVOID_SAMPLE.replace("asonar_NO_OF_SENSORS", "asonar_7")
    [only] = check(fixed, schema=schema)
    assert (only.line, only.column) == (6, 54)
    with pytest.raises(RuleSemanticError, match=r"-10 is out of range for change_in_speed"):
        parse(fixed, schema=schema)


def test_tracking_sample_capital_if_and_alias(schema: Schema) -> None:
    rule = one_rule(TRACK_SAMPLE)
    assert rule.strength == 0.5
    assert rule.actions[0].as_dict() == {"change_in_direction": 10, "change_in_speed": 5}
    # The macro name is unknown to the robot schema ...
    [err] = check(TRACK_SAMPLE, schema=schema)
    assert "unknown sensor o_s_NO_OF_OBJECT_SENSORS" in err.message and err.line == 5
    # ... and spelled out (NO_OF_OBJECT_SENSORS = 3) it repeats o_s_3: the text's own slip.
    [dup] = check(TRACK_SAMPLE.replace("o_s_NO_OF_OBJECT_SENSORS", "o_s_3"), schema=schema)
    assert "o_s_3 appears twice" in dup.message and (dup.line, dup.column) == (5, 6)
    # Without that line the rule is valid, and the alias resolves (docs/design.md D2).
    lines = TRACK_SAMPLE.splitlines()
    text = "\n".join(lines[:4]) + ")\n" + "\n".join(lines[5:])
    rule = one_rule(text, schema)
    assert rule.actions[0].as_dict() == {"change_in_angle": 10, "change_in_speed": 5}


def test_merged_sample_rejected_at_strength_range(schema: Schema) -> None:
    with pytest.raises(RuleSyntaxError) as info:
        parse(MERGED_SAMPLE, file="merged.txt", schema=schema)
    e = info.value
    assert (e.file, e.line, e.column) == ("merged.txt", 12, 11)
    assert e.source_line == "strength 0..37"
    assert "strength must be a single number" in e.message and "0..37" in e.message
    assert e.hint == "did you mean strength 0.37?"
    text = e.format()
    assert text.splitlines()[0] == (
        "merged.txt:12:11: strength must be a single number, not the range 0..37"
    )
    assert text.splitlines()[2] == "    " + " " * 10 + "^"


def test_merged_sample_other_errors_once_strength_fixed(schema: Schema) -> None:
    errors = check(MERGED_SAMPLE.replace("0..37", "0.37"), schema=schema)
    messages = [e.message for e in errors]
    assert any("unknown sensor o_sr_NO_OF_OBJECT_SENSORS" in m for m in messages)
    assert any("5 is not on the grid for o_s_3" in m for m in messages)
    assert any("10 is out of range for change_in_speed" in m for m in messages)
    assert any("5 is not on the grid for change_in_angle" in m for m in messages)
    assert [(e.line, e.column) for e in errors] == sorted((e.line, e.column) for e in errors)


# ----------------------------------------------------------------------- syntax and AST


def test_value_forms_and_negative_numbers() -> None:
    rule = one_rule(
        "if ((a is [1 2]) (b is [3]) (c is 4) (d is [-10 -5]) (e is [ 7 ]) (f is [+5]))"
        " then ((x is [-10]))"
    )
    got = {c.sensor: (c.lo, c.hi) for c in rule.conditions}
    assert got == {"a": (1, 2), "b": (3, 3), "c": (4, 4), "d": (-10, -5), "e": (7, 7), "f": (5, 5)}
    assert rule.actions[0].settings == (Setting("x", -10),)
    assert rule.strength == 0.0


def test_long_form_split_over_lines_and_comments() -> None:
    text = "if ((\n  a   # sensor a\n is\n [ 1\n 2 ]\n)) then ((\nx is\n 3))\n"
    assert one_rule(text) == one_rule("if ((a is [1 2])) then ((x is [3]))")


def test_sequence_of_actions() -> None:
    rule = one_rule(
        "if ((speed is [5])) then ((change_in_speed is [5])) "
        "and then ((change_in_angle is [-10])) strength 1"
    )
    assert [a.as_dict() for a in rule.actions] == [{"change_in_speed": 5}, {"change_in_angle": -10}]
    assert rule.strength == 1.0


def test_canonical_order_does_not_depend_on_writing_order() -> None:
    a = one_rule("if ((asonar_10 is 1) (asonar_2 is 2) (speed is 3)) then ((y is 1) (x is 2))")
    b = one_rule("if ((speed is 3) (asonar_2 is 2) (asonar_10 is 1)) then ((x is 2) (y is 1))")
    assert a == b
    assert [c.sensor for c in a.conditions] == ["asonar_2", "asonar_10", "speed"]


def test_header_and_declarations() -> None:
    rs = parse(
        "species avoider\ntask avoid\nsensor d 0..200 step 10 nothing 220\n"
        "sensor e -5..5\naction turn -10, 0, 10\naction go 1 2\n"
        "if ((d is [220])) then ((turn is [0]))\n"
    )
    assert rs.header == Header("avoider", "avoid")
    assert rs.sensors == (SensorDecl("d", 0, 200, 10, 220), SensorDecl("e", -5, 5, 1, None))
    assert [(a.name, a.values) for a in rs.actions] == [("turn", (-10, 0, 10)), ("go", (1, 2))]
    assert len(rs) == 1


@pytest.mark.parametrize(
    "text",
    [
        "",
        "   \n\t\n",
        "# only a comment\n",
        "species x\n",
    ],
    ids=["empty", "blank", "comment", "header-only"],
)
def test_empty_files_parse_to_no_rules(text: str) -> None:
    assert len(parse(text)) == 0


def test_crlf_tabs_blank_lines_trailing_comments() -> None:
    unix = (
        "species s\n\nif ((a is [1])\n    (b is [2 3]))  # why\nthen ((x is [1]))\nstrength 0.5\n"
    )
    dos = unix.replace("\n", "\r\n").replace("    ", "\t")
    assert parse(dos) == parse(unix)
    with pytest.raises(RuleSyntaxError) as info:
        parse(dos.replace("[2 3]", "[2 3"))
    assert info.value.line == 4 and info.value.source_line is not None
    assert "\r" not in info.value.source_line


@pytest.mark.parametrize("kw", ["If", "IF", "iF"])
def test_keywords_are_case_insensitive(kw: str) -> None:
    text = f"{kw} ((a IS [1])) THEN ((x Is [2])) And Then ((x is [3])) STRENGTH 0.5"
    rule = one_rule(text)
    assert rule == one_rule("if ((a is [1])) then ((x is [2])) and then ((x is [3])) strength 0.5")


def test_names_are_case_sensitive() -> None:
    rule = one_rule("if ((Speed is 1) (speed is 2)) then ((x is 1))")
    assert [c.sensor for c in rule.conditions] == ["Speed", "speed"]


def test_ifx_is_a_name_and_if_x_a_keyword() -> None:
    rule = one_rule("if ((ifx is 1) (thenx is 2) (is_on is 3)) then ((strengthy is 1))")
    assert {c.sensor for c in rule.conditions} == {"ifx", "thenx", "is_on"}
    assert rule.actions[0].settings[0].variable == "strengthy"
    # "if x" is the keyword if followed by a name: not a rule start.
    with pytest.raises(RuleSyntaxError) as info:
        parse("if x")
    assert info.value.message == "unexpected name 'x'" and info.value.column == 4
    assert info.value.expected == ("'('",)
    # A keyword is never a name, in either lexer path.
    for text in ("if ((if is 1)) then ((x is 1))", "if ((if is\n1)) then ((x is 1))"):
        with pytest.raises(RuleSyntaxError) as info:
            parse(text)
        assert info.value.message == "unexpected keyword 'if'" and info.value.column == 6
        assert "a name" in info.value.expected


def test_spans_and_positions() -> None:
    rs = parse(
        "species s\n\nif ((a is [1])\n    (b is 2))\nthen ((x is [1]))\nstrength 0.5\n",
        file="f.rule",
    )
    r = rs.rules[0]
    assert r.span is not None and (r.span.file, r.span.line, r.span.column) == ("f.rule", 3, 1)
    assert (r.span.end_line, r.span.end_column) == (6, 13)
    b = r.condition_for("b")
    assert b is not None and b.span is not None and (b.span.line, b.span.column) == (4, 5)
    assert rs.header.span is not None and rs.header.span.line == 1


# -------------------------------------------------------------------------- syntax errors


@pytest.mark.parametrize(
    ("text", "line", "column", "message", "expected"),
    [
        ("if ((a is [1])) then", 1, 21, "unexpected end of file", ["'('"]),
        ("if ((a is [1]) then ((x is 1))", 1, 16, "unexpected keyword 'then'", ["'('", "')'"]),
        ("if ((a is [1.5])) then ((x is 1))", 1, 12, "unexpected number 1.5", ["an integer"]),
        ("if ((a = 1)) then ((x is 1))", 1, 8, "unexpected character '='", []),
        ("if ((a is [1 2 3])) then ((x is 1))", 1, 16, "unexpected number 3", ["']'"]),
        ("then ((x is 1))", 1, 1, "unexpected keyword 'then'", ["'if'"]),
        ("if ((a is [1])) then ((x is 1)) species s", 1, 33, "unexpected keyword 'species'", None),
        ("if ((a is [1])) then ((x is 1)) strength", 1, 41, "unexpected end of file", ["a number"]),
    ],
    ids=["eof", "missing-paren", "float-value", "equals", "three-values", "no-if", "late-header",
         "strength-eof"],
)  # fmt: skip
def test_syntax_errors(
    text: str, line: int, column: int, message: str, expected: list[str] | None
) -> None:
    with pytest.raises(RuleSyntaxError) as info:
        parse(text, file="t.rule")
    e = info.value
    assert (e.line, e.column, e.message) == (line, column, message)
    if expected is not None:
        for x in expected:
            assert x in e.expected
    assert isinstance(e, ZeiglerError) and e.file == "t.rule"


def test_expected_tokens_are_readable() -> None:
    """No Lark terminal names (LSQB, __ANON_0, …) ever reach the user."""
    terminals = {t.name for t in bare_lark().terminals}
    assert terminals <= set(READABLE), terminals - set(READABLE)
    for text in [
        "if ((a is",
        "if ((a is [",
        "if (",
        "sensor x 1",
        "action",
        "if ((a is [1])) then ((",
    ]:
        with pytest.raises(RuleSyntaxError) as info:
            parse(text)
        for x in info.value.expected:
            assert x.startswith(("'", "a ", "an ", "end of")), x
    assert {kw.upper() for kw in KEYWORDS} <= set(READABLE)


def test_every_grammar_rule_has_an_ast_mapping() -> None:
    assert _unmapped_rules(_lark(), ToAst()) == []
    # The check does see a transformer that lacks mappings.
    assert {"condition", "rule", "value"} <= set(_unmapped_rules(_lark(), object()))


def test_unmapped_rule_fails_loudly() -> None:
    from lark import Tree

    t = ToAst()
    with pytest.raises(NotImplementedError, match="no AST mapping"):
        t.__default__("brand_new_rule", [], None)
    assert isinstance(t.__default__("__helper_star_0", [], None), Tree)


def test_parse_returns_only_ast_values() -> None:
    rs = parse("species a\nif ((a is 1)) then ((x is 1)) and then ((y is 2))")
    assert type(rs) is RuleSet
    for rule in rs.rules:
        assert type(rule) is Rule
        assert all(type(c) is Condition for c in rule.conditions)
        assert all(type(s) is Setting for a in rule.actions for s in a.settings)


# ------------------------------------------------------------------ check(): every error


def test_check_recovers_after_syntax_errors(schema: Schema) -> None:
    text = (
        "if ((speed is [30])) then ((change_in_speed is [5]))\n"  # fine
        "if ((speed is [30]) then ((change_in_speed is [5]))\n"  # 2: missing ')'
        "if ((speed is [31])) then ((change_in_speed is [5]))\n"  # 3: off grid
        "if ((speed is [30])) then ((change_in_speed is [5])) strength 0..37\n"  # 4
        "if ((o_sr_3 is [30])) then ((change_in_speed is [5]))\n"  # 5: unknown, hint
    )
    errors = check(text, file="f", schema=schema)
    assert [(e.line, type(e)) for e in errors] == [
        (2, RuleSyntaxError),
        (3, RuleSemanticError),
        (4, RuleSyntaxError),
        (5, RuleSemanticError),
    ]
    line4 = text.splitlines()[3]
    assert errors[2].column == line4.index("..") + 1
    assert errors[1].column == text.splitlines()[2].index("31") + 1
    assert errors[3].hint == "did you mean o_s_3?"


def test_check_incomplete_rule_before_next_rule() -> None:
    text = (
        "if ((a is 1)) then\n"
        "if ((b is 1)) then ((x is 1))\n"
        "if ((c is 1\n"
        "if ((d is 1)) then ((x is 1))\n"
    )
    errors = check(text)
    assert [(e.line, e.column) for e in errors] == [(2, 1), (4, 1)]
    assert all(isinstance(e, RuleSyntaxError) for e in errors)


def test_check_valid_file_has_no_errors(schema: Schema) -> None:
    assert check("if ((speed is [30])) then ((change_in_speed is [5]))", schema=schema) == []


def test_parse_raises_error_list_with_all_errors(schema: Schema) -> None:
    text = "if ((speed is 3) (asonar_1 is 7)) then ((change_in_speed is [7]))"
    with pytest.raises(ErrorList) as info:
        parse(text, schema=schema)
    assert len(info.value.errors) == 3
    assert all(isinstance(e, SourceError) for e in info.value.errors)
    assert info.value.format().count("^") == 3


# ----------------------------------------------------------------------- files, comments


def test_parse_file_errors_name_the_file(tmp_path: pytest.TempPathFactory) -> None:
    import pathlib

    d = pathlib.Path(str(tmp_path))
    with pytest.raises(ZeiglerError, match="no such file"):
        parse_file(d / "missing.rule")
    with pytest.raises(ZeiglerError, match="is a directory"):
        parse_file(d)
    (d / "bin.rule").write_bytes(b"if \x00\x01")
    with pytest.raises(ZeiglerError, match="binary"):
        parse_file(d / "bin.rule")
    (d / "latin.rule").write_bytes("# caf\xe9\n".encode("latin-1"))
    with pytest.raises(ZeiglerError, match="not UTF-8"):
        parse_file(d / "latin.rule")
    (d / "bom.rule").write_bytes("\ufeffif ((a is 1)) then ((x is 1))".encode())
    assert len(parse_file(d / "bom.rule")) == 1
    (d / "bad.rule").write_text("if ((a is 1)) then ((x is 1)) strength 0..3\n")
    with pytest.raises(RuleSyntaxError) as info:
        parse_file(d / "bad.rule")
    assert info.value.file == str(d / "bad.rule")


def test_comments_are_attached_to_places() -> None:
    text = (
        "# file comment\n"
        "species s  # on the header\n"
        "\n"
        "# about rule 1\n"
        "if ((a is 1)   # inside rule 1\n"
        ")\nthen ((x is 1))\n"
        "#about rule 2\n"
        "\n"
        "if ((a is 2)) then ((x is 1)) strength 1 # end of rule 2\n"
        "# trailer\n"
    )
    rs, c = parse_with_comments(text)
    assert c.preamble == ("file comment", "on the header")
    assert c.rules == {0: ("about rule 1", "inside rule 1"), 1: ("about rule 2", "end of rule 2")}
    assert c.trailer == ("trailer",)
    assert len(rs) == 2


def test_pygments_lexer(rules_dir: pytest.TempPathFactory) -> None:
    from pathlib import Path

    from pygments.lexers import get_lexer_by_name, get_lexer_for_filename
    from pygments.token import Error, Keyword, Name, Number

    from rulelang.lexer import RuleLexer

    assert isinstance(get_lexer_by_name("zeigler-rules"), RuleLexer)
    assert isinstance(get_lexer_for_filename("avoid.rule"), RuleLexer)
    for path in Path(str(rules_dir)).glob("*.rule"):
        tokens = list(RuleLexer().get_tokens(path.read_text()))
        assert not [t for t in tokens if t[0] is Error]
    kinds = {v: k for k, v in RuleLexer().get_tokens("If ((ifx is [-10])) THEN ((x is 1))")}
    assert kinds["If"] in Keyword and kinds["THEN"] in Keyword and kinds["is"] in Keyword
    assert kinds["ifx"] in Name and kinds["-10"] in Number


@pytest.mark.parametrize(
    "text",
    [
        AVOID_SAMPLE,
        TRACK_SAMPLE,
        MERGED_SAMPLE,
        "species s\r\ntask t\r\nsensor d 0..9 step 3 nothing 12\naction a -1, 0 +1\n",
        "IF ((ifx is [ 1 ]) (a is\n[2 3]) (b IS -4)) then ((x is [1]))  # c\nstrength 1e-05 if",
    ],
    ids=["avoid", "track", "merged", "header", "mixed"],
)
def test_fast_lexer_matches_larks_basic_lexer(text: str) -> None:
    from rulelang.tokens import FastLexer

    bare = bare_lark()
    ours = [(t.type, t.value, t.line, t.column) for t in FastLexer(bare.lexer_conf).lex(text)]
    theirs = [(t.type, t.value, t.line, t.column) for t in bare.lex(text)]
    assert ours == theirs
