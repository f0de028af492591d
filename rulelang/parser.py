"""Parser of the rule language: Lark LALR grammar ``grammars/rule.lark`` to the AST (SPEC §1).

The parser is built once per process. It runs tree-less: Lark calls the
transformer's methods while it parses, so no parse tree is built and none
leaves this module. Lark's errors are translated here into
:class:`~rulelang.errors.RuleSyntaxError` with readable expected tokens.
"""

from __future__ import annotations

import bisect
import functools
import itertools
import re
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from lark import Lark, Token
from lark.exceptions import LarkError, UnexpectedCharacters, UnexpectedInput, UnexpectedToken

from rulelang.ast import (
    RuleSet,
)
from rulelang.errors import RuleSyntaxError, SourceError, ZeiglerError
from rulelang.printer import FileComments
from rulelang.schema import Schema
from rulelang.tokens import FIRST_LINE, FastLexer
from rulelang.transform import FILE, Parsed, ToAst
from rulelang.validate import (
    SourceMap,
    _check_all,
    raise_errors,
)

__all__ = [
    "KEYWORDS",
    "check",
    "parse",
    "parse_file",
    "parse_with_comments",
    "read_text",
]

#: The language's keywords (case-insensitive; never usable as names).
KEYWORDS = frozenset(
    {
        "if",
        "then",
        "and",
        "strength",
        "is",
        "species",
        "task",
        "sensor",
        "action",
        "step",
        "nothing",
    }
)

#: Grammar terminal name -> how an error message names it.
READABLE = {
    **{kw.upper(): f"'{kw}'" for kw in KEYWORDS},
    "NAME": "a name",
    "INT": "an integer",
    "FLOAT": "a number",
    "VALUE": "'['",
    "ATOM": "'('",
    "DOTDOT": "'..'",
    "COMMA": "','",
    "LPAR": "'('",
    "RPAR": "')'",
    "LSQB": "'['",
    "RSQB": "']'",
    "COMMENT": "a comment",
    "WS": "white space",
    "$END": "end of file",
}

_START_SYMBOLS = ["start", "header_part", "rules_part"]
_MAX_ERRORS = 100


def _unmapped_rules(parser: Lark, transformer: object) -> list[str]:
    """Grammar rules the transformer has no method for (they would build Lark trees)."""
    names = {r.origin.name for r in parser.rules}
    return sorted(
        str(n) for n in names if not str(n).startswith("_") and not hasattr(transformer, str(n))
    )


def _lark_options() -> dict[str, Any]:
    return {
        "parser": "lalr",
        "lexer": FastLexer,
        "start": _START_SYMBOLS,
        "maybe_placeholders": False,
    }


def bare_lark(*, fast_lexer: bool = False) -> Lark:
    """The same grammar as a plain Lark LALR parser that builds trees (no AST, no checks).

    Lark's own basic lexer unless ``fast_lexer``. Only for the benchmark's
    reference figures (bench/parse.py).
    """
    options = _lark_options()
    if not fast_lexer:
        options["lexer"] = "basic"
    return Lark.open_from_package("rulelang.grammars", "rule.lark", ("",), **options)


@functools.cache
def _lark() -> Lark:
    """The process-wide parser, built on first use."""
    transformer = ToAst()
    parser = Lark.open_from_package(
        "rulelang.grammars", "rule.lark", ("",), transformer=transformer, **_lark_options()
    )
    missing = _unmapped_rules(parser, transformer)
    if missing:
        raise RuntimeError(f"grammar rules without an AST mapping: {', '.join(missing)}")
    return parser


# ---------------------------------------------------------------------------
# Error translation


def _lines(text: str) -> list[str]:
    return [ln.rstrip("\r") for ln in text.split("\n")]


def _describe_token(tok: Token) -> str:
    if tok.type == "$END":
        return "end of file"
    if tok.type == "NAME":
        return f"name {tok.value!r}"
    if tok.type in ("INT", "FLOAT"):
        return f"number {tok.value}"
    if tok.value.lower() in KEYWORDS:
        return f"keyword {tok.value!r}"
    return repr(tok.value)


