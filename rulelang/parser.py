"""Parser of the rule language: text to the checked AST, and every error of a file (design.md §1).

The grammar (``rulelang/grammars/rule.lark``) and Lark's errors are handled in
:mod:`rulelang.syntax`. Each rule is checked as soon as it is parsed and only the
AST is kept (:class:`_Checker`), so memory follows the rules a file holds, not
the positions of every token in it; errors are held up to
:data:`~rulelang.limits.MAX_ERRORS` per file and the rest counted. :func:`check`
reads a file in pieces that begin at a rule: each piece that fails to parse is
read again rule by rule, so one syntax error costs one rule, not the file.
"""

from __future__ import annotations

import re
from array import array
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rulelang.ast import Rule, RuleSet
from rulelang.errors import ErrorList, RuleSyntaxError, SourceError, ZeiglerError
from rulelang.fastpath import fast_rule
from rulelang.limits import MAX_FILE_BYTES
from rulelang.printer import FileComments
from rulelang.schema import Schema
from rulelang.source import ErrorLog, PendingErrors, SourceText
from rulelang.syntax import (
    GRAMMAR_FILE,
    GRAMMAR_PACKAGE,
    KEYWORDS,
    READABLE,
    _lark,
    _unmapped_rules,
    bare_lark,
    raw_parse,
)
from rulelang.transform import RuleItem, _assemble
from rulelang.validate import SourceMap, _Names, _Reporter, check_header, check_rule

__all__ = [
    "GRAMMAR_FILE",
    "GRAMMAR_PACKAGE",
    "KEYWORDS",
    "READABLE",
    "CheckResult",
    "bare_lark",
    "check",
    "check_text",
    "parse",
    "parse_file",
    "parse_with_comments",
    "read_text",
]

# _lark and _unmapped_rules are re-exported for the parser's tests.
_ = (_lark, _unmapped_rules)


@dataclass(frozen=True, slots=True)
class CheckResult:
    """What :func:`check_text` found in one file.

    Attributes:
        errors: the first errors by position (at most ``MAX_ERRORS``).
        total: how many errors there are in all.
        rules: how many rules parsed (those in a piece with a syntax error do not count).
    """

    errors: tuple[SourceError, ...]
    total: int
    rules: int

    @property
    def not_shown(self) -> int:
        return self.total - len(self.errors)


@dataclass(frozen=True, slots=True)
class _Header:
    """A file's header as its rules are checked against it."""

    rule_set: RuleSet  # the header, no rules
    names: _Names | None  # None: structure only (no schema, or bad declarations)
    lines: tuple[int, ...]


#: The header of a file whose header could not be parsed: rules are checked for structure.
_NO_HEADER = _Header(RuleSet(()), None, ())


class _Checker:
    """A :class:`~rulelang.transform.RuleSink`: checks each rule as it is parsed.

    The header is checked when the first rule comes (or when the parse ends, for a
    piece without rules), unless a piece after the first is parsed with the header
    found before. Errors go to ``log``; the checked rules are kept when ``keep``.
    """

    def __init__(
        self,
        file: str,
        lines: SourceText,
        schema: Schema | None,
        log: PendingErrors,
        *,
        header: _Header | None = None,
        keep: bool = False,
        first_index: int = 0,
    ) -> None:
        self.schema = schema
        self.source = SourceMap(file, lines, ())
        self.reporter = _Reporter(self.source, log)
        self.head = header
        self.keep = keep
        self.index = first_index
        self.count = 0
        self.rules: list[Rule] = []
        self._items: list[Any] = []

    def header(self, items: list[Any]) -> None:
        self._items = items

    def _header(self) -> _Header:
        if self.head is None:
            p = _assemble(self._items)
            rep = _Reporter(
                SourceMap(
                    self.source.file, self.source.lines, (), p.sensors, p.actions, p.problems
                ),
                self.reporter.log,
            )
            names = check_header(p.rule_set, self.schema, rep)
            self.head = _Header(p.rule_set, names, p.header_lines)
        return self.head

    def rule(self, item: RuleItem) -> None:
        head = self._header()
        rule, pos, bad = item
        rep = self.reporter
        for where in bad:
            rep.add(where, "an action sets one value, not an interval")
        checked = check_rule(self.index, rule, pos, head.names, rep)
        self.index += 1
        self.count += 1
        if self.keep:
            self.rules.append(checked)

    def finish(self) -> _Header:
        """The header (checked now if no rule came)."""
        return self._header()


def _raise_log(log: ErrorLog) -> None:
    """Raise the one error, or an ErrorList; nothing when the log is empty."""
    if log.total == 1 and log.kept:
        raise log.kept[0]
    if log.total:
        raise ErrorList(log.kept, log.total)


