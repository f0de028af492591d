"""The grammar, the Lark parser built from it, and Lark's errors as positioned syntax errors.

Private to the package: :mod:`rulelang.parser` drives :func:`raw_parse` over a file
or its pieces (error recovery) and checks what it yields. The parser runs
tree-less: Lark calls the transformer's methods while it parses, so no parse
tree is built and none leaves this module.
"""

from __future__ import annotations

import functools
import importlib.resources
import re
from collections.abc import Sequence
from typing import Any

from lark import Lark, Token
from lark.exceptions import LarkError, UnexpectedCharacters, UnexpectedInput, UnexpectedToken

from rulelang.errors import InternalError, RuleLimitError, RuleSyntaxError, clip
from rulelang.limits import LimitExceeded
from rulelang.source import SourceText, line_excerpt
from rulelang.tokens import FIRST_LINE, FastLexer
from rulelang.transform import FILE, SINK, Parsed, RuleSink, ToAst

__all__ = [
    "GRAMMAR_FILE",
    "GRAMMAR_PACKAGE",
    "KEYWORDS",
    "READABLE",
    "bare_lark",
    "raw_parse",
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

#: Where the grammar is: package data of ``rulelang.grammars`` (``rulelang/grammars/rule.lark``).
GRAMMAR_PACKAGE, GRAMMAR_FILE = "rulelang.grammars", "rule.lark"

_START_SYMBOLS = ["start", "header_part", "rules_part"]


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


def _grammar_check() -> None:
    """Raise OSError unless the grammar file is there (pkgutil, under Lark, would read a
    missing resource as an empty grammar and report an undefined start rule)."""
    text = importlib.resources.files(GRAMMAR_PACKAGE).joinpath(GRAMMAR_FILE).read_text("utf-8")
    if not text.strip():
        raise OSError(f"{GRAMMAR_FILE} is empty")


def bare_lark(*, fast_lexer: bool = False) -> Lark:
    """The same grammar as a plain Lark LALR parser that builds trees (no AST, no checks).

    Lark's own basic lexer unless ``fast_lexer``. Only for the benchmark's
    reference figures (bench/parse.py) and the lexer's tests.
    """
    options = _lark_options()
    if not fast_lexer:
        options["lexer"] = "basic"
    return Lark.open_from_package(GRAMMAR_PACKAGE, GRAMMAR_FILE, ("",), **options)


@functools.cache
def _lark() -> Lark:
    """The process-wide parser, built on first use.

    Raises:
        InternalError: the grammar cannot be found or built (a broken installation,
            never a problem of the text being parsed).
    """
    transformer = ToAst()
    try:
        _grammar_check()
        parser = Lark.open_from_package(
            GRAMMAR_PACKAGE, GRAMMAR_FILE, ("",), transformer=transformer, **_lark_options()
        )
    except (ImportError, OSError, LarkError) as e:
        raise InternalError(
            f"cannot load the rule grammar {GRAMMAR_FILE} of the package {GRAMMAR_PACKAGE} "
            f"({type(e).__name__}: {e}); the installation is broken: reinstall zeigler"
        ) from e
    missing = _unmapped_rules(parser, transformer)
    if missing:
        raise InternalError(f"grammar rules without an AST mapping: {', '.join(missing)}")
    return parser


# ---------------------------------------------------------------------------
# Error translation


def _describe_token(tok: Token) -> str:
    if tok.type == "$END":
        return "end of file"
    if tok.type == "NAME":
        return f"name {clip(tok.value)!r}"
    if tok.type in ("INT", "FLOAT"):
        return f"number {clip(tok.value)}"
    if tok.value.lower() in KEYWORDS:
        return f"keyword {tok.value!r}"
    return repr(clip(tok.value))


def _readable(names: Sequence[str] | set[str]) -> list[str]:
    return sorted({READABLE.get(n, n.lower()) for n in names})


_STRENGTH_RANGE = re.compile(r"strength\s+([+-]?\d+(?:\.\d+)?)\s*$", re.IGNORECASE)
_AFTER_DOTS = re.compile(r"\.\.\s*(\d+)")
#: How far back from a ``..`` the strength it follows is looked for.
_STRENGTH_LOOKBACK = 200


def _end_position(tok: Token) -> tuple[int, int]:
    if tok.end_line is not None and tok.end_column is not None and tok.start_pos is not None:
        return tok.end_line, tok.end_column
    return 1, 1


def _error(
    message: str,
    lines: Sequence[str],
    file: str,
    line: int,
    column: int,
    *,
    expected: Sequence[str] = (),
    hint: str | None = None,
    cls: type[RuleSyntaxError] = RuleSyntaxError,
) -> RuleSyntaxError:
    return cls.at_excerpt(
        message,
        line_excerpt(lines, line, column),
        file=file,
        line=line,
        column=column,
        expected=expected,
        hint=hint,
    )


def _translate(e: UnexpectedInput, text: str, file: str, lines: Sequence[str]) -> RuleSyntaxError:
    """A Lark error as a RuleSyntaxError (``lines``: the whole file's, when ``text`` is a piece)."""
    if isinstance(e, UnexpectedCharacters):
        at = e.pos_in_stream if e.pos_in_stream is not None else -1
        ch = text[at] if 0 <= at < len(text) else "?"
        hint = None
        if ch in "=:<>":
            hint = "a condition is written (sensor is [value]) or (sensor is [low high])"
        elif ch == ".":
            hint = "ranges are written [low high] inside conditions"
        return _error(f"unexpected character {ch!r}", lines, file, e.line, e.column, hint=hint)
    if isinstance(e, UnexpectedToken):
        tok: Token = e.token
        expected = _readable(e.expected)
        if tok.type == "$END":
            line, column = _end_position(tok)
            return _error("unexpected end of file", lines, file, line, column, expected=expected)
        message = f"unexpected {_describe_token(tok)}"
        hint = None
        if tok.type == "DOTDOT" and tok.start_pos is not None:
            lo = max(0, tok.start_pos - _STRENGTH_LOOKBACK)
            before = _STRENGTH_RANGE.search(text, lo, tok.start_pos)
            if before and before.end() == tok.start_pos:
                after = _AFTER_DOTS.match(text, tok.start_pos)
                lower = clip(before.group(1))
                upper = clip(after.group(1)) if after else "…"
                message = f"strength must be a single number, not the range {lower}..{upper}"
                hint = f"did you mean strength {lower}.{upper}?" if after else None
        return _error(
            message, lines, file, int(e.line), int(e.column), expected=expected, hint=hint
        )
    line = int(getattr(e, "line", 1) or 1)
    column = int(getattr(e, "column", 1) or 1)
    return _error(f"syntax error: {e}", lines, file, line, column)


def raw_parse(
    text: str,
    file: str,
    start: str = "start",
    *,
    first_line: int = 1,
    lines: Sequence[str] | None = None,
    sink: RuleSink | None = None,
) -> Parsed:
    """Syntax only: the AST and its positions, or a translated syntax error.

    ``text`` may be a piece of a file that begins at the start of line
    ``first_line``; ``lines`` are then the whole file's, for error messages.
    With a ``sink``, each rule goes to it as soon as it is parsed, and the
    result holds none (:data:`rulelang.transform.SINK`).

    Raises:
        RuleSyntaxError: at the first syntax error, or
        RuleLimitError: where the text exceeds one of the language's limits.
    """
    parser = _lark()  # outside the try: a broken grammar is no error in the text
    if lines is None:
        lines = SourceText(text)
    file_token = FILE.set(file)
    line_token = FIRST_LINE.set(first_line)
    sink_token = SINK.set(sink)
    try:
        result = parser.parse(text, start=start)
    except UnexpectedInput as e:
        raise _translate(e, text, file, lines) from e
    except LimitExceeded as e:
        raise _error(
            e.message, lines, file, e.line, e.column, hint=e.hint, cls=RuleLimitError
        ) from None
    except LarkError as e:  # pragma: no cover - Lark's other errors are grammar bugs
        raise InternalError(f"the rule parser failed: {type(e).__name__}: {e}") from e
    finally:
        SINK.reset(sink_token)
        FIRST_LINE.reset(line_token)
        FILE.reset(file_token)
    if not isinstance(result, Parsed):  # pragma: no cover - guarded by _unmapped_rules
        raise InternalError(f"parser returned {type(result).__name__}, not an AST")
    return result