def _readable(names: Sequence[str] | set[str]) -> list[str]:
    return sorted({READABLE.get(n, n.lower()) for n in names})


_STRENGTH_RANGE = re.compile(r"strength\s+([+-]?\d+(?:\.\d+)?)\s*$", re.IGNORECASE)
_AFTER_DOTS = re.compile(r"\.\.\s*(\d+)")


def _end_position(text: str, tok: Token) -> tuple[int, int]:
    if tok.end_line is not None and tok.end_column is not None and tok.start_pos is not None:
        return tok.end_line, tok.end_column
    return 1, 1


def _translate(
    e: UnexpectedInput, text: str, file: str, lines: Sequence[str] | None = None
) -> RuleSyntaxError:
    """A Lark error as a RuleSyntaxError (``lines``: the whole file's, when ``text`` is a piece)."""
    if lines is None:
        lines = _lines(text)

    def src(line: int) -> str | None:
        return lines[line - 1] if 1 <= line <= len(lines) else None

    if isinstance(e, UnexpectedCharacters):
        at = e.pos_in_stream if e.pos_in_stream is not None else -1
        ch = text[at] if 0 <= at < len(text) else "?"
        hint = None
        if ch in "=:<>":
            hint = "a condition is written (sensor is [value]) or (sensor is [low high])"
        elif ch == ".":
            hint = "ranges are written [low high] inside conditions"
        return RuleSyntaxError(
            f"unexpected character {ch!r}",
            file=file,
            line=e.line,
            column=e.column,
            source_line=src(e.line),
            hint=hint,
        )
    if isinstance(e, UnexpectedToken):
        tok: Token = e.token
        expected = _readable(e.expected)
        if tok.type == "$END":
            line, column = _end_position(text, tok)
            return RuleSyntaxError(
                "unexpected end of file",
                file=file,
                line=line,
                column=column,
                source_line=src(line),
                expected=expected,
            )
        line, column = int(e.line), int(e.column)
        message = f"unexpected {_describe_token(tok)}"
        hint = None
        if tok.type == "DOTDOT" and tok.start_pos is not None:
            before = _STRENGTH_RANGE.search(text, 0, tok.start_pos)
            if before and before.end() == tok.start_pos:
                after = _AFTER_DOTS.match(text, tok.start_pos)
                upper = after.group(1) if after else "…"
                message = (
                    f"strength must be a single number, not the range {before.group(1)}..{upper}"
                )
                hint = f"did you mean strength {before.group(1)}.{upper}?" if after else None
        return RuleSyntaxError(
            message,
            file=file,
            line=line,
            column=column,
            source_line=src(line),
            expected=expected,
            hint=hint,
        )
    line = int(getattr(e, "line", 1) or 1)
    column = int(getattr(e, "column", 1) or 1)
    return RuleSyntaxError(
        f"syntax error: {e}", file=file, line=line, column=column, source_line=src(line)
    )


def _raw_parse(
    text: str,
    file: str,
    start: str = "start",
    *,
    first_line: int = 1,
    lines: Sequence[str] | None = None,
) -> Parsed:
    """Syntax only: the AST and its positions, or a translated syntax error.

    ``text`` may be a piece of a file that begins at the start of line
    ``first_line``; ``lines`` are then the whole file's, for error messages.
    """
    file_token = FILE.set(file)
    line_token = FIRST_LINE.set(first_line)
    try:
        result = _lark().parse(text, start=start)
    except UnexpectedInput as e:
        raise _translate(e, text, file, lines) from e
    except LarkError as e:  # pragma: no cover - Lark's other errors are grammar bugs
        raise RuleSyntaxError(f"syntax error: {e}", file=file, line=1, column=1) from e
    finally:
        FIRST_LINE.reset(line_token)
        FILE.reset(file_token)
    if not isinstance(result, Parsed):  # pragma: no cover - guarded by _unmapped_rules
        raise RuntimeError(f"parser returned {type(result).__name__}, not an AST")
    return result