def _parse_all(text: str, file: str, schema: Schema | None) -> tuple[RuleSet, _Header]:
    """The whole text parsed and checked; raises the first syntax error, else its errors."""
    reader = _Reader(text, file, schema, recover=False)
    reader.run()
    _raise_log(reader.log)
    head = reader.head or _NO_HEADER
    return head.rule_set.with_rules(reader.kept), head


def parse(text: str, *, file: str = "<string>", schema: Schema | None = None) -> RuleSet:
    """Parse rule text into a :class:`RuleSet` (docs/design.md §1).

    Without a schema, checks syntax and structure (see :mod:`rulelang.validate`);
    with one, also names and values against ``schema.for_rule_set(...)``, and
    returns the rules with aliases resolved to canonical names (docs/design.md D2).

    Raises:
        RuleSyntaxError: at the first syntax error (RuleLimitError: past a limit).
        RuleSemanticError: for a single structural or schema error.
        ErrorList: the first errors (at most ``MAX_ERRORS``) and their count, when
            there are several.
    """
    return _parse_all(text, file, schema)[0]


_COMMENT = re.compile(r"#([^\n]*)")


def _comment_text(raw: str) -> str:
    body = raw.rstrip("\r").rstrip()
    return body[1:] if body.startswith(" ") else body


def _comments(text: str, rules: tuple[Rule, ...], header_lines: tuple[int, ...]) -> FileComments:
    """Attach each comment to a place: preamble, the rule below (or around) it, trailer."""
    if "#" not in text:
        return FileComments()
    lines = SourceText(text)
    found = [(lines.line_of(m.start()), _comment_text(m.group(1))) for m in _COMMENT.finditer(text)]
    ranges = [(r.span.line, r.span.end_line) if r.span else (0, 0) for r in rules]
    # Comment-only lines right above the first rule belong to it; earlier ones,
    # and any on or before the last header line, are the file's preamble.
    first_block: set[int] = set()
    if ranges:
        ln = ranges[0][0] - 1
        while ln >= 1 and lines[ln - 1].lstrip().startswith("#"):
            first_block.add(ln)
            ln -= 1
    last_header = max(header_lines, default=0)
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
    rs, head = _parse_all(text, file, schema)
    return rs, _comments(text, rs.rules, head.lines)


# ---------------------------------------------------------------------------
# check(): every error of a file, piece by piece

#: A rule begins on a line whose first word is ``if`` (never inside a valid rule:
#: ``if`` is a keyword and a comment ends with its line).
_RULE_START = re.compile(r"^[ \t]*if(?![A-Za-z0-9_])", re.IGNORECASE | re.MULTILINE)
#: Characters of a run of rules Lark parses at once (a run holds whole rules, at least one).
_PIECE = 1 << 16


def _rule_starts(text: str) -> array[int]:
    """Where each stretch of the text begins: 0, then each line whose first word is ``if``."""
    starts = array("q", [0])
    starts.extend(m.start() for m in _RULE_START.finditer(text) if m.start() > 0)
    return starts


def _at_next_rule(
    e: RuleSyntaxError, message: str, text: str, lines: SourceText, at: int
) -> RuleSyntaxError:
    """``e``, an end of file where the next rule begins (offset ``at``), moved there."""
    line = lines.line_of(at)
    col = at - (text.rfind("\n", 0, at) + 1) + 1
    return RuleSyntaxError.at_excerpt(
        message, lines.excerpt(line, col), file=e.file, line=line, column=col, expected=e.expected
    )


