"""Merging the representatives of several species into one collaboration rule set (design.md §6).

The dissertation (sections 3.4.5 and 4.2.3) merges the best-so-far rule sets
of the species *state by state*: the representatives act together on the
combined task, and at each visited state the rule each of them would fire is
looked at. The rule that fires is the conflict-resolution strategy's choice
(:mod:`rulelang.resolution`; the strength strategy unless another order is
given), as in the inference engine.

* **equal** — both fire and their actions do not contradict (every control
  variable either is set to the same value by both, or by only one of them):
  one merged rule with the *conjoined* condition (the union of both rules'
  conditions; a sensor both mention gets the intersection of the two
  intervals), the union of the settings, and the higher of the two credits.
* **partial** — some settings agree and ``M >= 1`` contradict (the same variable
  set to different values): the agreeing settings are kept, the contradicting
  ones are taken from the *fitter species* (higher representative fitness; a
  tie goes to the left, i.e. first, species). Credit
  ``N / (M + N) * max(fitness_a, fitness_b)`` with ``N`` the agreeing settings.
* **contradicting** — every setting contradicts (``N = 0``): the fitter
  species' action with the conjoined condition; by the same formula its
  credit is 0. The rule is kept (it covers a state the collaboration met) but
  starts with no strength, so at any state another merged rule also matches,
  that one fires; the collaboration's own credit assignment rates it from its
  first generation on.
* **single** — only one side fires: that rule as it is, with its own credit.

Credits live on the 0..1 strength scale that conflict resolution uses (docs/design.md
D7): a rule's credit is the strength it ran with in its representative; a
representative's fitness is on the same 0..1 scale (the coordinator,
:mod:`zeigler.coevolve`, uses its mean payoff on the combined task, or its
best-so-far CR / 100). A merged rule's strength is its credit;
:func:`joint_order` re-assigns strengths so that the engine acts as the
representatives did together, keeping the credits.

Action *sequences* (the original model's and-combination) are compared step by
step: a setting part is a ``(step, variable)`` pair; a step only one rule has is
taken as it is and counts as agreeing.

More than two species fold from the left: ``merge(merge(a, b), c)``. At each
state the left side's acting rule is the merged rule of ``a`` and ``b`` there,
and the left side's fitness is the best fitness among the species in it.

Every merged rule records its *provenance* — the species rules it came from —
so the collaboration's credit can be fed back to them (docs/design.md §6).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from rulelang.ast import Action, Condition, Header, Rule, RuleSet, Setting, conjoin_conditions
from rulelang.matcher import reference_winner
from rulelang.resolution import Strategy, lookup

__all__ = [
    "MergeError",
    "MergeKind",
    "MergedRule",
    "MergedSet",
    "Representative",
    "Source",
    "acting_rules",
    "firing_index",
    "fold_rules",
    "joint_order",
    "merge_actions",
    "merge_conditions",
    "merge_on_states",
    "merge_rules",
    "rule_key",
]

MergeKind = Literal["equal", "partial", "contradicting", "single"]

#: Order in which merged rules are listed: rules several species agreed on first.
_KIND_ORDER: dict[str, int] = {"equal": 0, "partial": 1, "contradicting": 2, "single": 3}


class MergeError(ValueError):
    """Raised when two rules cannot both fire at one state (disjoint intervals on a sensor)."""


@dataclass(frozen=True, slots=True, order=True)
class Source:
    """One species rule a merged rule came from: the species and the rule's key there.

    ``key`` is the species' identity of the rule (its master-set rule id in a
    running evolution, or its index in the file when merging plain rule files).
    """

    species: str
    key: int


@dataclass(frozen=True, slots=True)
class Representative:
    """A species' representative: its best-so-far rules with the strengths they ran with.

    ``keys[i]`` identifies ``rules[i]`` in the species (see :class:`Source`);
    ``fitness`` is the representative's fitness on the 0..1 scale.
    """

    species: str
    rules: tuple[Rule, ...]
    keys: tuple[int, ...]
    fitness: float

    def __post_init__(self) -> None:
        if len(self.rules) != len(self.keys):
            raise ValueError("a representative needs one key per rule")

    @classmethod
    def from_rule_set(cls, species: str, rules: RuleSet, fitness: float) -> Representative:
        """A representative keyed by rule index (for merging plain rule files)."""
        return cls(species, rules.rules, tuple(range(len(rules.rules))), fitness)


@dataclass(frozen=True, slots=True)
class MergedRule:
    """A rule of the collaboration with how it was made and where it came from."""

    rule: Rule
    credit: float
    kind: MergeKind
    sources: tuple[Source, ...]
    agreeing: int = 0
    contradicting: int = 0


@dataclass(frozen=True, slots=True)
class MergedSet:
    """The merged rule set: rules in collaboration order, with provenance and state counts.

    ``states[i]`` is how many of the visited states ``rules[i]`` acted in;
    ``silent`` counts states where no species fired.
    """

    rules: tuple[MergedRule, ...]
    states: tuple[int, ...]
    silent: int
    fitness: float

    def __len__(self) -> int:
        return len(self.rules)

    def rule_set(self, header: Header | None = None) -> RuleSet:
        """The merged rules as a plain rule set (with the strengths the rules carry)."""
        return RuleSet(tuple(m.rule for m in self.rules), header or Header())

    def provenance(self) -> dict[tuple[object, ...], tuple[Source, ...]]:
        """Map from :func:`rule_key` of each merged rule to its sources."""
        return {rule_key(m.rule): m.sources for m in self.rules}


def rule_key(rule: Rule) -> tuple[object, ...]:
    """A rule's identity without its strength and position: its conditions and actions."""
    return (rule.conditions, rule.actions)


