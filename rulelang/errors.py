"""The project's error root and positioned source errors.

Every error the toolkit raises on purpose derives from :class:`ZeiglerError`
(``zeigler``'s command line reports each as a message and exit status 2). Errors
about a place in a file carry ``file:line:col``, the source line with a caret,
and what was expected, and show themselves in one consistent form.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Self

if TYPE_CHECKING:
    from rulelang.ast import Span

__all__ = [
    "SHOWN_NAME",
    "SHOWN_WIDTH",
    "ErrorList",
    "InternalError",
    "RuleLimitError",
    "RuleSemanticError",
    "RuleSyntaxError",
    "SourceError",
    "ZeiglerError",
    "clip",
    "excerpt",
    "more_errors",
]


class ZeiglerError(Exception):
    """Raised for any error the toolkit reports to its user (the project's one root).

    ``exit_code`` is what the command line exits with when this reaches it.
    """

    exit_code: int = 2

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message

    def format(self) -> str:
        """The text shown to the user."""
        return self.message


class InternalError(RuntimeError):
    """Raised when the toolkit itself is broken (e.g. its grammar cannot be loaded).

    Never about the user's input, so deliberately not a :class:`ZeiglerError`: no
    handler of user errors can report it as a problem in a file. The command line
    says so and exits with :attr:`exit_code`.
    """

    #: EX_SOFTWARE of sysexits(3): an internal software error.
    exit_code: int = 70


class SourceError(ZeiglerError):
    """Raised for a problem at a position in a source file."""

    def __init__(
        self,
        message: str,
        *,
        file: str,
        line: int,
        column: int,
        source_line: str | None = None,
        expected: Sequence[str] = (),
        hint: str | None = None,
        caret: int | None = None,
    ) -> None:
        super().__init__(message)
        self.file = file
        self.line = line
        self.column = column
        if source_line is not None and caret is None:
            source_line, caret = excerpt(source_line, 0, len(source_line), column)
        #: The source line, or for a long one the part around the column (cut ends
        #: marked ``…``); ``caret`` is the 1-based place of the caret in it.
        self.source_line = source_line
        self.caret = column if caret is None else caret
        self.expected = tuple(expected)
        self.hint = hint

    @classmethod
    def at_excerpt(
        cls,
        message: str,
        shown: tuple[str, int] | None,
        *,
        file: str,
        line: int,
        column: int,
        expected: Sequence[str] = (),
        hint: str | None = None,
    ) -> Self:
        """The error at ``line``:``column`` shown with ``shown``, that line's excerpt and the
        caret's column in it (:func:`excerpt`; None: the text has no such line)."""
        return cls(
            message,
            file=file,
            line=line,
            column=column,
            source_line=shown[0] if shown else None,
            caret=shown[1] if shown else None,
            expected=expected,
            hint=hint,
        )

    @classmethod
    def at_span(cls, message: str, span: Span | None, *, hint: str | None = None) -> Self:
        """The error at the start of ``span``; with none (a rule built in code), at
        ``<rules>:0:0``."""
        return cls(
            message,
            file=span.file if span else "<rules>",
            line=span.line if span else 0,
            column=span.column if span else 0,
            hint=hint,
        )

    def __reduce__(self) -> tuple[object, ...]:
        # Keyword-only arguments: rebuild through a helper so the error crosses process boundaries.
        return (
            _rebuild_source_error,
            (
                type(self),
                self.message,
                {
                    "file": self.file,
                    "line": self.line,
                    "column": self.column,
                    "source_line": self.source_line,
                    "expected": self.expected,
                    "hint": self.hint,
                    "caret": self.caret,
                },
            ),
        )

    @property
    def location(self) -> str:
        return f"{self.file}:{self.line}:{self.column}"

    def __str__(self) -> str:
        return f"{self.location}: {self.message}"

    def format(self) -> str:
        out = [f"{self.location}: {self.message}"]
        if self.source_line is not None:
            text = self.source_line.rstrip("\r\n").expandtabs(1)
            out.append(f"    {text}")
            out.append("    " + " " * max(self.caret - 1, 0) + "^")
        if self.expected:
            out.append("  expected: " + ", ".join(self.expected))
        if self.hint:
            out.append(f"  hint: {self.hint}")
        return "\n".join(out)


def _rebuild_source_error(
    cls: type[SourceError], message: str, fields: dict[str, Any]
) -> SourceError:
    return cls(message, **fields)


class RuleSyntaxError(SourceError):
    """Raised when rule text does not follow the grammar."""


class RuleLimitError(RuleSyntaxError):
    """Raised when rule text exceeds one of the language's size limits (:mod:`rulelang.limits`)."""


class RuleSemanticError(SourceError):
    """Raised when a well-formed rule breaks the schema (unknown name, off-grid value, …)."""


class ErrorList(ZeiglerError):
    """Raised with the errors found in one file, when there is more than one to report.

    ``errors`` are the first :data:`~rulelang.limits.MAX_ERRORS` by position at most;
    ``total`` counts them all.
    """

    def __init__(self, errors: Sequence[SourceError], total: int | None = None) -> None:
        self.errors = tuple(errors)
        self.total = len(self.errors) if total is None else max(total, len(self.errors))
        super().__init__("\n".join(str(e) for e in self.errors))

    def __reduce__(self) -> tuple[object, ...]:
        return (type(self), (self.errors, self.total))

    @property
    def not_shown(self) -> int:
        """Errors counted but not held (past the first ``MAX_ERRORS``)."""
        return self.total - len(self.errors)

    def format(self) -> str:
        out = [e.format() for e in self.errors]
        if self.not_shown:
            out.append(more_errors(self.errors[-1].file, self.not_shown))
        return "\n".join(out)


def more_errors(file: str, n: int) -> str:
    """The line that stands for ``n`` errors of ``file`` not shown."""
    return f"{file}: {n} more error{'' if n == 1 else 's'} not shown"


#: Characters of a long source line shown around an error's column.
SHOWN_WIDTH = 100
#: Characters of a name or number quoted in a message.
SHOWN_NAME = 40


def clip(text: str, width: int = SHOWN_NAME) -> str:
    """``text`` for a message: at most ``width`` characters, a cut end marked ``…``."""
    return text if len(text) <= width else text[: width - 1] + "…"


def excerpt(text: str, start: int, end: int, column: int) -> tuple[str, int]:
    """The line ``text[start:end]`` as shown under an error at 1-based ``column``.

    A line longer than :data:`SHOWN_WIDTH` (plus a little slack) is cut to that
    many characters around the column, each cut end marked ``…``; only that part
    of ``text`` is copied. Returns the shown text and the caret's 1-based column in it.
    """
    if end - start <= SHOWN_WIDTH + SHOWN_WIDTH // 5:
        return text[start:end], column
    at = start + max(column - 1, 0)
    a = max(start, min(at - SHOWN_WIDTH // 2, end - SHOWN_WIDTH))
    b = min(end, a + SHOWN_WIDTH)
    head = "…" if a > start else ""
    tail = "…" if b < end else ""
    return head + text[a:b] + tail, at - a + 1 + len(head)