class _Reader:
    """Reads a file stretch by stretch (from one line starting with ``if`` to the next).

    A stretch that holds one rule of the common shape is built directly
    (:func:`rulelang.fastpath.fast_rule`); runs of other stretches go to Lark,
    the first (the header) with the grammar's ``start``, the others with
    ``rules_part``. In a valid file every stretch boundary is a rule boundary, so
    this reads what one parse of the whole text reads. With ``recover`` (check), a
    run with a syntax error is read again stretch by stretch and each failing
    stretch reported; without, the first syntax error is raised, as one parse of
    the whole text reports it.
    """

    def __init__(self, text: str, file: str, schema: Schema | None, *, recover: bool) -> None:
        self.text = text
        self.file = file
        self.schema = schema
        self.recover = recover
        self.lines = SourceText(text)
        self.log = ErrorLog()
        self.head: _Header | None = None  # known after the first run
        self.rules = 0
        self.kept: list[Rule] = []
        self._fast: tuple[_Checker, PendingErrors] | None = None
        self._starts = _rule_starts(text)

    def _end(self, k: int) -> int:
        return self._starts[k] if k < len(self._starts) else len(self.text)

    def _checker(self) -> tuple[_Checker, PendingErrors]:
        pending = self.log.pending()
        checker = _Checker(
            self.file,
            self.lines,
            self.schema,
            pending,
            header=self.head,
            keep=not self.recover,
            first_index=self.rules,
        )
        return checker, pending

    def _keep(self, checker: _Checker, pending: PendingErrors) -> None:
        self.head = checker.finish()
        self.log.commit(pending)
        self.rules += checker.count
        self.kept.extend(checker.rules)

    def _flush_fast(self) -> None:
        if self._fast is not None:
            self._keep(*self._fast)
            self._fast = None

    def _fast_item(self, k: int) -> RuleItem | None:
        a = self._starts[k]
        return fast_rule(self.text[a : self._end(k + 1)], self.file, self.lines.line_of(a))

    def _take(self, item: RuleItem) -> None:
        if self._fast is None:
            self._fast = self._checker()
        self._fast[0].rule(item)

    def _parse(self, a: int, b: int) -> tuple[_Checker, PendingErrors]:
        """Parse and check ``text[a:b]``; raises its syntax error (nothing of it kept)."""
        checker, pending = self._checker()
        raw_parse(
            self.text[a:b],
            self.file,
            "start" if a == 0 else "rules_part",
            first_line=self.lines.line_of(a),
            lines=self.lines,
            sink=checker,
        )
        return checker, pending

    def _run(self, i: int, j: int) -> None:
        """Stretches ``i`` to ``j - 1`` through Lark."""
        self._flush_fast()
        a, b = self._starts[i], self._end(j)
        try:
            self._keep(*self._parse(a, b))
            return
        except RuleSyntaxError as e:
            if not self.recover:
                if e.message == "unexpected end of file" and b < len(self.text):
                    # what one parse of the whole text says: the next rule's keyword
                    start = _RULE_START.match(self.text, b)
                    spelling = start.group().lstrip(" \t") if start else "if"
                    raise _at_next_rule(
                        e, f"unexpected keyword {spelling!r}", self.text, self.lines, b
                    ) from None
                raise
            if j - i == 1:
                self._failed(a, b, e)
                return
        for k in range(i, j):
            a, b = self._starts[k], self._end(k + 1)
            try:
                self._keep(*self._parse(a, b))
            except RuleSyntaxError as e:
                self._failed(a, b, e)

    def _failed(self, a: int, b: int, err: RuleSyntaxError) -> None:
        """The syntax error of ``text[a:b]``; none of its rules count."""
        if a == 0:  # the header cannot be trusted: check the rules for structure only
            self.head = _NO_HEADER
        if err.message == "unexpected end of file" and b < len(self.text):
            err = _at_next_rule(
                err,
                "unexpected keyword 'if': the rule above is incomplete",
                self.text,
                self.lines,
                b,
            )
        self.log.add(err)

    def run(self) -> None:
        n = len(self._starts)
        i = 0
        while i < n:
            if i > 0:
                item = self._fast_item(i)
                if item is not None:
                    self._take(item)
                    i += 1
                    continue
            j, after = i + 1, None
            while j < n and self._starts[j] - self._starts[i] < _PIECE:
                after = self._fast_item(j)
                if after is not None:
                    break
                j += 1
            self._run(i, j)
            if after is not None:
                self._take(after)
                j += 1
            i = j
        self._flush_fast()


def check_text(text: str, *, file: str = "<string>", schema: Schema | None = None) -> CheckResult:
    """Every error in ``text`` (the first ``MAX_ERRORS`` by position, and their count), and
    the number of rules.

    Syntax errors are recovered from at the next rule (a line whose first word is
    ``if``); the rules that parse are checked for structure and, when the header
    parsed, against the schema. Time and memory grow with the text's length
    alone (docs/language.md §1, "Limits").
    """
    reader = _Reader(text, file, schema, recover=True)
    reader.run()
    return CheckResult(tuple(reader.log.kept), reader.log.total, reader.rules)


def check(text: str, *, file: str = "<string>", schema: Schema | None = None) -> list[SourceError]:
    """Every error in ``text`` (at most ``MAX_ERRORS``, by position; :func:`check_text`
    also counts the rest). Returns an empty list for a valid file."""
    return list(check_text(text, file=file, schema=schema).errors)


def read_text(path: str | Path) -> str:
    """The text of a rule file; a problem reading it is a :class:`ZeiglerError` naming the file.

    At most :data:`~rulelang.limits.MAX_FILE_BYTES` are read (a device or a pipe
    that never ends is refused too).
    """
    p = Path(path)
    try:
        with open(p, "rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise ZeiglerError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise ZeiglerError(f"{p}: is a directory, not a rule file") from None
    except PermissionError:
        raise ZeiglerError(f"{p}: permission denied") from None
    except OSError as e:
        raise ZeiglerError(f"{p}: cannot read: {e.strerror or e}") from None
    if len(data) > MAX_FILE_BYTES:
        raise ZeiglerError(
            f"{p}: larger than {MAX_FILE_BYTES // 2**20} MB, the most a rule file may hold"
        )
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
