"""Edits of a decision list: the candidates of the racing learner (docs/design.md, "Racing").

A rule set in the racing model is a *decision list*: its rules in firing order, the
first matching rule fires (strengths are assigned by position, :func:`ranked`, so that
the engine's highest-strength-first resolution fires them in that order). A candidate
is the incumbent plus one edit: a rule replaced, inserted, deleted or moved, a group
of rules inserted, or a whole other rule set. Edits are values; :func:`apply_edit`
returns the new list and never changes the old one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from rulelang.ast import Rule

__all__ = [
    "STRENGTH_DECIMALS",
    "Delete",
    "Edit",
    "Insert",
    "InsertGroup",
    "Move",
    "Rebase",
    "Replace",
    "apply_edit",
    "describe_edit",
    "ranked",
]

#: Decimals of a position strength (10^4 distinct values: lists of up to 10^4 rules).
STRENGTH_DECIMALS = 4


def ranked(rules: Sequence[Rule]) -> tuple[Rule, ...]:
    """``rules`` with strengths ``1 - k/n`` by position ``k`` (first fires first)."""
    n = len(rules)
    return tuple(
        r.with_strength(round(1.0 - k / n, STRENGTH_DECIMALS)) for k, r in enumerate(rules)
    )


@dataclass(frozen=True, slots=True)
class Replace:
    """Rule ``index`` becomes ``rule`` (same position)."""

    index: int
    rule: Rule


@dataclass(frozen=True, slots=True)
class Insert:
    """``rule`` goes in at position ``index`` (0: first); the rules from there move down."""

    index: int
    rule: Rule


@dataclass(frozen=True, slots=True)
class InsertGroup:
    """``rules`` go in, in order, at position ``index`` (several rules that act together)."""

    index: int
    rules: tuple[Rule, ...]


@dataclass(frozen=True, slots=True)
class Delete:
    """Rule ``index`` is removed."""

    index: int


@dataclass(frozen=True, slots=True)
class Move:
    """Rule ``index`` moves to just before the rule now at ``before`` (``n``: the end)."""

    index: int
    before: int

    def __post_init__(self) -> None:
        if self.before in (self.index, self.index + 1):
            raise ValueError("a move must change the rule's position")


@dataclass(frozen=True, slots=True)
class Rebase:
    """The whole list becomes ``rules`` (e.g. a fresh merge of the species)."""

    rules: tuple[Rule, ...]
    label: str = "rebase"


Edit = Replace | Insert | InsertGroup | Delete | Move | Rebase


def _check(rules: Sequence[Rule], i: int, *, end: bool = False) -> None:
    hi = len(rules) + (1 if end else 0)
    if not 0 <= i < hi:
        raise IndexError(f"rule position {i} outside 0..{hi - 1}")


def apply_edit(rules: Sequence[Rule], edit: Edit) -> tuple[Rule, ...]:
    """The decision list after ``edit``, strengths re-assigned by position (:func:`ranked`)."""
    out = list(rules)
    if isinstance(edit, Replace):
        _check(out, edit.index)
        out[edit.index] = edit.rule
    elif isinstance(edit, Insert):
        _check(out, edit.index, end=True)
        out.insert(edit.index, edit.rule)
    elif isinstance(edit, InsertGroup):
        _check(out, edit.index, end=True)
        out[edit.index : edit.index] = list(edit.rules)
    elif isinstance(edit, Delete):
        _check(out, edit.index)
        del out[edit.index]
    elif isinstance(edit, Move):
        _check(out, edit.index)
        _check(out, edit.before, end=True)
        rule = out[edit.index]
        at = edit.before if edit.before < edit.index else edit.before - 1
        del out[edit.index]
        out.insert(at, rule)
    elif isinstance(edit, Rebase):
        out = list(edit.rules)
    else:  # pragma: no cover - the union is closed
        raise TypeError(f"not an edit: {edit!r}")
    return ranked(out)


def describe_edit(edit: Edit) -> str:
    """A one-line description for the run's history (positions are 1-based, as in a file)."""
    if isinstance(edit, Replace):
        return f"rule {edit.index + 1} changed"
    if isinstance(edit, Insert):
        return f"new rule at {edit.index + 1}"
    if isinstance(edit, InsertGroup):
        return f"{len(edit.rules)} new rules at {edit.index + 1}"
    if isinstance(edit, Delete):
        return f"rule {edit.index + 1} deleted"
    if isinstance(edit, Move):
        return f"rule {edit.index + 1} moved before rule {edit.before + 1}"
    return f"{edit.label} ({len(edit.rules)} rules)"