def merge_conditions(a: Sequence[Condition], b: Sequence[Condition]) -> tuple[Condition, ...]:
    """The conjoined condition: the union of both, intervals intersected on shared sensors.

    Raises:
        MergeError: a shared sensor's intervals do not overlap (the rules can never
            fire at the same state).
    """
    conditions = conjoin_conditions(a, b)
    if conditions is None:
        mine = {c.sensor: c for c in a}
        c = next(c for c in b if c.sensor in mine and not _overlap(mine[c.sensor], c))
        o = mine[c.sensor]
        raise MergeError(f"{c.sensor}: [{o.lo} {o.hi}] and [{c.lo} {c.hi}] do not overlap")
    return conditions


def _overlap(x: Condition, y: Condition) -> bool:
    return max(x.lo, y.lo) <= min(x.hi, y.hi)


def merge_actions(
    a: Sequence[Action], b: Sequence[Action], a_is_fitter: bool
) -> tuple[tuple[Action, ...], int, int]:
    """Merge two action sequences setting by setting.

    Returns:
        The merged actions, ``N`` (agreeing setting parts: same value, or set by
        one side only) and ``M`` (contradicting parts, resolved for the fitter side).
    """
    agree = contra = 0
    merged: list[Action] = []
    for step in range(max(len(a), len(b))):
        sa = a[step].as_dict() if step < len(a) else {}
        sb = b[step].as_dict() if step < len(b) else {}
        settings: list[Setting] = []
        for var in list(sa) + [v for v in sb if v not in sa]:
            va, vb = sa.get(var), sb.get(var)
            if va is not None and vb is not None and va != vb:
                contra += 1
                settings.append(Setting(var, va if a_is_fitter else vb))
            else:
                agree += 1
                value = va if va is not None else vb
                assert value is not None  # one of the two is set
                settings.append(Setting(var, value))
        merged.append(Action(tuple(settings)))
    return tuple(merged), agree, contra


def merge_rules(
    a: Rule,
    b: Rule,
    fitness_a: float,
    fitness_b: float,
    credit_a: float,
    credit_b: float,
    *,
    sources_a: Sequence[Source] = (),
    sources_b: Sequence[Source] = (),
) -> MergedRule:
    """Merge two rules that fire at the same state (docs/design.md §6, dissertation 3.4.5).

    Args:
        a, b: the rules the two sides fire.
        fitness_a, fitness_b: the sides' representative fitness (0..1); the fitter
            side (ties: ``a``) decides contradicting settings.
        credit_a, credit_b: the rules' credits (their strengths, 0..1).
        sources_a, sources_b: provenance of ``a`` and ``b``.

    Returns:
        The merged rule; its strength equals its credit (see the module docstring
        for the three cases).

    Raises:
        MergeError: the rules' conditions are disjoint.
    """
    conditions = merge_conditions(a.conditions, b.conditions)
    a_fitter = fitness_a >= fitness_b
    actions, n, m = merge_actions(a.actions, b.actions, a_fitter)
    kind: MergeKind
    if m == 0:
        kind, credit = "equal", max(credit_a, credit_b)
    else:
        kind = "partial" if n > 0 else "contradicting"
        credit = n / (m + n) * max(fitness_a, fitness_b)
    sources = tuple(sorted(set(sources_a) | set(sources_b)))
    return MergedRule(Rule(conditions, actions, credit), credit, kind, sources, n, m)


