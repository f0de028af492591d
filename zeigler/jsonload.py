"""The one JSON reader for what comes from outside: run directories and ``--states`` files.

Python's ``json`` alone turns hostile input into tracebacks: an integer of
thousands of digits raises ``ValueError`` (the interpreter's 4300-digit limit),
deep nesting ``RecursionError``. Here nesting is limited to :data:`MAX_DEPTH`,
integers to :data:`MAX_INT_DIGITS` digits, a file to :data:`MAX_FILE_BYTES`;
``NaN`` and infinities (never written by the toolkit) are refused. Every
problem is a :class:`JSONInputError` naming the file, and the line and column
where there is one (docs/usage.md, "The run directory").
"""

from __future__ import annotations

import json
import math
import os
import re
from typing import Any

import numpy as np

from rulelang.errors import SourceError, clip

__all__ = [
    "MAX_DEPTH",
    "MAX_FILE_BYTES",
    "MAX_INT_DIGITS",
    "JSONInputError",
    "load",
    "loads",
]

#: Deepest nesting of arrays and objects (a checkpoint nests 7 deep).
MAX_DEPTH = 64
#: Most digits of an integer (the random generator's 128-bit state has 39).
MAX_INT_DIGITS = 40
#: Largest JSON file read (an 800-generation run's checkpoint is a few MB).
MAX_FILE_BYTES = 256 * 2**20


class JSONInputError(SourceError):
    """Raised for JSON that is malformed, too deep, or holds a number the toolkit refuses."""

    def __str__(self) -> str:
        return self.format_short()

    def format_short(self) -> str:
        where = f"{self.file}:{self.line}:{self.column}" if self.line > 0 else self.file
        return f"{where}: {self.message}"

    def format(self) -> str:
        return self.format_short() if self.line <= 0 else super().format()


class _Refused(Exception):
    """A value the hooks below refuse (raised through json's decoder)."""


_STRING = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"')
_NOT_BRACKET = re.compile(r"[^\[\]{}]+")
_LONG_INT = re.compile(rf"-?\d{{{MAX_INT_DIGITS + 1},}}")
_DEPTH_STEP = str.maketrans({"[": "\x01", "{": "\x01", "]": "\xff", "}": "\xff"})


def _depth(text: str) -> int:
    """The deepest nesting of ``text``'s arrays and objects (strings skipped), without recursion."""
    brackets = _NOT_BRACKET.sub("", _STRING.sub("", text))
    if not brackets:
        return 0
    steps = np.frombuffer(brackets.translate(_DEPTH_STEP).encode("latin-1"), dtype=np.int8)
    return int(np.cumsum(steps, dtype=np.int64).max())


def _int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise _Refused(f"an integer of {len(text.lstrip('-'))} digits (at most {MAX_INT_DIGITS})")
    return int(text)


def _float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise _Refused(f"the number {clip(text)} is out of range")
    return value


def _constant(name: str) -> float:
    raise _Refused(f"{name} is not a number JSON holds")


def _position(text: str, pos: int) -> tuple[int, int]:
    line = text.count("\n", 0, pos) + 1
    return line, pos - (text.rfind("\n", 0, pos) + 1) + 1


def _error(
    message: str, text: str, source: str, pos: int | None, first_line: int
) -> JSONInputError:
    if pos is None:
        return JSONInputError(message, file=source, line=0, column=0)
    line, column = _position(text, pos)
    lines = text.split("\n", line)  # no further than the line shown
    return JSONInputError(
        message,
        file=source,
        line=first_line + line - 1,
        column=column,
        source_line=lines[line - 1] if line <= len(lines) else None,
    )


def loads(text: str, *, source: str, first_line: int = 1) -> Any:
    """Parse JSON text from outside (``source`` names it in messages; ``first_line`` is
    the line of the text's start, for one line of a JSON-lines file).

    Raises:
        JSONInputError: malformed JSON, nesting deeper than ``MAX_DEPTH``, an integer
            longer than ``MAX_INT_DIGITS`` digits, a non-finite number.
    """
    depth = _depth(text)
    if depth > MAX_DEPTH:
        raise _error(f"nested {depth} deep (at most {MAX_DEPTH})", text, source, None, first_line)
    try:
        return json.loads(text, parse_int=_int, parse_float=_float, parse_constant=_constant)
    except json.JSONDecodeError as e:
        raise _error(f"invalid JSON: {e.msg}", text, source, e.pos, first_line) from None
    except _Refused as e:
        at = _LONG_INT.search(text)
        raise _error(str(e), text, source, at.start() if at else None, first_line) from None


def load(path: str | os.PathLike[str]) -> Any:
    """Read and parse a JSON file (:func:`loads`); a missing, unreadable, oversized or
    non-UTF-8 file is a :class:`JSONInputError` too."""
    source = os.fspath(path)
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise JSONInputError("no such file", file=source, line=0, column=0) from None
    except OSError as e:
        raise JSONInputError(
            f"cannot read: {e.strerror or e}", file=source, line=0, column=0
        ) from None
    if len(data) > MAX_FILE_BYTES:
        raise JSONInputError(
            f"larger than {MAX_FILE_BYTES // 2**20} MB", file=source, line=0, column=0
        )
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise JSONInputError(
            f"not UTF-8 text (byte 0x{data[e.start]:02x} at offset {e.start})",
            file=source,
            line=0,
            column=0,
        ) from None
    return loads(text, source=source)