def _source_map(parsed: Parsed, text: str, file: str) -> SourceMap:
    return SourceMap(
        file,
        tuple(_lines(text)),
        parsed.rules,
        parsed.sensors,
        parsed.actions,
        parsed.problems,
    )


# ---------------------------------------------------------------------------
# Public API


def parse(text: str, *, file: str = "<string>", schema: Schema | None = None) -> RuleSet:
    """Parse rule text into a :class:`RuleSet` (SPEC §1).

    Without a schema, checks syntax and structure (see :mod:`rulelang.validate`);
    with one, also names and values against ``schema.for_rule_set(...)``, and
    returns the rules with aliases resolved to canonical names (SPEC D2).

    Raises:
        RuleSyntaxError: at the first syntax error.
        RuleSemanticError: for a single structural or schema error.
        ErrorList: listing every error, when there are several.
    """
    parsed = _raw_parse(text, file)
    rs, errors = _check_all(parsed.rule_set, schema, _source_map(parsed, text, file))
    raise_errors(errors)
    return rs


_COMMENT = re.compile(r"#([^\n]*)")


def _comment_text(raw: str) -> str:
    body = raw.rstrip("\r").rstrip()
    return body[1:] if body.startswith(" ") else body


def _comments(text: str, parsed: Parsed) -> FileComments:
    """Attach each comment to a place: preamble, the rule below (or around) it, trailer."""
    if "#" not in text:
        return FileComments()
    rules = parsed.rule_set.rules
    line_starts = [0]
    line_starts.extend(m.end() for m in re.finditer("\n", text))
    found = [
        (bisect.bisect_right(line_starts, m.start()), _comment_text(m.group(1)))
        for m in _COMMENT.finditer(text)
    ]
    ranges = [(r.span.line, r.span.end_line) if r.span else (0, 0) for r in rules]
    # Comment-only lines right above the first rule belong to it; earlier ones,
    # and any on or before the last header line, are the file's preamble.
    first_block: set[int] = set()
    if ranges:
        lines = _lines(text)
        ln = ranges[0][0] - 1
        while ln >= 1 and lines[ln - 1].lstrip().startswith("#"):
            first_block.add(ln)
            ln -= 1
    last_header = max(parsed.header_lines, default=0)
    preamble: list[str] = []
    trailer: list[str] = []
    per_rule: dict[int, list[str]] = {}
    k = 0
    for line, body in found:
        while k < len(ranges) and line > ranges[k][1]:
            k += 1
        if k == len(ranges):
            if not ranges and line <= last_header:
                preamble.append(body)
            else:
                trailer.append(body)
        elif k == 0 and line < ranges[0][0] and (line <= last_header or line not in first_block):
            preamble.append(body)
        else:
            per_rule.setdefault(k, []).append(body)
    return FileComments(tuple(preamble), {i: tuple(v) for i, v in per_rule.items()}, tuple(trailer))


def parse_with_comments(
    text: str, *, file: str = "<string>", schema: Schema | None = None
) -> tuple[RuleSet, FileComments]:
    """Like :func:`parse`, and also the file's comments, attached for the printer.

    A comment goes with the rule it stands above, or inside (comments inside a
    rule move above it when printed); comments above or among the header lines
    form the preamble; comments after the last rule the trailer.
    """
    parsed = _raw_parse(text, file)
    rs, errors = _check_all(parsed.rule_set, schema, _source_map(parsed, text, file))
    raise_errors(errors)
    return rs, _comments(text, parsed)


_RULE_START = re.compile(r"^[ \t]*if(?![A-Za-z0-9_])", re.IGNORECASE | re.MULTILINE)


def _segments(text: str) -> Iterator[tuple[int, int]]:
    starts = [m.start() for m in _RULE_START.finditer(text)]
    bounds = [0, *starts, len(text)]
    for a, b in itertools.pairwise(bounds):
        if a != b or a == 0:
            yield a, b


