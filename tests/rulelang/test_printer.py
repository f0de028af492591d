"""Printer: the canonical form, comments, round trip and idempotence (docs/design.md §1)."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from rulelang.ast import Action, Condition, Header, Rule, RuleSet, Setting
from rulelang.parser import parse, parse_with_comments
from rulelang.printer import FileComments, format_rule, format_rule_set
from rulelang.schema import Schema
from rulelang.strategies import rule_sets, schemas

CANONICAL = """\
species avoider
task avoid

if ((asonar_1 is [100 150])
    (asonar_3 is [220])
    (speed is [30]))
then ((change_in_angle is [10]) (change_in_speed is [-5]))
strength 0.75
"""


def test_canonical_form(schema: Schema) -> None:
    messy = (
        "species avoider task avoid\n"
        "IF((speed is 30)(asonar_3 is [ 220 ])  (asonar_1 is [100 150]))"
        "  then ((change_in_speed is [-5])(change_in_direction is [10])) strength 0.750\n"
    )
    rs = parse(messy, schema=schema)
    assert format_rule_set(rs) == CANONICAL
    assert parse(CANONICAL, schema=schema) == rs


def test_rule_shapes() -> None:
    one = Rule((Condition("a", 1, 1),), (Action((Setting("x", 1),)),), 0.0)
    assert format_rule(one) == "if ((a is [1]))\nthen ((x is [1]))\nstrength 0.0"
    none = Rule((), (Action((Setting("x", -1),)),), 1)
    assert format_rule(none) == "if ()\nthen ((x is [-1]))\nstrength 1.0"
    seq = Rule(
        (Condition("a", -3, 4),),
        (Action((Setting("x", 1),)), Action((Setting("y", 2), Setting("x", 0)))),
        0.1,
    )
    assert format_rule(seq) == (
        "if ((a is [-3 4]))\nthen ((x is [1]))\nand then ((x is [0]) (y is [2]))\nstrength 0.1"
    )
    for rule in (one, none, seq):
        assert parse(format_rule(rule)).rules == (rule,)


def test_strength_is_repr_exact() -> None:
    for s in (0.1, 1 / 3, 1e-7, 12345678.9, -0.0, 5e-324, 1.7976931348623157e308):
        rule = Rule((), (Action((Setting("x", 1),)),), s)
        back = parse(format_rule(rule)).rules[0]
        assert back.strength == s and str(back.strength) == str(s)


def test_header_and_declarations_printed() -> None:
    text = "species s\ntask t\nsensor d 0..200 step 10 nothing 220\naction turn -10 0 10\n"
    rs = parse(text)
    assert format_rule_set(rs) == text
    assert format_rule_set(RuleSet(())) == ""
    assert format_rule_set(RuleSet((), Header(None, "t"))) == "task t\n"


def test_comments_per_rule_as_evolution_writes_them() -> None:
    r = Rule((Condition("a", 1, 1),), (Action((Setting("x", 1),)),), 0.5)
    rs = RuleSet((r, r), Header("s"))
    out = format_rule_set(rs, comments={1: ["rating 12.5", "fired 40"], 0: [""]})
    assert out == (
        "species s\n\n#\nif ((a is [1]))\nthen ((x is [1]))\nstrength 0.5\n\n"
        "# rating 12.5\n# fired 40\nif ((a is [1]))\nthen ((x is [1]))\nstrength 0.5\n"
    )
    back, comments = parse_with_comments(out)
    assert back == rs
    assert comments.rules == {0: ("",), 1: ("rating 12.5", "fired 40")}


def test_multiline_comment_text_cannot_break_the_file() -> None:
    rs = RuleSet((Rule((), (Action((Setting("x", 1),)),)),))
    out = format_rule_set(rs, comments={0: ["two\nlines", "if ((a is 1))"], 7: ["orphan"]})
    assert parse(out) == rs
    assert "# two\n# lines\n" in out and out.endswith("# orphan\n")


COMMENTED = """\
# preamble 1

