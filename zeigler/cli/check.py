"""`zeigler check FILE…`: report every error in every rule file as ``file:line:col: message``.

Files are checked against the robot's schema (SPEC §2) unless they declare
their own sensors and actions. A file ending in ``.table`` is read as the
dissertation's rule table (rulelang.table). Exit 0 when every file is valid,
else 2; never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rulelang.errors import ErrorList, SourceError, ZeiglerError
from rulelang.parser import check, parse, read_text
from rulelang.schema import Schema
from rulelang.table import read_table
from zeigler.robot_schema import robot_schema

HELP = "check rule files and report every error as file:line:col: message"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "files", nargs="+", metavar="FILE", help="rule files (.rule) or tables (.table)"
    )
    parser.add_argument("-q", "--quiet", action="store_true", help="print errors only")


def is_table(path: str | Path) -> bool:
    return Path(path).suffix == ".table"


def file_errors(path: str, schema: Schema) -> tuple[list[str], int]:
    """The formatted errors of one file, and its number of rules (0 when unreadable)."""
    try:
        text = read_text(path)
    except ZeiglerError as e:
        return [e.format()], 0
    if not text.strip():
        return [f"{path}:1:1: empty file: no rules"], 0
    if is_table(path):
        try:
            table = read_table(text, schema, file=path)
        except ErrorList as e:
            return [err.format() for err in e.errors], 0
        except SourceError as e:
            return [e.format()], 0
        n = len(table.rule_set)
    else:
        errors = check(text, file=path, schema=schema)
        if errors:
            return [e.format() for e in errors], 0
        n = len(parse(text, file=path))
    if n == 0:
        return [f"{path}:1:1: no rules in file"], 0
    return [], n


def run(args: argparse.Namespace) -> int:
    schema = robot_schema()
    failed = 0
    n_errors = 0
    for path in args.files:
        messages, n_rules = file_errors(path, schema)
        if messages:
            failed += 1
            n_errors += len(messages)
            for m in messages:
                print(m)
        elif not args.quiet:
            print(f"{path}: ok ({n_rules} rule{'s' if n_rules != 1 else ''})")
    total = len(args.files)
    if failed:
        print(
            f"{n_errors} error{'s' if n_errors != 1 else ''} in {failed} of {total} "
            f"file{'s' if total != 1 else ''}",
            file=sys.stderr,
        )
        return 2
    return 0
