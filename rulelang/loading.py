"""Reading rule files of either format: the rule language, or the 4.4.1 table (``*.table``)."""

from __future__ import annotations

from pathlib import Path

from rulelang.ast import RuleSet
from rulelang.parser import parse, read_text
from rulelang.schema import Schema
from rulelang.table import from_table

__all__ = ["TABLE_SUFFIX", "load_rule_file", "parse_source"]

#: A file whose name ends so is read as the dissertation's table (rulelang.table).
TABLE_SUFFIX = ".table"


def parse_source(text: str, *, file: str, schema: Schema) -> RuleSet:
    """Parse and validate ``text``, as a table when ``file`` ends in ``.table``."""
    if file.endswith(TABLE_SUFFIX):
        return from_table(text, schema, file=file)
    return parse(text, file=file, schema=schema)


def load_rule_file(path: str | Path, schema: Schema) -> RuleSet:
    """Read, parse and validate a rule file of either format; errors name the file."""
    return parse_source(read_text(path), file=str(path), schema=schema)
