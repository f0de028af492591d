"""Schemas: the discrete domains of the sensors and control variables of rules (docs/design.md §2).

A schema knows nothing of robots: the robot's schema is built by
``zeigler.robot_schema`` from the simulator's parameters. A rule file may also
declare its own sensors and actions (``rulelang.ast.SensorDecl``/``ActionDecl``).
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from rulelang.ast import ActionDecl, RuleSet, SensorDecl

__all__ = ["Domain", "Schema", "Variable"]


@dataclass(frozen=True, slots=True)
class Domain:
    """The grid ``lo, lo+step, …, hi`` plus optional extra values (e.g. NO_OBSTACLE 220).

    An explicit ``values`` tuple (for action domains such as ``-5, 0, 5``) may be
    given instead of a grid.
    """

    lo: int
    hi: int
    step: int = 1
    extra: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if self.step <= 0 or self.lo > self.hi:
            raise ValueError(f"bad domain {self.lo}..{self.hi} step {self.step}")

    @classmethod
    def of_values(cls, values: Sequence[int]) -> Domain:
        """A domain holding exactly ``values`` (sorted, distinct)."""
        vs = sorted(set(int(v) for v in values))
        if not vs:
            raise ValueError("empty domain")
        if len(vs) == 1:
            return cls(vs[0], vs[0], 1)
        step = vs[1] - vs[0]
        grid = range(vs[0], vs[-1] + 1, step)
        if len(grid) == len(vs) and all(a == b for a, b in zip(grid, vs, strict=True)):
            return cls(vs[0], vs[-1], step)
        # Irregular: smallest grid prefix plus extras.
        return cls(vs[0], vs[0], 1, tuple(vs[1:]))

    @property
    def values(self) -> tuple[int, ...]:
        """Every allowed value, ascending."""
        grid = range(self.lo, self.hi + 1, self.step)
        return tuple(sorted(set(grid) | set(self.extra)))

    @property
    def min(self) -> int:
        return min(self.lo, *self.extra) if self.extra else self.lo

    @property
    def max(self) -> int:
        return max(self.hi, *self.extra) if self.extra else self.hi

    def __contains__(self, value: object) -> bool:
        if not isinstance(value, int):
            return False
        if value in self.extra:
            return True
        return self.lo <= value <= self.hi and (value - self.lo) % self.step == 0

    def describe(self) -> str:
        """Human-readable form, e.g. ``0..200 step 10 or 220``."""
        if self.lo == self.hi and not self.extra:
            return str(self.lo)
        if self.lo == self.hi:
            return ", ".join(str(v) for v in self.values)
        base = f"{self.lo}..{self.hi}" + (f" step {self.step}" if self.step != 1 else "")
        if self.extra:
            base += " or " + ", ".join(str(v) for v in self.extra)
        return base


@dataclass(frozen=True, slots=True)
class Variable:
    """A named sensor or control variable with its domain."""

    name: str
    domain: Domain


def _named(variables: Sequence[Variable], name: str) -> Variable | None:
    """The variable called ``name``, or None."""
    for v in variables:
        if v.name == name:
            return v
    return None


@dataclass(frozen=True, slots=True)
class Schema:
    """Sensors (left-hand side) and control variables (right-hand side) with their domains.

    ``aliases`` maps accepted synonyms to canonical names (docs/design.md D2:
    ``change_in_direction`` → ``change_in_angle``). Sensor order is the order of
    columns in batched state arrays.
    """

    sensors: tuple[Variable, ...]
    actions: tuple[Variable, ...]
    aliases: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        names = [v.name for v in self.sensors] + [v.name for v in self.actions]
        if len(set(names)) != len(names):
            raise ValueError("duplicate name in schema")
        object.__setattr__(self, "aliases", dict(self.aliases))

    def __hash__(self) -> int:
        return hash((self.sensors, self.actions, tuple(sorted(self.aliases.items()))))

    @property
    def sensor_names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.sensors)

    @property
    def action_names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.actions)

    def canonical(self, name: str) -> str:
        """The canonical name for ``name`` (resolving aliases)."""
        return self.aliases.get(name, name)

    def sensor(self, name: str) -> Variable | None:
        return _named(self.sensors, self.canonical(name))

    def action(self, name: str) -> Variable | None:
        return _named(self.actions, self.canonical(name))

    def sensor_index(self, name: str) -> int:
        return self.sensor_names.index(self.canonical(name))

    def suggest(self, name: str, *, actions: bool = False) -> str | None:
        """A "did you mean" candidate for an unknown name, or None."""
        pool = list(self.action_names if actions else self.sensor_names)
        pool += [a for a, c in self.aliases.items() if c in pool]
        # A similarity of 0.6 needs the lengths within a factor 7/3 (ratio = 2M / (a + b)
        # with M <= the shorter): a much longer name is nobody's near miss.
        longest = max((len(p) for p in pool), default=0)
        if 3 * len(name) > 7 * longest:
            return None
        close = difflib.get_close_matches(name, pool, n=1, cutoff=0.6)
        return close[0] if close else None

    @classmethod
    def from_declarations(
        cls, sensors: Sequence[SensorDecl], actions: Sequence[ActionDecl]
    ) -> Schema:
        """Build a schema from a rule file's ``sensor``/``action`` declarations."""
        return cls(
            tuple(
                Variable(
                    d.name,
                    Domain(d.lo, d.hi, d.step, () if d.nothing is None else (d.nothing,)),
                )
                for d in sensors
            ),
            tuple(Variable(d.name, Domain.of_values(d.values)) for d in actions),
        )

    def for_rule_set(self, rule_set: RuleSet) -> Schema:
        """The schema a file is checked against: its own declarations when it has any."""
        if rule_set.sensors or rule_set.actions:
            own = Schema.from_declarations(rule_set.sensors, rule_set.actions)
            sensors = own.sensors or self.sensors
            actions = own.actions or self.actions
            return Schema(sensors, actions, self.aliases)
        return self

    def declarations(self) -> tuple[tuple[SensorDecl, ...], tuple[ActionDecl, ...]]:
        """This schema as declarations, for writing a self-describing rule file."""
        sens = tuple(
            SensorDecl(
                v.name,
                v.domain.lo,
                v.domain.hi,
                v.domain.step,
                v.domain.extra[0] if len(v.domain.extra) == 1 else None,
            )
            for v in self.sensors
        )
        acts = tuple(ActionDecl(v.name, v.domain.values) for v in self.actions)
        return sens, acts
