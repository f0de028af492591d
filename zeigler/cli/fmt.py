"""`zeigler fmt FILE…`: rewrite rule files in the canonical form (rulelang.printer).

Comments are kept, never dropped: a comment stays above the rule it stands
above; a comment inside a rule moves above that rule; comments before and
among the header lines stay at the top; comments after the last rule stay at
the end. Files are rewritten atomically (a temporary file in the same directory,
then ``os.replace``), keeping their permissions. A file with any error is
reported (exit 2) and never rewritten. ``--check`` rewrites nothing and exits 1
when some file would change. Files ending in ``.table`` are formatted as tables.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import stat
import sys
import tempfile
from pathlib import Path

from rulelang.errors import ErrorList, ZeiglerError
from rulelang.parser import check_text, parse_with_comments, read_text
from rulelang.printer import format_rule_set
from rulelang.schema import Schema
from rulelang.table import read_table, to_table
from zeigler.robot_schema import robot_schema

HELP = "rewrite rule files in canonical form, keeping comments (--check: only report)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", nargs="+", metavar="FILE")
    parser.add_argument(
        "--check",
        action="store_true",
        help="write nothing; list the files that would change and exit 1 if any",
    )


def write_atomic(path: str | Path, text: str) -> None:
    """Replace ``path`` by ``text`` atomically, keeping the file's mode when it exists.

    Raises:
        ZeiglerError: naming the file, when it cannot be written.
    """
    target = Path(os.path.realpath(path))
    tmp: str | None = None
    try:
        try:
            mode: int | None = stat.S_IMODE(target.stat().st_mode)
        except FileNotFoundError:
            mode = None
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        if mode is not None:
            os.chmod(tmp, mode)
        os.replace(tmp, target)
        tmp = None
    except OSError as e:
        raise ZeiglerError(f"{path}: cannot write: {e.strerror or e}") from None
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


def formatted(path: str, text: str, schema: Schema) -> str:
    """The canonical text of one file; raises the file's errors."""
    if path.endswith(".table"):
        table = read_table(text, schema, file=path)
        return to_table(table.rule_set, schema, marks=table.marks, comments=table.comments)
    found = check_text(text, file=path, schema=schema)
    if found.total:
        raise ErrorList(found.errors, found.total)
    rs, comments = parse_with_comments(text, file=path, schema=schema)
    return format_rule_set(rs, comments=comments)


def run(args: argparse.Namespace) -> int:
    schema = robot_schema()
    invalid = changed = 0
    for path in args.files:
        try:
            text = read_text(path)
            new = formatted(path, text, schema)
        except ZeiglerError as e:
            invalid += 1
            print(e.format())
            continue
        if new == text:
            continue
        changed += 1
        if args.check:
            print(f"would reformat {path}")
            continue
        try:
            write_atomic(path, new)
        except ZeiglerError as e:
            invalid += 1
            print(e.format())
            continue
        print(f"reformatted {path}")
    if invalid:
        print(
            f"{invalid} file{'s' if invalid != 1 else ''} with errors left unchanged",
            file=sys.stderr,
        )
        return 2
    if args.check and changed:
        return 1
    return 0
