"""Immutable AST of the rule language (docs/design.md §1): rule sets, rules, conditions, actions.

Every node is a frozen, slotted dataclass. Source positions live in a ``span``
field that takes no part in equality, so two rules that say the same thing are
equal whatever file they came from. Conditions are kept in a canonical order
(natural sort of the sensor name: ``asonar_2`` before ``asonar_10``) and the
settings inside one action in natural order of the variable name, so the order a
person wrote them in does not matter either.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TypeVar

__all__ = [
    "Action",
    "ActionDecl",
    "Condition",
    "Header",
    "Rule",
    "RuleSet",
    "SensorDecl",
    "Setting",
    "Span",
    "conjoin_conditions",
    "natural_key",
]

_DIGITS = re.compile(r"(\d+)")


@lru_cache(maxsize=4096)
def natural_key(name: str) -> tuple[str | int, ...]:
    """Sort key that orders ``asonar_2`` before ``asonar_10`` (cached: every rule made
    sorts its conditions by it, and a schema has few names)."""
    return tuple(int(p) if p.isdigit() else p for p in _DIGITS.split(name))


_T = TypeVar("_T")


def _restore(cls: type[_T], *values: object) -> _T:
    """Unpickle a frozen AST value from its fields in order, as they were (already
    normalised: ``__post_init__``'s sorting is not run again)."""
    obj = object.__new__(cls)
    for name, value in zip(cls.__slots__, values, strict=True):  # type: ignore[attr-defined]
        object.__setattr__(obj, name, value)
    return obj


@dataclass(frozen=True, slots=True)
class Span:
    """A region of a source file: 1-based line and column of its start and end."""

    file: str
    line: int
    column: int
    end_line: int
    end_column: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.column}"


@dataclass(frozen=True, slots=True)
class Condition:
    """``(sensor is [lo hi])``: holds when ``lo <= reading <= hi`` (docs/design.md §1)."""

    sensor: str
    lo: int
    hi: int
    span: Span | None = field(default=None, compare=False, repr=False)

    def matches(self, value: int) -> bool:
        return self.lo <= value <= self.hi

    def __reduce__(self) -> tuple[object, ...]:
        return (Condition, (self.sensor, self.lo, self.hi, self.span))


def conjoin_conditions(
    a: Iterable[Condition], b: Iterable[Condition]
) -> tuple[Condition, ...] | None:
    """The conjunction of two condition lists: their union, intervals intersected where both
    constrain a sensor; None when such an intersection is empty (nothing satisfies both).

    ``a``'s sensors come first, in order, then ``b``'s new ones.
    """
    out: dict[str, Condition] = {c.sensor: c for c in a}
    for c in b:
        other = out.get(c.sensor)
        if other is None:
            out[c.sensor] = c
            continue
        lo, hi = max(other.lo, c.lo), min(other.hi, c.hi)
        if lo > hi:
            return None
        out[c.sensor] = Condition(c.sensor, lo, hi)
    return tuple(out.values())


@dataclass(frozen=True, slots=True)
class Setting:
    """``(variable is [value])``: one control variable set to one value."""

    variable: str
    value: int
    span: Span | None = field(default=None, compare=False, repr=False)

    def __reduce__(self) -> tuple[object, ...]:
        return (Setting, (self.variable, self.value, self.span))


@dataclass(frozen=True, slots=True)
class Action:
    """What a rule does in one time step: one or more settings at once (docs/design.md §3)."""

    settings: tuple[Setting, ...]
    span: Span | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        ordered = tuple(sorted(self.settings, key=lambda s: natural_key(s.variable)))
        object.__setattr__(self, "settings", ordered)

    def as_dict(self) -> dict[str, int]:
        return {s.variable: s.value for s in self.settings}

    def __reduce__(self) -> tuple[object, ...]:
        return (_restore, (Action, self.settings, self.span))


@dataclass(frozen=True, slots=True)
class Rule:
    """``if (conditions) then (action) [and then (action)…] strength s``.

    ``actions`` is the sequence performed over successive steps; it has one
    element except for rules made by the original model's and-combination
    (docs/design.md §3, dissertation 3.2.4). A sensor the rule does not mention is don't
    care.
    """

    conditions: tuple[Condition, ...]
    actions: tuple[Action, ...]
    strength: float = 0.0
    span: Span | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        ordered = tuple(sorted(self.conditions, key=lambda c: natural_key(c.sensor)))
        object.__setattr__(self, "conditions", ordered)
        object.__setattr__(self, "strength", float(self.strength))

    @property
    def complexity(self) -> int:
        """Number of conditions plus number of settings over all actions (docs/design.md D5)."""
        return len(self.conditions) + sum(len(a.settings) for a in self.actions)

    def condition_for(self, sensor: str) -> Condition | None:
        for c in self.conditions:
            if c.sensor == sensor:
                return c
        return None

    def matches(self, state: dict[str, int]) -> bool:
        """True when every condition holds for ``state`` (missing sensor = no match)."""
        for c in self.conditions:
            v = state.get(c.sensor)
            if v is None or not (c.lo <= v <= c.hi):
                return False
        return True

    def with_strength(self, strength: float) -> Rule:
        """This rule with another strength; it shares this rule's condition and action
        tuples (already in order: not sorted again), so tables laid out per body
        (``rulelang.stacked``) lay them out once."""
        r = object.__new__(Rule)
        object.__setattr__(r, "conditions", self.conditions)
        object.__setattr__(r, "actions", self.actions)
        object.__setattr__(r, "strength", float(strength))
        object.__setattr__(r, "span", self.span)
        return r

    def __reduce__(self) -> tuple[object, ...]:
        return (_restore, (Rule, self.conditions, self.actions, self.strength, self.span))


@dataclass(frozen=True, slots=True)
class Header:
    """The file header: the species a seed file defines and the task it is seeded for."""

    species: str | None = None
    task: str | None = None
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class SensorDecl:
    """``sensor NAME lo..hi step s [nothing V]`` declared in a rule file."""

    name: str
    lo: int
    hi: int
    step: int
    nothing: int | None = None
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class ActionDecl:
    """``action NAME v1, v2, …`` declared in a rule file."""

    name: str
    values: tuple[int, ...]
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class RuleSet:
    """A rule file: optional header and declarations, then rules in file order."""

    rules: tuple[Rule, ...]
    header: Header = field(default_factory=Header)
    sensors: tuple[SensorDecl, ...] = ()
    actions: tuple[ActionDecl, ...] = ()
    span: Span | None = field(default=None, compare=False, repr=False)

    def __len__(self) -> int:
        return len(self.rules)

    def with_rules(self, rules: Iterable[Rule]) -> RuleSet:
        return RuleSet(tuple(rules), self.header, self.sensors, self.actions, self.span)
