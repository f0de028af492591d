"""`zeigler convert FILE --to table|rule [-o OUT]`: between rule files and the section 4.4.1 table.

``--to table`` reads a rule file and writes a table; ``--to rule`` reads a
table and writes a rule file. Nothing is lost either way: comments travel
with their rules, and a table row's mark (``*``/``#``) becomes a ``# mark *``
comment above the rule and back. Intervals are ``lo-hi`` cells and a sensor
or action variable a rule leaves out is a ``·`` cell (docs/language.md §6); a
rule whose action is a sequence of several actions is not a table row, an error
naming its line. Output goes to stdout, or atomically to ``-o OUT``.
"""

from __future__ import annotations

import argparse
import re
import sys

from rulelang.errors import ErrorList, RuleSemanticError, SourceError
from rulelang.parser import parse_with_comments, read_text
from rulelang.printer import FileComments, format_rule_set
from rulelang.table import read_table, to_table
from zeigler.cli.fmt import write_atomic
from zeigler.robot_schema import robot_schema

HELP = "convert between rule files and the dissertation's rule table"

_MARK = re.compile(r"mark ([*#])")
#: rulelang.table names a rule that is not a row by its 1-based number.
_NOT_A_ROW = re.compile(r"^rule \d+ (cannot be a table row: .*)$", re.DOTALL)


def _by_line(e: SourceError) -> SourceError:
    """``rule 3 cannot be a table row`` as ``rule at line 12 …``: rules named by line, as
    ``zeigler explain`` names them."""
    m = _NOT_A_ROW.match(e.message)
    if m is None or e.line < 1:
        return e
    return RuleSemanticError(
        f"rule at line {e.line} {m.group(1)}",
        file=e.file,
        line=e.line,
        column=e.column,
        source_line=e.source_line,
        expected=e.expected,
        hint=e.hint,
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="FILE")
    parser.add_argument("--to", required=True, choices=("table", "rule"), help="output format")
    parser.add_argument("-o", "--output", metavar="OUT", help="write here instead of stdout")


def rule_to_table(text: str, file: str) -> str:
    schema = robot_schema()
    rs, comments = parse_with_comments(text, file=file, schema=schema)
    marks: list[str] = []
    per_rule: dict[int, tuple[str, ...]] = {}
    for i in range(len(rs.rules)):
        lines = list(comments.rules.get(i, ()))
        found = [c for c in lines if _MARK.fullmatch(c)]
        marks.append(_MARK.fullmatch(found[0]).group(1) if found else "")  # type: ignore[union-attr]
        if found:
            lines.remove(found[0])
        if lines:
            per_rule[i] = tuple(lines)
    fc = FileComments(comments.preamble, per_rule, comments.trailer)
    try:
        return to_table(rs, schema, marks=marks, comments=fc)
    except ErrorList as e:
        raise ErrorList([_by_line(err) for err in e.errors]) from None
    except SourceError as e:
        raise _by_line(e) from None


def table_to_rule(text: str, file: str) -> str:
    table = read_table(text, robot_schema(), file=file)
    per_rule = {i: tuple(cs) for i, cs in table.comments.rules.items()}
    for i, mark in enumerate(table.marks):
        if mark:
            per_rule[i] = (f"mark {mark}", *per_rule.get(i, ()))
    fc = FileComments(table.comments.preamble, per_rule, table.comments.trailer)
    return format_rule_set(table.rule_set, comments=fc)


def run(args: argparse.Namespace) -> int:
    text = read_text(args.file)
    out = rule_to_table(text, args.file) if args.to == "table" else table_to_rule(text, args.file)
    if args.output:
        write_atomic(args.output, out)
    else:
        sys.stdout.write(out)
    return 0
