"""The master rule set R_g with per-rule statistics (docs/design.md §5, dissertation 3.2.3).

A rule's identity is the generation that created it plus a serial number that is
never reused: a regenerated identical rule is a new rule with a new id. The
module also holds the JSON form of rules and rule sets used by checkpoints.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from rulelang.ast import Action, ActionDecl, Condition, Header, Rule, RuleSet, SensorDecl, Setting
from rulelang.errors import ZeiglerError
from zeigler.rundir import Fragment, canonical

__all__ = [
    "MasterRule",
    "MasterRuleSet",
    "rule_from_json",
    "rule_set_from_json",
    "rule_set_to_json",
    "rule_to_json",
]


@dataclass(slots=True)
class MasterRule:
    """One master-set entry: the rule and its statistics (mutable record owned by the set).

    Attributes:
        rule_id: unique id, never reused.
        rule: the rule (its ``strength`` is what it last ran with or was created with).
        created: generation that created it (0 = first population).
        credit: C_i = sum over generations g in S of C_ig.
        selected: |S|, the number of generations it was in the problem space.
        fired: total firings over those generations (sum of f_ig).
        origin: how it came to be: "seed", "random", "crossover", "mutation",
            "and", "cover", "r0".
        use: total utilization, the sum of u_ip over the problems of those generations.
    """

    rule_id: int
    rule: Rule
    created: int
    credit: float = 0.0
    selected: int = 0
    fired: int = 0
    origin: str = "random"
    use: float = 0.0
    #: collaboration credit fed back to the rule (docs/design.md §6), kept apart from C_i so that
    #: the two sums do not depend on the order in which they arrive
    feedback: float = 0.0
    #: ``rule_to_json(rule)``, kept while ``rule`` is unchanged (checkpoints every generation)
    rule_json: dict[str, Any] | None = field(default=None, repr=False, compare=False)

    @property
    def rating(self) -> float | None:
        """C_i / |S| (docs/design.md §5), None for a rule never selected."""
        return (self.credit + self.feedback) / self.selected if self.selected else None

    @property
    def utility(self) -> float | None:
        """C_i / Σ u_ip: credit per unit of utilization, None for a rule that never fired.

        The utilization-weighted mean of ``3*C_p - 0.1*complexity`` over the
        problems it fired in (plus any feedback credit per use): a payoff
        prediction that does not grow with how often the rule fires.
        """
        return (self.credit + self.feedback) / self.use if self.use > 0.0 else None

    def to_json(self) -> dict[str, Any]:
        return {
            "id": self.rule_id,
            "rule": self._rule_json(),
            "created": self.created,
            "credit": float(self.credit),
            "selected": self.selected,
            "fired": self.fired,
            "origin": self.origin,
            "use": float(self.use),
            "feedback": float(self.feedback),
        }

    def _rule_json(self) -> dict[str, Any]:
        if self.rule_json is None:
            self.rule_json = rule_to_json(self.rule)
        return self.rule_json

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> MasterRule:
        return cls(
            int(d["id"]),
            rule_from_json(d["rule"]),
            int(d["created"]),
            float(d["credit"]),
            int(d["selected"]),
            int(d["fired"]),
            str(d["origin"]),
            float(d.get("use", 0.0)),
            float(d.get("feedback", 0.0)),
        )


class MasterRuleSet:
    """The master rule set: rules in insertion order, keyed by a never-reused id."""

    def __init__(self) -> None:
        self._rules: dict[int, MasterRule] = {}
        self._next_id = 0
        # JSON text of each entry for checkpoints, and the entries changed since
        # (every change goes through the methods below, which mark the entry)
        self._texts: dict[int, str] = {}
        self._dirty: set[int] = set()

    def add(self, rule: Rule, generation: int, *, origin: str = "random") -> int:
        """Add ``rule`` created in ``generation``; returns its new id."""
        rid = self._next_id
        self._next_id += 1
        self._rules[rid] = MasterRule(rid, rule, generation, origin=origin)
        self._dirty.add(rid)
        return rid

    def remove(self, ids: Iterable[int]) -> None:
        """Remove the rules with these ids (unknown ids are an error)."""
        for rid in ids:
            if rid not in self._rules:
                raise KeyError(f"no master rule with id {rid}")
            del self._rules[rid]
            self._texts.pop(rid, None)
            self._dirty.discard(rid)

    def get(self, rule_id: int) -> MasterRule:
        return self._rules[rule_id]

    def __contains__(self, rule_id: object) -> bool:
        return rule_id in self._rules

    def __len__(self) -> int:
        return len(self._rules)

    def __iter__(self) -> Iterator[MasterRule]:
        return iter(self._rules.values())

    def ids(self) -> tuple[int, ...]:
        """Ids in insertion (= creation) order."""
        return tuple(self._rules)

    @property
    def next_id(self) -> int:
        return self._next_id

    def add_credit(self, rule_id: int, amount: float) -> None:
        """Add ``amount`` of collaboration credit (design.md §6) to the rule's ``feedback``, which
        counts in its rating and utility like C_i; unknown ids are ignored."""
        entry = self._rules.get(rule_id)
        if entry is not None:
            entry.feedback += float(amount)
            self._dirty.add(rule_id)

    def record(
        self,
        ids: Sequence[int],
        credits: Sequence[float],
        firings: Sequence[int],
        uses: Sequence[float] | None = None,
    ) -> None:
        """Book a generation in which ``ids`` were selected: C_i += C_ig, |S| += 1, f += f_ig
        (and use += Σ_p u_ip when ``uses`` is given)."""
        us = [0.0] * len(ids) if uses is None else list(uses)
        if not len(ids) == len(credits) == len(firings) == len(us):
            raise ValueError("ids, credits, firings and uses differ in length")
        for rid, c, f, u in zip(ids, credits, firings, us, strict=True):
            entry = self._rules[rid]
            entry.credit += float(c)
            entry.selected += 1
            entry.fired += int(f)
            entry.use += float(u)
        self._dirty.update(ids)

    def set_rule(self, rule_id: int, rule: Rule) -> None:
        """Replace the stored rule value (e.g. with the strength it ran with)."""
        entry = self._rules[rule_id]
        if entry.rule is not rule:
            entry.rule = rule
            entry.rule_json = None
            self._dirty.add(rule_id)

    def ratings(self) -> dict[int, float]:
        """Rating of every rule that has one (|S| >= 1), in id order."""
        out: dict[int, float] = {}
        for rid, e in self._rules.items():
            r = e.rating
            if r is not None:
                out[rid] = r
        return out

    def to_json(self) -> dict[str, Any]:
        return {"next_id": self._next_id, "rules": [e.to_json() for e in self._rules.values()]}

    def to_json_fragment(self) -> Fragment:
        """:meth:`to_json` as ready JSON text for a checkpoint, from per-rule cached texts
        (only the rules that ran or changed since the last call are encoded again)."""
        for rid in self._dirty:
            self._texts[rid] = canonical(self._rules[rid].to_json())
        self._dirty.clear()
        rules = ",".join(self._texts[rid] for rid in self._rules)
        return Fragment(f'{{"next_id":{self._next_id},"rules":[{rules}]}}')

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> MasterRuleSet:
        m = cls()
        for item in d["rules"]:
            e = MasterRule.from_json(item)
            m._rules[e.rule_id] = e
        m._dirty.update(m._rules)
        m._next_id = int(d["next_id"])
        if m._rules and max(m._rules) >= m._next_id:
            raise ZeiglerError("corrupt master set: an id is not below next_id")
        return m


# --- JSON form of rules ----------------------------------------------------------------------


def rule_to_json(rule: Rule) -> dict[str, Any]:
    """A rule as JSON: conditions ``[sensor, lo, hi]``, actions lists of ``[variable, value]``."""
    return {
        "if": [[c.sensor, c.lo, c.hi] for c in rule.conditions],
        "then": [[[s.variable, s.value] for s in a.settings] for a in rule.actions],
        "strength": float(rule.strength),
    }


def rule_from_json(d: dict[str, Any]) -> Rule:
    """Inverse of :func:`rule_to_json`."""
    try:
        conditions = tuple(Condition(str(s), int(lo), int(hi)) for s, lo, hi in d["if"])
        actions = tuple(Action(tuple(Setting(str(v), int(x)) for v, x in a)) for a in d["then"])
        return Rule(conditions, actions, float(d["strength"]))
    except (KeyError, TypeError, ValueError) as e:
        raise ZeiglerError(f"bad rule in saved state: {d!r}") from e


def rule_set_to_json(rs: RuleSet) -> dict[str, Any]:
    """A rule set (header, declarations, rules) as JSON."""
    return {
        "species": rs.header.species,
        "task": rs.header.task,
        "sensors": [[s.name, s.lo, s.hi, s.step, s.nothing] for s in rs.sensors],
        "actions": [[a.name, list(a.values)] for a in rs.actions],
        "rules": [rule_to_json(r) for r in rs.rules],
    }


def rule_set_from_json(d: dict[str, Any]) -> RuleSet:
    """Inverse of :func:`rule_set_to_json`."""
    try:
        return RuleSet(
            tuple(rule_from_json(r) for r in d["rules"]),
            Header(d.get("species"), d.get("task")),
            tuple(SensorDecl(n, lo, hi, st, no) for n, lo, hi, st, no in d.get("sensors", [])),
            tuple(ActionDecl(n, tuple(vs)) for n, vs in d.get("actions", [])),
        )
    except (KeyError, TypeError, ValueError) as e:
        raise ZeiglerError("bad rule set in saved state") from e
