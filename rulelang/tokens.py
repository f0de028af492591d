"""A one-regex lexer for the rule grammar's terminals (private to :mod:`rulelang.parser`)."""

from __future__ import annotations

import contextvars
import re
from collections.abc import Iterator

from lark import Token
from lark.common import LexerConf
from lark.exceptions import UnexpectedCharacters
from lark.lexer import Lexer, PatternRE, PatternStr

from rulelang.errors import clip
from rulelang.limits import MAX_INT_DIGITS, LimitExceeded

__all__ = ["FIRST_LINE", "FastLexer", "make_token"]

#: The line number the lexer starts counting at (a piece of a file, in check()'s recovery).
FIRST_LINE: contextvars.ContextVar[int] = contextvars.ContextVar("rulelang_line", default=1)

#: Terminals that hold integers, and an integer too long for the language (not part of a name).
_WITH_INTEGERS = frozenset({"INT", "ATOM", "VALUE"})
_LONG_INTEGER = re.compile(rf"(?<![A-Za-z0-9_])[0-9]{{{MAX_INT_DIGITS + 1},}}")


def make_token(kind: str, value: str, start: int, line: int, col: int, end: int) -> Token:
    """A one-line Lark ``Token``, made without ``Token.__new__``'s argument handling (a
    third of its cost; a large file has millions of tokens)."""
    t = str.__new__(Token, value)
    t.type = kind
    t.value = value
    t.start_pos = start
    t.line = line
    t.column = col
    t.end_line = line
    t.end_column = col + len(value)
    t.end_pos = end
    return t


def _too_long(value: str, line: int, col: int) -> None:
    """Raise LimitExceeded at an integer of ``value`` with more than MAX_INT_DIGITS digits."""
    m = _LONG_INTEGER.search(value)
    if m is not None:
        raise LimitExceeded(
            f"the integer {clip(m.group())} has {len(m.group())} digits; "
            f"numbers have at most {MAX_INT_DIGITS}",
            line,
            col + m.start(),
        )


class FastLexer(Lexer):
    """A one-regex lexer for the grammar's terminals, faster than Lark's basic lexer.

    Built from the grammar's own terminal definitions (so ``rule.lark`` stays
    the one source of truth): the ignored terminals, the regex terminals by
    priority and width, the punctuation strings longest first. Keywords are
    strings a NAME also matches; a NAME match is retyped by a dictionary look-up
    of its lower-cased text, so ``ifx`` is a name and ``If`` is the keyword.
    """

    def __init__(self, conf: LexerConf) -> None:
        by_name = {t.name: t for t in conf.terminals}
        ignore = set(conf.ignore)
        regexes = [t for t in conf.terminals if isinstance(t.pattern, PatternRE)]
        strings = [t for t in conf.terminals if isinstance(t.pattern, PatternStr)]
        name_re = re.compile(by_name["NAME"].pattern.to_regexp())
        self.keywords: dict[str, str] = {}
        literals = []
        for t in strings:
            if name_re.fullmatch(t.pattern.value):
                self.keywords[t.pattern.value.lower()] = t.name
            else:
                literals.append(t)
        regexes.sort(key=lambda t: (t.name not in ignore, -t.priority, -t.pattern.max_width))
        literals.sort(key=lambda t: -len(t.pattern.value))
        parts = [f"(?P<{t.name}>{t.pattern.to_regexp()})" for t in [*regexes, *literals]]
        # Leading white space is folded into each match: half the regex calls.
        ws = by_name["WS"].pattern.to_regexp()
        self.master = re.compile(f"(?:{ws})?(?:" + "|".join(parts) + ")")
        self.ignore = frozenset(ignore)
        self.allowed = {t.name for t in conf.terminals} - ignore

    def lex(self, data: str) -> Iterator[Token]:  # type: ignore[override]
        keywords = self.keywords
        ignore = self.ignore
        line = FIRST_LINE.get()
        line_start = 0
        pos = 0
        for m in self.master.finditer(data):
            if m.start() != pos:
                break
            pos = m.end()
            kind = m.lastgroup
            start = m.start(kind)  # type: ignore[arg-type]
            if start != m.start():
                nl = data.count("\n", m.start(), start)
                if nl:
                    line += nl
                    line_start = data.rindex("\n", 0, start) + 1
            if kind in ignore:
                value = m.group(kind)
                nl = value.count("\n")
                if nl:
                    line += nl
                    line_start = start + value.rindex("\n") + 1
                continue
            value = m.group(kind)  # type: ignore[arg-type]
            if kind == "NAME":
                kind = keywords.get(value.lower(), "NAME")
            col = start - line_start + 1
            if len(value) > MAX_INT_DIGITS and kind in _WITH_INTEGERS:
                _too_long(value, line, col)
            yield make_token(kind, value, start, line, col, pos)  # type: ignore[arg-type]
        if pos != len(data):
            raise UnexpectedCharacters(data, pos, line, pos - line_start + 1, allowed=self.allowed)