# preamble 2
species s
# among the header
task t

# rule 1, first line
#
#   indented
if ((a is [1])  # inside rule 1
    (b is [2]))
then ((x is [1]))   # after the action
strength 0.5

# rule 2
if ((a is [2])) then ((x is [1]))
# trailer
"""


def test_comments_survive_and_formatting_is_idempotent() -> None:
    rs, comments = parse_with_comments(COMMENTED)
    once = format_rule_set(rs, comments=comments)
    rs2, comments2 = parse_with_comments(once)
    assert rs2 == rs and comments2 == comments
    assert format_rule_set(rs2, comments=comments2) == once
    expected = ["preamble 1", "preamble 2", "among the header", "rule 1, first line"]
    expected += ["  indented", "inside rule 1", "after the action", "rule 2", "trailer"]
    for text in expected:
        assert f"# {text}\n" in once, text
    assert comments.preamble == ("preamble 1", "preamble 2", "among the header")
    assert comments.rules[0][-2:] == ("inside rule 1", "after the action")
    assert bool(comments) and not FileComments()


def test_comments_without_header_keep_their_places() -> None:
    text = "# about the file\n\n# about rule 1\nif ((a is 1)) then ((x is 1))\n"
    rs, c = parse_with_comments(text)
    assert c.preamble == ("about the file",) and c.rules == {0: ("about rule 1",)}
    out = format_rule_set(rs, comments=c)
    assert parse_with_comments(out)[1] == c


@settings(max_examples=150, deadline=None)
@given(st.data())
def test_round_trip_and_idempotence(data: st.DataObject) -> None:
    """parse(print(x)) == x, and print(parse(print(x))) == print(x), with and without schema."""
    schema = data.draw(schemas())
    rs = data.draw(rule_sets(schema))
    text = format_rule_set(rs)
    assert parse(text) == rs
    back = parse(text, schema=schema)
    assert back == rs
    assert format_rule_set(back) == text


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_round_trip_with_comments(data: st.DataObject) -> None:
    schema = data.draw(schemas())
    rs = data.draw(rule_sets(schema, min_rules=1))
    line = st.text(st.characters(blacklist_categories=("Cs",)), max_size=20)
    comments = data.draw(
        st.dictionaries(st.integers(0, len(rs) - 1), st.lists(line, min_size=1, max_size=3))
    )
    text = format_rule_set(rs, comments=comments)
    back, fc = parse_with_comments(text)
    assert back == rs
    assert format_rule_set(back, comments=fc) == text


@settings(max_examples=80, deadline=None)
@given(st.data())
def test_fmt_never_loses_a_comment(data: st.DataObject) -> None:
    """Comments put anywhere a line ends survive formatting, and formatting is then stable."""
    schema = data.draw(schemas(max_sensors=3))
    rs = data.draw(rule_sets(schema, max_rules=4))
    lines = format_rule_set(rs).split("\n")
    spots = data.draw(st.lists(st.integers(0, len(lines)), max_size=6, unique=True))
    own_line = data.draw(st.lists(st.booleans(), min_size=len(spots), max_size=len(spots)))
    marks = [f"note{k}" for k in range(len(spots))]
    for spot, alone, mark in sorted(zip(spots, own_line, marks, strict=True), reverse=True):
        if alone or spot == len(lines) or not lines[spot]:
            lines.insert(spot, f"# {mark}")
        else:
            lines[spot] += f"  # {mark}"
    text = "\n".join(lines)
    back, comments = parse_with_comments(text)
    assert back == rs
    out = format_rule_set(back, comments=comments)
    for mark in marks:
        assert f"# {mark}\n" in out
    again, again_comments = _reparse(out)
    assert format_rule_set(again, comments=again_comments) == out


def _reparse(text: str) -> tuple[RuleSet, FileComments]:
    rs, comments = parse_with_comments(text)
    return rs, comments
