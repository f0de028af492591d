"""The rule history: every accepted best-so-far set with its performance (design.md §5, D10)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from rulelang.ast import Rule
from zeigler.master import rule_from_json, rule_to_json
from zeigler.rundir import Fragment, canonical

__all__ = ["HistoryEntry", "RuleHistory"]


@dataclass(frozen=True, slots=True)
class HistoryEntry:
    """One best-so-far rule set.

    Attributes:
        generation: the generation it ran in.
        cr: its training CR (mean C_p over the generation's problems).
        rules: the rules with the strengths they actually ran with (docs/design.md D10).
        retest_cr: its CR on the fresh re-test problems it was accepted on.
        rule_ids: master ids of ``rules`` (same order).
    """

    generation: int
    cr: float
    rules: tuple[Rule, ...]
    retest_cr: float
    rule_ids: tuple[int, ...] = ()

    def to_json(self) -> dict[str, Any]:
        return {
            "generation": self.generation,
            "cr": float(self.cr),
            "retest_cr": float(self.retest_cr),
            "rule_ids": list(self.rule_ids),
            "rules": [rule_to_json(r) for r in self.rules],
        }

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> HistoryEntry:
        return cls(
            int(d["generation"]),
            float(d["cr"]),
            tuple(rule_from_json(r) for r in d["rules"]),
            float(d["retest_cr"]),
            tuple(int(i) for i in d.get("rule_ids", ())),
        )


class RuleHistory:
    """The list of best-so-far rule sets, oldest first."""

    def __init__(self, entries: tuple[HistoryEntry, ...] = ()) -> None:
        self._entries: list[HistoryEntry] = list(entries)
        self._json: list[dict[str, Any]] = []  # to_json() of the entries so far (immutable)
        self._texts: list[str] = []  # their canonical JSON texts

    def append(self, entry: HistoryEntry) -> None:
        self._entries.append(entry)

    @property
    def entries(self) -> tuple[HistoryEntry, ...]:
        return tuple(self._entries)

    @property
    def best(self) -> HistoryEntry | None:
        """The latest (= current best-so-far) entry."""
        return self._entries[-1] if self._entries else None

    def __len__(self) -> int:
        return len(self._entries)

    def __iter__(self) -> Iterator[HistoryEntry]:
        return iter(self._entries)

    def to_json(self) -> list[dict[str, Any]]:
        """Every entry as JSON (entries never change, so each is encoded once)."""
        self._json.extend(e.to_json() for e in self._entries[len(self._json) :])
        return list(self._json)

    def to_json_fragment(self) -> Fragment:
        """:meth:`to_json` as ready JSON text, each entry's text made once."""
        self.to_json()
        self._texts.extend(canonical(d) for d in self._json[len(self._texts) :])
        return Fragment("[" + ",".join(self._texts) + "]")

    @classmethod
    def from_json(cls, d: list[dict[str, Any]]) -> RuleHistory:
        return cls(tuple(HistoryEntry.from_json(x) for x in d))