def _order_strategy(strategy: Strategy | str) -> Strategy:
    """The strategy the representatives fire by; merging needs one that is an order."""
    s = lookup(strategy)
    if s.draws:
        raise ValueError(f"merging needs a strategy that is an order, not {s.name!r} (a draw)")
    return s


def firing_index(
    rules: Sequence[Rule], state: Mapping[str, int], strategy: Strategy | str = Strategy.STRENGTH
) -> int | None:
    """Index of the rule that fires at ``state`` under ``strategy`` (docs/design.md §3: by
    default the matching rule of highest strength, ties to the earlier rule); ``None``
    when no rule matches."""
    best = reference_winner(rules, state, _order_strategy(strategy))
    return None if best < 0 else best


def acting_rules(
    rules: Sequence[Rule],
    states: np.ndarray,
    sensors: Sequence[str],
    strategy: Strategy | str = Strategy.STRENGTH,
) -> np.ndarray:
    """Vectorised :func:`firing_index` over a batch of states.

    Args:
        rules: the rule set.
        states: ``(n, len(sensors))`` integer array, columns in ``sensors`` order.
        sensors: the column names.
        strategy: the conflict resolution the rules fire by (an order, not a draw).

    Returns:
        ``(n,)`` int array: the firing rule's index, or -1 where none matches.
    """
    order = np.asarray(_order_strategy(strategy).order(rules), dtype=np.int64)
    n = states.shape[0]
    if not rules:
        return np.full(n, -1, dtype=np.int64)
    col = {s: j for j, s in enumerate(sensors)}
    lo = np.full((len(rules), len(sensors)), np.iinfo(np.int64).min, dtype=np.int64)
    hi = np.full((len(rules), len(sensors)), np.iinfo(np.int64).max, dtype=np.int64)
    never = np.zeros(len(rules), dtype=bool)
    for i, r in enumerate(rules):
        for c in r.conditions:
            j = col.get(c.sensor)
            if j is None:
                never[i] = True  # a sensor the states lack: no match (Rule.matches)
            else:
                lo[i, j], hi[i, j] = c.lo, c.hi
    s = states.astype(np.int64)[:, None, :]
    match = np.all((lo[None] <= s) & (s <= hi[None]), axis=2) & ~never[None]
    m = match[:, order]
    first = np.argmax(m, axis=1)
    return np.where(m.any(axis=1), order[first], -1)


@dataclass(slots=True)
class _Acc:
    merged: MergedRule
    first: int
    count: int


def merge_on_states(
    representatives: Sequence[Representative],
    states: Iterable[Mapping[str, int]],
    strategy: Strategy | str = Strategy.STRENGTH,
) -> MergedSet:
    """Merge the representatives over the visited states (design.md §6; more species fold left).

    For each state the rule each representative fires under ``strategy`` is found
    (:func:`firing_index`); the acting rules are folded left with
    :func:`merge_rules` (one side silent: the other side's rule as it is). Each
    distinct result becomes one rule of the merged set; identical merged rules
    from different pairs are kept once, with the higher credit and the union of
    sources.

    The merged set lists rules several species agreed on first (equal, partial,
    contradicting, then single), each group in order of first appearance, so
    ties in strength favour the conjoined rules.

    Returns:
        The merged set; its fitness is the best representative fitness.
    """
    if not representatives:
        raise ValueError("merge_on_states needs at least one representative")
    table: dict[tuple[object, ...], _Acc] = {}
    pair_cache: dict[tuple[int, ...], MergedRule | None] = {}
    silent = 0
    states = list(states)
    for t, idx in enumerate(_acting_indices(representatives, states, strategy)):
        merged = pair_cache.get(idx)
        if merged is None and idx not in pair_cache:
            merged = fold_rules(representatives, idx)
            pair_cache[idx] = merged
        if merged is None:
            silent += 1
            continue
        key = rule_key(merged.rule)
        acc = table.get(key)
        if acc is None:
            table[key] = _Acc(merged, t, 1)
            continue
        acc.count += 1
        if acc.merged.sources != merged.sources or merged.credit > acc.merged.credit:
            best = merged if merged.credit > acc.merged.credit else acc.merged
            srcs = tuple(sorted(set(acc.merged.sources) | set(merged.sources)))
            acc.merged = MergedRule(
                best.rule, best.credit, best.kind, srcs, best.agreeing, best.contradicting
            )
    accs = sorted(table.values(), key=lambda a: (_KIND_ORDER[a.merged.kind], a.first))
    return MergedSet(
        tuple(a.merged for a in accs),
        tuple(a.count for a in accs),
        silent,
        max(r.fitness for r in representatives),
    )


