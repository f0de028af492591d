"""A Pygments lexer for rule files, to colour them in docs and terminals (``zeigler_rules``)."""

from __future__ import annotations

import re
from typing import ClassVar

from pygments.lexer import RegexLexer, words
from pygments.token import Comment, Keyword, Name, Number, Operator, Punctuation, Text, _TokenType

__all__ = ["RuleLexer"]


class RuleLexer(RegexLexer):
    """Lexer for the zeigler rule language (grammars/rule.lark): keywords case-insensitive."""

    name = "Zeigler rules"
    aliases: ClassVar[list[str]] = ["zeigler-rules", "zeigler_rules", "rule"]
    filenames: ClassVar[list[str]] = ["*.rule"]
    mimetypes: ClassVar[list[str]] = ["text/x-zeigler-rules"]

    tokens: ClassVar[dict[str, list[tuple[str, _TokenType] | tuple[str, _TokenType, str]]]] = {
        "root": [
            (r"\s+", Text.Whitespace),
            (r"#.*?$", Comment.Single),
            (
                words(("species", "task", "sensor", "action", "step", "nothing"), suffix=r"\b"),
                Keyword.Declaration,
            ),
            (words(("if", "then", "and", "is", "strength"), suffix=r"\b"), Keyword),
            (r"[+-]?[0-9]+(\.[0-9]+)?([eE][+-]?[0-9]+)?", Number),
            (r"[A-Za-z_][A-Za-z0-9_]*", Name.Variable),
            (r"\.\.", Operator),
            (r"[()\[\],]", Punctuation),
        ],
    }
    flags = re.IGNORECASE | re.MULTILINE
