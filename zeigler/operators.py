"""Genetic operators on rules (docs/design.md §5 step 6; dissertation 3.2.4, 3.3, 4.3.3).

Pure functions returning new rules; randomness only through the numpy
``Generator`` passed in. A child keeps the strength of the parent whose
condition it carries (the caller may reset it, docs/design.md D7).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import product

import numpy as np

from rulelang.ast import Action, Condition, Rule, Setting, conjoin_conditions
from rulelang.schema import Schema

__all__ = [
    "MAX_SEQUENCE",
    "NewRule",
    "and_combine",
    "crossover",
    "generate_rules",
    "mutate",
    "rule_key",
]

#: Longest action sequence and-combination builds (original model); longer pairs are skipped.
MAX_SEQUENCE = 4


def rule_key(rule: Rule) -> tuple[tuple[Condition, ...], tuple[Action, ...]]:
    """What a rule says, strength aside (for telling duplicates apart)."""
    return rule.conditions, rule.actions


def crossover(a: Rule, b: Rule) -> tuple[Rule, Rule]:
    """Cross at the condition/action boundary: ``(C_a / A_b, C_b / A_a)``."""
    return (
        Rule(a.conditions, b.actions, a.strength),
        Rule(b.conditions, a.actions, b.strength),
    )


def _alternatives(action: Action, schema: Schema) -> list[Action]:
    names = [s.variable for s in action.settings]
    domains = []
    for n in names:
        var = schema.action(n)
        if var is None:
            raise ValueError(f"action variable {n!r} is not in the schema")
        domains.append(var.domain.values)
    out = []
    for combo in product(*domains):
        cand = Action(tuple(Setting(n, int(v)) for n, v in zip(names, combo, strict=True)))
        if cand != action:
            out.append(cand)
    return out


def mutate(rule: Rule, schema: Schema, rng: np.random.Generator) -> Rule:
    """Replace one action of ``rule`` (uniformly chosen in a sequence) by a different one.

    The new action sets the same control variables to values of their domains,
    chosen uniformly among all combinations that differ from the old action.
    Raises ValueError when no other action exists.
    """
    if not rule.actions:
        raise ValueError("rule has no action to mutate")
    k = int(rng.integers(len(rule.actions)))
    alts = _alternatives(rule.actions[k], schema)
    if not alts:
        raise ValueError("no other action in the domain")
    new = alts[int(rng.integers(len(alts)))]
    actions = (*rule.actions[:k], new, *rule.actions[k + 1 :])
    return Rule(rule.conditions, actions, rule.strength)


def and_combine(a: Rule, b: Rule) -> Rule | None:
    """Conjoin the conditions and sequence the actions (original model, 3.2.4).

    The conditions are the union of both rules' conditions; where both rules
    constrain the same sensor the intervals are intersected, and the pair is
    skipped (None) when that intersection is empty. The actions are ``a``'s
    followed by ``b``'s. Strength: the higher of the two.
    """
    conditions = conjoin_conditions(a.conditions, b.conditions)
    if conditions is None:
        return None
    return Rule(conditions, a.actions + b.actions, max(a.strength, b.strength))


@dataclass(frozen=True, slots=True)
class NewRule:
    """A generated rule, how it was made, and the index (into the source list) of its parent."""

    rule: Rule
    origin: str
    parent: int


def generate_rules(
    rules: Sequence[Rule],
    schema: Schema,
    rng: np.random.Generator,
    *,
    crossover_pairs: int,
    mutation: float,
    and_combination: float = 0.0,
) -> list[NewRule]:
    """New rules from the problem space ``rules`` (docs/design.md §5 step 6).

    ``crossover_pairs`` random pairs are crossed; each
    child has its action mutated with probability ``mutation``; each pair is
    also and-combined with probability ``and_combination`` (0 in the modified
    model). A rule equal (strength aside) to one in ``rules`` or already
    generated is dropped. The parent of a child is the rule whose condition it
    carries (for and-combination: the first rule).
    """
    out: list[NewRule] = []
    if len(rules) < 2:
        return out
    seen = {rule_key(r) for r in rules}

    def keep(rule: Rule, origin: str, parent: int) -> None:
        key = rule_key(rule)
        if key not in seen:
            seen.add(key)
            out.append(NewRule(rule, origin, parent))

    for _ in range(crossover_pairs):
        i, j = (int(x) for x in rng.choice(len(rules), size=2, replace=False))
        a, b = rules[i], rules[j]
        for child, parent in zip(crossover(a, b), (i, j), strict=True):
            if rng.random() < mutation:
                keep(mutate(child, schema, rng), "mutation", parent)
            else:
                keep(child, "crossover", parent)
        if and_combination > 0.0 and rng.random() < and_combination:
            combined = and_combine(a, b)
            if combined is not None and len(combined.actions) <= MAX_SEQUENCE:
                keep(combined, "and", i)
    return out
