"""A well-formed rule read without the LALR parser (private to :mod:`rulelang.parser`).

One regular expression, built from the grammar's own terminals, recognises a
complete rule (conditions and settings one-token ``(name is [v])`` ATOMs or
written out over lines, comments anywhere white space may be) with nothing but
white space and comments after it. Its tokens are then found as the lexer finds
them (the same terminals in the same order) and handed to the same AST builder
(:class:`rulelang.transform.ToAst`) in the order the parser's reductions would,
so the rule, its spans and positions are those a parse gives
(tests/rulelang/test_limits.py compares both on generated files). Anything
else returns None and goes to Lark, which reports the error. This avoids Lark's
per-token loop, most of the cost of reading a large file (docs/language.md §1,
"Limits"). Every quantifier that meets white space or comments is possessive,
so a text that is not a rule fails in time linear in its length.
"""

from __future__ import annotations

import functools
import re
from typing import Any

from lark import Token

from rulelang.limits import MAX_INT_DIGITS, LimitExceeded
from rulelang.syntax import KEYWORDS, _lark
from rulelang.tokens import _WITH_INTEGERS, _too_long, make_token
from rulelang.transform import FILE, RuleItem, ToAst

__all__ = ["fast_rule"]

#: White space and comments (what the lexer ignores), possessive.
_W = r"(?:[ \t\f\r\n]++|#[^\n]*+)*+"
_END = r"(?![A-Za-z0-9_])"
_KEYWORD_TYPES = {kw: kw.upper() for kw in KEYWORDS}


@functools.cache
def _patterns() -> tuple[re.Pattern[str], re.Pattern[str], re.Pattern[str]]:
    """The shape of a whole rule, its tokens one by one, and what may follow it."""
    term = {t.name: t.pattern.to_regexp() for t in _lark().terminals}
    atom, value, flt, integer = term["ATOM"], term["VALUE"], term["FLOAT"], term["INT"]
    keyword = "|".join(sorted(KEYWORDS))
    name = rf"(?!(?i:{keyword}){_END})[A-Za-z_][A-Za-z0-9_]*+"
    # an INT the lexer does not read as the start of a FLOAT
    whole = r"[+-]?[0-9]++(?!\.[0-9]|[eE][+-]?[0-9])"
    val = rf"(?:\[{_W}{whole}(?:{_W}{whole})?{_W}\]|{whole})"
    part = rf"(?:{atom}|\({_W}{name}{_W}(?i:is){_END}{_W}{val}{_W}\))"
    group = rf"\((?:{_W}{part})*+{_W}\)"
    rule = re.compile(
        rf"[ \t]*+(?i:if){_END}{_W}{group}{_W}(?i:then){_END}{_W}{group}"
        rf"(?:{_W}(?i:and){_END}{_W}(?i:then){_END}{_W}{group})*+"
        rf"(?:{_W}(?i:strength){_END}{_W}(?:{flt}|{integer})(?![.0-9A-Za-z_]))?+"
    )
    # the lexer's order: ATOM, VALUE, FLOAT before INT and names, then the punctuation
    token = re.compile(
        rf"{_W}(?:(?P<ATOM>{atom})|(?P<VALUE>{value})|(?P<FLOAT>{flt})|(?P<INT>{integer})"
        rf"|(?P<NAME>[A-Za-z_][A-Za-z0-9_]*)|(?P<LPAR>\()|(?P<RPAR>\))|(?P<LSQB>\[)|(?P<RSQB>\]))"
    )
    return rule, token, re.compile(_W)


def _tokens(text: str, end: int, first_line: int) -> list[Token]:
    """The tokens of ``text[:end]`` (a rule of the shape), lines counted from ``first_line``."""
    out: list[Token] = []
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
        if kind == "NAME":
            kind = _KEYWORD_TYPES.get(value.lower(), "NAME")
        col = start - line_start + 1
        if len(value) > MAX_INT_DIGITS and kind in _WITH_INTEGERS:
            _too_long(value, line, col)
        out.append(make_token(kind, value, start, line, col, m.end()))
    return out


def _build(toks: list[Token]) -> RuleItem:
    """The rule item of a rule's tokens, built as the parser's reductions build it."""
    b = ToAst()
    k = 0

    def take() -> Token:
        nonlocal k
        k += 1
        return toks[k - 1]

    def part(make: Any) -> Any:
        if toks[k].type == "ATOM":
            return make([take()])
        lpar, name, is_ = take(), take(), take()
        v = [take()]
        if v[0].type == "LSQB":
            while v[-1].type != "RSQB":
                v.append(take())
        return make([lpar, name, is_, b.value(v), take()])

    def group(collect: Any, make: Any) -> tuple[Token, Any, Token]:
        lpar = take()
        items = collect([])
        while toks[k].type != "RPAR":
            items = collect([items, part(make)])
        return lpar, items, take()

    def action() -> Any:
        lpar, settings, rpar = group(b.settings, b.setting)
        return b.action([lpar, settings, rpar])

    if_tok = take()
    lpar, conds, rpar = group(b.conditions, b.condition)
    then_tok = take()
    first = action()
    sequels = b.sequels([])
    while k < len(toks) and toks[k].type == "AND":
        and_tok, then2 = take(), take()
        sequels = b.sequels([sequels, b.sequel([and_tok, then2, action()])])
    c: list[Any] = [if_tok, lpar, conds, rpar, then_tok, first, sequels]
    if k < len(toks):
        c.append(b.strength([take(), take()]))
    result: RuleItem = b.rule(c)
    return result


def fast_rule(text: str, file: str, first_line: int) -> RuleItem | None:
    """The one rule ``text`` holds, when it is a well-formed rule with only white space and
    comments after it; None otherwise (also for text past a limit: the parser reports it).

    ``text`` begins at the start of line ``first_line``.
    """
    rule, _, rest = _patterns()
    m = rule.match(text)
    if m is None or rest.fullmatch(text, m.end()) is None:
        return None
    token = FILE.set(file)
    try:
        return _build(_tokens(text, m.end(), first_line))
    except LimitExceeded:
        return None
    finally:
        FILE.reset(token)