def _acting_indices(
    representatives: Sequence[Representative],
    states: Sequence[Mapping[str, int]],
    strategy: Strategy | str,
) -> list[tuple[int, ...]]:
    """Per state, the index of the rule each representative fires there (-1: none).

    :func:`acting_rules` over all states at once when they read the same sensors (as a
    collector's states do), else :func:`firing_index` state by state; the same answer.
    """
    if not states:
        return []
    sensors = tuple(states[0])
    names = set(sensors)
    if any(s.keys() != names for s in states):
        return [
            tuple(
                -1 if (i := firing_index(r.rules, s, strategy)) is None else i
                for r in representatives
            )
            for s in states
        ]
    table = np.array([[s[k] for k in sensors] for s in states], dtype=np.int64)
    cols = np.stack(
        [acting_rules(r.rules, table, sensors, strategy) for r in representatives], axis=1
    )
    return [tuple(int(v) for v in row) for row in cols.tolist()]


def fold_rules(representatives: Sequence[Representative], idx: Sequence[int]) -> MergedRule | None:
    """Fold the acting rules (index -1 = silent) of the representatives from the left."""
    left: MergedRule | None = None
    left_fit = 0.0
    for rep, i in zip(representatives, idx, strict=True):
        if i < 0:
            continue
        rule = rep.rules[i]
        src = (Source(rep.species, rep.keys[i]),)
        if left is None:
            left = MergedRule(rule, rule.strength, "single", src)
            left_fit = rep.fitness
            continue
        left = merge_rules(
            left.rule,
            rule,
            left_fit,
            rep.fitness,
            left.credit,
            rule.strength,
            sources_a=left.sources,
            sources_b=src,
        )
        left_fit = max(left_fit, rep.fitness)
    return left


def joint_order(
    merged: MergedSet,
    representatives: Sequence[Representative],
    strategy: Strategy | str = Strategy.STRENGTH,
) -> MergedSet:
    """The merged set ordered and strengthened so the engine acts as the species did together.

    With strength = credit, the inference engine's conflict resolution (highest
    strength fires) often picks, at a state, a merged rule other than the merge
    of the rules the species fire there: a lower-ranked rule of one species that
    also matches may have been merged into a higher-credit rule. This function
    keeps every rule's credit (:attr:`MergedRule.credit`) but orders the rules
    lexicographically by the firing rank of their source rule in each
    representative, in species order (a species without a source rule in the
    merged rule ranks after all of its rules; the ranks are ``strategy``'s order, the one
    the representatives fire by), and gives them strengths
    ``1 - k/n`` (k = position, n = number of rules; 4 decimals). Then at any state
    whose combination of firing rules was visited, the first matching merged rule
    is exactly that combination's merge — the merged set acts like the
    representatives acting together (:class:`zeigler.coevolve.JointController`).
    """
    firing = _order_strategy(strategy)
    ranks: list[dict[int, int]] = []
    for rep in representatives:
        order = firing.order(rep.rules)
        ranks.append({rep.keys[i]: k for k, i in enumerate(order)})

    def key(m: MergedRule) -> tuple[int, ...]:
        out = []
        for rep, rank in zip(representatives, ranks, strict=True):
            found = [rank[s.key] for s in m.sources if s.species == rep.species and s.key in rank]
            out.append(min(found) if found else len(rank))
        return tuple(out)

    idx = sorted(range(len(merged.rules)), key=lambda i: key(merged.rules[i]))
    n = len(idx)
    rules = tuple(
        dataclasses.replace(
            merged.rules[i], rule=merged.rules[i].rule.with_strength(round(1.0 - k / n, 4))
        )
        for k, i in enumerate(idx)
    )
    return MergedSet(rules, tuple(merged.states[i] for i in idx), merged.silent, merged.fitness)