def _recover(
    text: str, file: str, first: RuleSyntaxError, schema: Schema | None
) -> list[SourceError]:
    """After a syntax error: parse the header and each rule on its own, report all errors.

    A rule begins on a line whose first word is ``if``. Rules that parse are
    still checked for structure and, when the header parsed, against the schema.
    """
    lines = _lines(text)
    line_starts = [0]
    line_starts.extend(m.end() for m in re.finditer("\n", text))
    first_at = line_starts[min(first.line, len(line_starts)) - 1] + first.column - 1
    errors: list[SourceError] = [first]
    segs = list(_segments(text))
    header: Parsed | None = None
    header_ok = True
    good: list[Parsed] = []
    for n, (a, b) in enumerate(segs):
        first_line = bisect.bisect_right(line_starts, a)
        last = n + 1 == len(segs)
        holds_first = a <= first_at < b or (last and first_at >= b)
        try:
            p = _raw_parse(
                text[a:b],
                file,
                "header_part" if n == 0 else "rules_part",
                first_line=first_line,
                lines=lines,
            )
        except RuleSyntaxError as e:
            header_ok = header_ok and n != 0
            if holds_first:
                continue
            if e.message == "unexpected end of file" and not last:
                line = bisect.bisect_right(line_starts, segs[n + 1][0])
                col = len(lines[line - 1]) - len(lines[line - 1].lstrip(" \t")) + 1
                e = RuleSyntaxError(
                    "unexpected keyword 'if': the rule above is incomplete",
                    file=file,
                    line=line,
                    column=col,
                    source_line=lines[line - 1],
                    expected=e.expected,
                )
            errors.append(e)
            if len(errors) >= _MAX_ERRORS:
                break
            continue
        if n == 0:
            header = p
        else:
            good.append(p)
    parts = ([header] if header is not None else []) + good
    base = header.rule_set if header is not None else RuleSet(())
    merged = Parsed(
        base.with_rules(r for g in good for r in g.rule_set.rules),
        tuple(pos for g in good for pos in g.rules),
        header.sensors if header is not None else (),
        header.actions if header is not None else (),
        tuple(pr for g in parts for pr in g.problems),
        (),
    )
    _, semantic = _check_all(
        merged.rule_set, schema if header_ok else None, _source_map(merged, text, file)
    )
    errors.extend(semantic)
    unique: dict[tuple[int, int], SourceError] = {}
    for err in errors:  # the full parse's error first: it wins a tie
        unique.setdefault((err.line, err.column), err)
    return sorted(unique.values(), key=lambda x: (x.line, x.column))[:_MAX_ERRORS]


def check(text: str, *, file: str = "<string>", schema: Schema | None = None) -> list[SourceError]:
    """Every error in ``text``: syntax errors (recovering at the next rule) and semantic ones.

    Returns an empty list for a valid file.
    """
    try:
        parsed = _raw_parse(text, file)
    except RuleSyntaxError as first:
        return _recover(text, file, first, schema)
    return _check_all(parsed.rule_set, schema, _source_map(parsed, text, file))[1]


def read_text(path: str | Path) -> str:
    """The text of a rule file; a problem reading it is a :class:`ZeiglerError` naming the file."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise ZeiglerError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise ZeiglerError(f"{p}: is a directory, not a rule file") from None
    except PermissionError:
        raise ZeiglerError(f"{p}: permission denied") from None
    except OSError as e:
        raise ZeiglerError(f"{p}: cannot read: {e.strerror or e}") from None
    if b"\x00" in data:
        raise ZeiglerError(f"{p}: binary file (contains NUL bytes), not a rule file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ZeiglerError(
            f"{p}: not UTF-8 text (byte 0x{data[e.start]:02x} at offset {e.start})"
        ) from None
    return text.removeprefix("\ufeff")


def parse_file(path: str | Path, schema: Schema | None = None) -> RuleSet:
    """Read and parse a rule file (see :func:`parse`); errors name the file."""
    return parse(read_text(path), file=str(path), schema=schema)
