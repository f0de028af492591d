"""A source text's lines by number, and the bounded log of a file's errors.

:class:`SourceText` finds lines without splitting the text (a 50 MB file stays one
string; the line index is built only when an error needs a line).
:class:`ErrorLog` holds the first :data:`~rulelang.limits.MAX_ERRORS` errors of a
file by position and counts the rest (docs/language.md §4.1).
"""

from __future__ import annotations

import bisect
import heapq
import re
from array import array
from collections.abc import Iterator, Sequence
from typing import overload

from rulelang.errors import SourceError, excerpt
from rulelang.limits import MAX_ERRORS

__all__ = ["ErrorLog", "PendingErrors", "SourceText"]

_NEWLINE = re.compile("\n")


class SourceText(Sequence[str]):
    """The lines of ``text`` (split at ``\\n``, a trailing ``\\r`` dropped), 0-based as a
    sequence; :meth:`excerpt` gives a line by 1-based number as an error shows it."""

    def __init__(self, text: str) -> None:
        self.text = text
        self._starts: array[int] | None = None

    def _index(self) -> array[int]:
        if self._starts is None:
            starts = array("q", [0])
            starts.extend(m.end() for m in _NEWLINE.finditer(self.text))
            self._starts = starts
        return self._starts

    def _bounds(self, i: int) -> tuple[int, int]:
        starts = self._index()
        a = starts[i]
        b = starts[i + 1] - 1 if i + 1 < len(starts) else len(self.text)
        if b > a and self.text[b - 1] == "\r":
            b -= 1
        return a, b

    def __len__(self) -> int:
        return len(self._index())

    @overload
    def __getitem__(self, i: int) -> str: ...

    @overload
    def __getitem__(self, i: slice) -> Sequence[str]: ...

    def __getitem__(self, i: int | slice) -> str | Sequence[str]:
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        n = len(self)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(i)
        a, b = self._bounds(i)
        return self.text[a:b]

    def __iter__(self) -> Iterator[str]:
        for i in range(len(self)):
            yield self[i]

    def line_of(self, pos: int) -> int:
        """The 1-based number of the line holding character ``pos``."""
        return bisect.bisect_right(self._index(), pos)

    def excerpt(self, line: int, column: int) -> tuple[str, int] | None:
        """Line ``line`` (1-based) around ``column``, and the caret's column in it
        (:func:`rulelang.errors.excerpt`); None for a line the text does not have."""
        if not 1 <= line <= len(self):
            return None
        a, b = self._bounds(line - 1)
        return excerpt(self.text, a, b, column)


def line_excerpt(lines: Sequence[str], line: int, column: int) -> tuple[str, int] | None:
    """:meth:`SourceText.excerpt` for any sequence of lines."""
    if isinstance(lines, SourceText):
        return lines.excerpt(line, column)
    if not 1 <= line <= len(lines):
        return None
    text = lines[line - 1]
    return excerpt(text, 0, len(text), column)


class PendingErrors:
    """Errors of one piece of a file, held until the piece is known to count.

    Holds at most ``room`` errors, the first by position (line, column, then the
    order they came in); every error offered is counted. :meth:`wants` says
    whether an error at a position would be held, so that one that would not is
    only counted and never built.
    """

    def __init__(self, room: int) -> None:
        self.room = max(room, 0)
        self.total = 0
        self._seq = 0
        self._heap: list[tuple[int, int, int, SourceError]] = []  # keys negated: a max-heap

    @property
    def full(self) -> bool:
        """No error is held any more (the file's first ``MAX_ERRORS`` are found already)."""
        return self.room == 0

    def wants(self, line: int, column: int) -> bool:
        if len(self._heap) < self.room:
            return True
        if not self._heap:
            return False
        worst = self._heap[0]
        return (line, column) < (-worst[0], -worst[1])

    def count(self) -> None:
        """Count an error that is not held."""
        self.total += 1

    def add(self, err: SourceError) -> None:
        self.total += 1
        if not self.wants(err.line, err.column):
            return
        self._seq += 1
        item = (-err.line, -err.column, -self._seq, err)
        if len(self._heap) < self.room:
            heapq.heappush(self._heap, item)
        else:
            heapq.heapreplace(self._heap, item)

    def errors(self) -> list[SourceError]:
        """The errors held, by position."""
        return [e for *_, e in sorted(self._heap, key=lambda t: (-t[0], -t[1], -t[2]))]


class ErrorLog:
    """The first ``cap`` errors of a file by position, and how many there are in all.

    Pieces of the file are checked in order into :meth:`pending` holders and
    :meth:`commit`-ted, so every committed error comes after the ones already held.
    """

    def __init__(self, cap: int = MAX_ERRORS) -> None:
        self.cap = cap
        self.kept: list[SourceError] = []
        self.total = 0

    def pending(self) -> PendingErrors:
        return PendingErrors(self.cap - len(self.kept))

    def commit(self, pending: PendingErrors) -> None:
        self.kept.extend(pending.errors())
        self.total += pending.total

    def add(self, err: SourceError) -> None:
        p = self.pending()
        p.add(err)
        self.commit(p)
