"""`zeigler check FILE…`: report every error in every rule file as ``file:line:col: message``.

Files are checked against the robot's schema (docs/design.md §2) unless they declare
their own sensors and actions. A file ending in ``.table`` is read as the
dissertation's rule table (rulelang.table). At most ``MAX_ERRORS`` errors are
printed per file, then how many more there are. Exit 0 when every file is
valid, else 2; never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rulelang.errors import ZeiglerError, more_errors
from rulelang.parser import check_text, read_text
from rulelang.schema import Schema
from rulelang.table import check_table
from zeigler.robot_schema import robot_schema

HELP = "check rule files and report every error as file:line:col: message"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "files", nargs="+", metavar="FILE", help="rule files (.rule) or tables (.table)"
    )
    parser.add_argument("-q", "--quiet", action="store_true", help="print errors only")


def is_table(path: str | Path) -> bool:
    return Path(path).suffix == ".table"


def file_errors(path: str, schema: Schema) -> tuple[list[str], int, int]:
    """The formatted errors of one file (at most ``MAX_ERRORS``), how many there are in
    all, and its number of rules (0 when it has errors)."""
    try:
        text = read_text(path)
    except ZeiglerError as e:
        return [e.format()], 1, 0
    if not text.strip():
        return [f"{path}:1:1: empty file: no rules"], 1, 0
    found = (check_table if is_table(path) else check_text)(text, file=path, schema=schema)
    if found.total:
        return [e.format() for e in found.errors], found.total, 0
    n = found.rules
    if n == 0:
        return [f"{path}:1:1: no rules in file"], 1, 0
    return [], 0, n


def run(args: argparse.Namespace) -> int:
    schema = robot_schema()
    failed = 0
    n_errors = 0
    for path in args.files:
        messages, total, n_rules = file_errors(path, schema)
        if messages:
            failed += 1
            n_errors += total
            for m in messages:
                print(m)
            if total > len(messages):
                print(more_errors(path, total - len(messages)))
        elif not args.quiet:
            print(f"{path}: ok ({n_rules} rule{'s' if n_rules != 1 else ''})")
    total_files = len(args.files)
    if failed:
        print(
            f"{n_errors} error{'s' if n_errors != 1 else ''} in {failed} of {total_files} "
            f"file{'s' if total_files != 1 else ''}",
            file=sys.stderr,
        )
        return 2
    return 0
