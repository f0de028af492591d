"""The rule language's size limits (docs/language.md §1, "Limits").

They bound what one rule, one header and one number may hold, so that checking
any file takes time and memory in proportion to its size, whatever it holds: a
file of up to 50 MB is checked in well under a minute and 1 GB. Each is far above
what a rule file for the robot (14 sensors, 2 actions) or a hand-written
domain needs.
"""

from __future__ import annotations

__all__ = [
    "MAX_ACTION_VALUES",
    "MAX_CONDITIONS",
    "MAX_DOMAIN_VALUES",
    "MAX_ERRORS",
    "MAX_FILE_BYTES",
    "MAX_HEADER_ITEMS",
    "MAX_INT_DIGITS",
    "MAX_SETTINGS",
    "MAX_STEPS",
    "LimitExceeded",
]

#: Digits of an integer (a value, a bound, a step): 18 fit a 64-bit integer.
MAX_INT_DIGITS = 18
#: Conditions of one rule.
MAX_CONDITIONS = 1000
#: Settings of one action (one step of a sequence).
MAX_SETTINGS = 1000
#: Steps (actions) of one rule's sequence.
MAX_STEPS = 1000
#: Header lines of a file (``species``, ``task``, ``sensor``, ``action``).
MAX_HEADER_ITEMS = 10_000
#: Values listed by one ``action`` declaration.
MAX_ACTION_VALUES = 1000
#: Values of one declared sensor's domain (``sensor s 0..1000000`` has 1000001).
MAX_DOMAIN_VALUES = 1_000_000
#: Errors reported per file; the rest are counted.
MAX_ERRORS = 100
#: Bytes of a rule file (or a table) read at most.
MAX_FILE_BYTES = 100 * 2**20


class LimitExceeded(Exception):
    """Raised inside the parser (by the lexer or the AST builder) when text exceeds a limit.

    Private to the parser, which turns it into a positioned
    :class:`~rulelang.errors.RuleSyntaxError` (the parse cannot go on).
    """

    def __init__(self, message: str, line: int, column: int, hint: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.line = line
        self.column = column
        self.hint = hint
