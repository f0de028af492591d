"""A rule of the common shape, read without the LALR parser (private to :mod:`rulelang.parser`).

Most rules are written as the printer writes them: every condition and setting a
one-token ``(name is [v])`` (the grammar's ATOM), white space between the parts,
comments only after the rule. One regular expression, built from the grammar's
own terminals, recognises such a rule with nothing but white space and comments
after it; its tokens are then handed to the same AST builder
(:class:`rulelang.transform.ToAst`) in the order the parser would, so the rule,
its spans and positions are those a parse gives (tests/rulelang/test_fastpath.py).
Any other text returns None and goes to Lark. This avoids Lark's per-token loop,
most of the cost of reading a large file (docs/language.md §1, "Limits").
"""

from __future__ import annotations

import functools
import re
from typing import Any, NamedTuple

from rulelang.limits import MAX_INT_DIGITS, LimitExceeded
from rulelang.syntax import _lark
from rulelang.tokens import _WITH_INTEGERS, _too_long
from rulelang.transform import FILE, RuleItem, ToAst

__all__ = ["fast_rule"]

_WS = r"[ \t\f\r\n]*"
_END = r"(?![A-Za-z0-9_])"
_COMMENT = re.compile(r"#[^\n]*")


@functools.cache
def _patterns() -> tuple[re.Pattern[str], re.Pattern[str]]:
    """The shape of a whole rule, and its tokens one by one (from the grammar's terminals)."""
    term = {t.name: t.pattern.to_regexp() for t in _lark().terminals}
    atom, number = term["ATOM"], f"(?:{term['FLOAT']}|{term['INT']})"
    action = rf"\((?:{_WS}{atom})*{_WS}\)"
    rule = re.compile(
        rf"[ \t]*(?i:if){_END}{_WS}\((?:{_WS}{atom})*{_WS}\){_WS}(?i:then){_END}{_WS}{action}"
        rf"(?:{_WS}(?i:and){_END}{_WS}(?i:then){_END}{_WS}{action})*"
        rf"(?:{_WS}(?i:strength){_END}{_WS}{number}(?![.0-9A-Za-z_]))?"
    )
    # Tried in the lexer's order: an ATOM before a "(", a word before a number.
    token = re.compile(
        rf"{_WS}(?:(?P<ATOM>{atom})|(?P<LPAR>\()|(?P<RPAR>\))|(?P<WORD>[A-Za-z_][A-Za-z0-9_]*)"
        rf"|(?P<NUM>{number}))"
    )
    return rule, token


_KEYWORD = {"if": "IF", "then": "THEN", "and": "AND", "strength": "STRENGTH"}


class _Tok(NamedTuple):
    """A token as the AST builder reads one (a Lark ``Token`` costs ten times as much to make)."""

    type: str
    value: str
    line: int
    column: int
    end_line: int
    end_column: int


def _tokens(text: str, end: int, first_line: int) -> list[_Tok]:
    """The tokens of ``text[:end]`` (a rule of the shape), lines counted from ``first_line``."""
    out: list[_Tok] = []
    line, line_start = first_line, 0
    newline = text.find("\n", 0, end)
    for m in _patterns()[1].finditer(text, 0, end):
        kind = m.lastgroup or ""
        start = m.start(kind)
        while 0 <= newline < start:
            line += 1
            line_start = newline + 1
            newline = text.find("\n", line_start, end)
        value = m.group(kind)
        if kind == "WORD":
            kind = _KEYWORD[value.lower()]
        elif kind == "NUM":
            kind = "FLOAT" if any(ch in value for ch in ".eE") else "INT"
        col = start - line_start + 1
        if len(value) > MAX_INT_DIGITS and kind in _WITH_INTEGERS:
            _too_long(value, line, col)
        out.append(_Tok(kind, value, line, col, line, col + len(value)))
    return out


def _build(toks: list[_Tok]) -> RuleItem:
    """The rule item of a rule's tokens, built as the parser's reductions build it."""
    b = ToAst()
    k = 0

    def group(collect: Any, part: Any) -> tuple[Any, _Tok, _Tok]:
        nonlocal k
        lpar = toks[k]
        k += 1
        items = collect([])
        while toks[k].type == "ATOM":
            items = collect([items, part([toks[k]])])
            k += 1
        rpar = toks[k]
        k += 1
        return items, lpar, rpar

    if_tok = toks[0]
    k = 1
    conds, lpar, rpar = group(b.conditions, b.condition)
    then_tok = toks[k]
    k += 1
    settings, a_lpar, a_rpar = group(b.settings, b.setting)
    first = b.action([a_lpar, settings, a_rpar])
    sequels = b.sequels([])
    while k < len(toks) and toks[k].type == "AND":
        and_tok, then2 = toks[k], toks[k + 1]
        k += 2
        settings, a_lpar, a_rpar = group(b.settings, b.setting)
        step = b.sequel([and_tok, then2, b.action([a_lpar, settings, a_rpar])])
        sequels = b.sequels([sequels, step])
    c: list[Any] = [if_tok, lpar, conds, rpar, then_tok, first, sequels]
    if k < len(toks):
        num = toks[k + 1]
        c.append((float(num.value), num))  # what ToAst.strength makes of a Lark token
    result: RuleItem = b.rule(c)
    return result


def fast_rule(text: str, file: str, first_line: int) -> RuleItem | None:
    """The one rule ``text`` holds, when it has the common shape and only white space and
    comments after it; None otherwise (also for text past a limit: the parser reports it).

    ``text`` begins at the start of line ``first_line``.
    """
    m = _patterns()[0].match(text)
    if m is None:
        return None
    rest = text[m.end() :]
    if rest.strip(" \t\f\r\n") and _COMMENT.sub("", rest).strip(" \t\f\r\n"):
        return None
    token = FILE.set(file)
    try:
        return _build(_tokens(text, m.end(), first_line))
    except LimitExceeded:
        return None
    finally:
        FILE.reset(token)
