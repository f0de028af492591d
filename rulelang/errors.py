"""The project's error root and positioned source errors (STYLE §3).

Every error the toolkit raises on purpose derives from :class:`ZeiglerError`
(re-exported by all three packages' error modules). Errors about a place in a
file carry ``file:line:col``, the source line with a caret, and what was
expected, and show themselves in one consistent form.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

__all__ = [
    "ErrorList",
    "RuleSemanticError",
    "RuleSyntaxError",
    "SourceError",
    "ZeiglerError",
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
    ) -> None:
        super().__init__(message)
        self.file = file
        self.line = line
        self.column = column
        self.source_line = source_line
        self.expected = tuple(expected)
        self.hint = hint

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
            out.append("    " + " " * max(self.column - 1, 0) + "^")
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


class RuleSemanticError(SourceError):
    """Raised when a well-formed rule breaks the schema (unknown name, off-grid value, …)."""


class ErrorList(ZeiglerError):
    """Raised with every error found in one file, when there is more than one to report."""

    def __init__(self, errors: Sequence[SourceError]) -> None:
        self.errors = tuple(errors)
        super().__init__("\n".join(str(e) for e in self.errors))

    def __reduce__(self) -> tuple[object, ...]:
        return (type(self), (self.errors,))

    def format(self) -> str:
        return "\n".join(e.format() for e in self.errors)
