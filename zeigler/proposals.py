"""Targeted candidate edits from the incumbent's trace (docs/design.md, "Racing: proposals").

The screening pool's recorded episodes say which rule decided at every state and which
problems failed. A rule's *blame* is the number of states it decided in failed
problems; parents are drawn in proportion to it, so edits go to rules that fire where
things go wrong, and never to a rule that never fired. New rules are built for the
states of the last steps before a failure and for states no rule matched (covering).
Each proposal is one edit of the incumbent (:mod:`zeigler.edits`) made by one
operator of :mod:`zeigler.refine`; a child equal to a rule already in the list is
dropped (no duplicates).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from rulelang.ast import Rule
from rulelang.schema import Schema
from zeigler import refine
from zeigler.edits import Delete, Edit, Insert, InsertGroup, Move, Replace
from zeigler.operators import rule_key
from zeigler.pools import ProblemPool

__all__ = ["KINDS", "Proposal", "ProposalContext", "propose"]

#: Operator kinds and their default weights in the proposal mix.
KINDS: Mapping[str, float] = {
    "shift": 3.0,  # a bound moved in or out
    "exclude": 2.0,  # specialise: an interval cut short of a failure state
    "include": 1.0,  # generalise: intervals stretched to a failure state
    "drop": 1.0,  # generalise: a condition removed
    "specialise": 3.0,  # a copy with a condition around a failure state and a new action
    "action": 2.0,  # the action changed
    "swap": 1.0,  # a condition reads a sibling sensor
    "move": 1.0,  # the rule fires earlier or later
    "delete": 1.0,
    "cover": 2.0,  # a new rule for a failure state or an unmatched state
    "hold": 1.0,  # a copy that holds the last turn (a detour)
    "group": 1.0,  # two co-firing rules copied with a shared condition and new actions
    "reintroduce": 1.0,  # a master-set rule not in the list, put back
}

#: Steps before a failure whose states count as "near the failure".
FAILURE_TAIL = 10


@dataclass(frozen=True, slots=True)
class Proposal:
    """One candidate edit: what it does, the operator that made it, its parent rule."""

    edit: Edit
    kind: str
    parent: int | None = None


@dataclass(slots=True)
class ProposalContext:
    """What the proposals are made from: the incumbent, its screening pool (indexed), and
    the sensors operators may condition on.

    Attributes:
        rules: the incumbent in firing order.
        pool: the screening pool, indexed with ``rules``.
        schema: the rules' schema.
        sensors: sensors new conditions may read (e.g. no ``time`` or ``steps``).
        memory: memory sensors and the control variable each remembers (``hold``).
        spare: rules outside the list that may be put back (``reintroduce``).
        max_rules: no insertion beyond this many rules.
        weights: the operator mix (:data:`KINDS`).
    """

    rules: tuple[Rule, ...]
    pool: ProblemPool
    schema: Schema
    sensors: tuple[str, ...]
    memory: Mapping[str, str] = field(default_factory=dict)
    spare: tuple[Rule, ...] = ()
    max_rules: int = 256
    weights: Mapping[str, float] = field(default_factory=lambda: dict(KINDS))


class _Trace:
    """Per-generation facts from the screening pool's decision table."""

    def __init__(self, ctx: ProposalContext) -> None:
        pool = ctx.pool
        t = pool.table
        n = len(ctx.rules)
        self.first = t.first
        failed_p = ~pool.success
        failed_s = failed_p[pool.problem_of_state]
        fired = t.first >= 0
        self.blame = np.bincount(t.first[fired & failed_s], minlength=n).astype(np.float64)
        self.fired = np.bincount(t.first[fired], minlength=n).astype(np.float64)
        ends = pool.lengths[pool.problem_of_state]
        self.near = np.flatnonzero(failed_s & (pool.step_of_state >= ends - FAILURE_TAIL))
        self.unmatched = np.flatnonzero(~fired)
        self.failed_states = np.flatnonzero(failed_s & fired)
        order = np.argsort(t.first[self.failed_states], kind="stable")
        self._by_rule = self.failed_states[order]
        self._bounds = np.searchsorted(t.first[self._by_rule], np.arange(n + 1))
        self.pool = pool
        self.names = ctx.schema.sensor_names
        self.problem_of_state = pool.problem_of_state

    def state(self, k: int) -> dict[str, int]:
        return dict(zip(self.names, (int(v) for v in self.pool.state(k)), strict=True))

    def failure_state_of(self, rule: int, rng: np.random.Generator) -> int | None:
        """A state where ``rule`` decided in a failed problem."""
        lo, hi = self._bounds[rule], self._bounds[rule + 1]
        if hi <= lo:
            return None
        return int(self._by_rule[int(rng.integers(lo, hi))])


def _parent(tr: _Trace, rng: np.random.Generator) -> int | None:
    """A rule drawn in proportion to its blame (its firings if nothing failed)."""
    w = tr.blame if tr.blame.sum() > 0 else tr.fired
    total = w.sum()
    if total <= 0:
        return None
    return int(rng.choice(w.size, p=w / total))


def _one(kind: str, ctx: ProposalContext, tr: _Trace, rng: np.random.Generator) -> Proposal | None:
    rules, schema, n = ctx.rules, ctx.schema, len(ctx.rules)
    room = n < ctx.max_rules
    if kind in ("cover", "reintroduce"):
        if not room:
            return None
        pick = (
            tr.unmatched
            if kind == "cover" and tr.unmatched.size and rng.random() < 0.5
            else tr.near
        )
        if pick.size == 0:
            return None
        k = int(pick[int(rng.integers(pick.size))])
        at_state = tr.state(k)
        at = int(tr.first[k]) if tr.first[k] >= 0 else n  # just above the rule that decided
        if rng.random() < 0.5:
            at = int(rng.integers(0, at + 1))  # or anywhere above it: it takes more states
        if kind == "cover":
            rule = refine.state_rule(at_state, schema, rng, ctx.sensors)
        else:
            fits = [r for r in ctx.spare if r.matches(at_state)]
            rule = fits[int(rng.integers(len(fits)))] if fits else None
        return None if rule is None else Proposal(Insert(at, rule), kind)
    i = _parent(tr, rng)
    if i is None:
        return None
    parent = rules[i]
    sk = tr.failure_state_of(i, rng)
    state: dict[str, int] | None = tr.state(sk) if sk is not None else None
    if kind == "shift":
        new = refine.shift_bound(parent, schema, rng)
    elif kind == "exclude":
        new = None if state is None else refine.exclude_state(parent, schema, state)
    elif kind == "include":
        others = tr.near[tr.first[tr.near] != i] if tr.near.size else tr.near
        if others.size == 0:
            return None
        new = refine.include_state(parent, schema, tr.state(int(others[rng.integers(others.size)])))
    elif kind == "drop":
        new = refine.drop_condition(parent, rng)
    elif kind == "action":
        new = refine.change_action(parent, schema, rng)
    elif kind == "swap":
        new = refine.swap_sensor(parent, schema, rng, ctx.sensors)
    elif kind == "move":
        if n < 2:
            return None
        before = int(rng.integers(0, n + 1))
        if before in (i, i + 1):
            return None
        return Proposal(Move(i, before), kind, i)
    elif kind == "delete":
        return Proposal(Delete(i), kind, i) if n > 1 else None
    elif kind in ("specialise", "hold", "group"):
        if not room or state is None:
            return None
        if kind == "hold":
            copy = refine.hold_memory(parent, schema, state, ctx.memory)
            return None if copy is None else Proposal(Insert(i, copy), kind, i)
        spec = refine.add_condition(parent, schema, state, rng, ctx.sensors)
        copy = None if spec is None else refine.change_action(spec, schema, rng)
        if copy is None:
            return None
        if kind == "specialise":
            return Proposal(Insert(i, copy), kind, i)
        return _group(ctx, tr, rng, i, sk, copy)
    else:
        raise ValueError(f"unknown proposal kind {kind!r}")
    return None if new is None else Proposal(Replace(i, new), kind, i)


def _group(
    ctx: ProposalContext,
    tr: _Trace,
    rng: np.random.Generator,
    i: int,
    sk: int | None,
    copy: Rule,
) -> Proposal | None:
    """Rule ``i`` and the rule that decided right after it (same problem, next step),
    both copied with ``copy``'s extra condition and new actions, inserted above both."""
    if (
        sk is None
        or sk + 1 >= tr.first.size
        or tr.problem_of_state[sk + 1] != tr.problem_of_state[sk]
    ):
        return None
    j = int(tr.first[sk + 1])
    if j < 0 or j == i:
        return None
    extra = [c for c in copy.conditions if ctx.rules[i].condition_for(c.sensor) is None]
    base = ctx.rules[j]
    conds = tuple(c for c in base.conditions if all(e.sensor != c.sensor for e in extra))
    second = refine.change_action(
        Rule(conds + tuple(extra), base.actions, base.strength), ctx.schema, rng
    )
    if second is None:
        return None
    return Proposal(InsertGroup(min(i, j), (copy, second)), "group", i)


def _new_rules(p: Proposal) -> tuple[Rule, ...]:
    e = p.edit
    if isinstance(e, Replace | Insert):
        return (e.rule,)
    if isinstance(e, InsertGroup):
        return e.rules
    return ()


def propose(ctx: ProposalContext, rng: np.random.Generator, n: int) -> list[Proposal]:
    """Up to ``n`` distinct proposals (at most ``20 n`` draws).

    A proposal whose new rule equals (strength aside) a rule already in the list, or
    that repeats another proposal, is dropped.
    """
    tr = _Trace(ctx)
    kinds = [k for k, w in ctx.weights.items() if w > 0]
    if not kinds:
        return []
    w = np.array([ctx.weights[k] for k in kinds], dtype=np.float64)
    w /= w.sum()
    have = {rule_key(r) for r in ctx.rules}
    seen: set[object] = set()
    out: list[Proposal] = []
    for _ in range(20 * n):
        if len(out) >= n:
            break
        kind = kinds[int(rng.choice(len(kinds), p=w))]
        p = _one(kind, ctx, tr, rng)
        if p is None:
            continue
        new = _new_rules(p)
        if any(rule_key(r) in have for r in new):
            continue
        key = (
            type(p.edit).__name__,
            getattr(p.edit, "index", None),
            getattr(p.edit, "before", None),
            tuple(rule_key(r) for r in new),
        )
        if key in seen:
            continue
        seen.add(key)
        out.append(p)
    return out


def operator_counts(proposals: Sequence[Proposal]) -> dict[str, int]:
    """How many proposals each operator made."""
    out: dict[str, int] = {}
    for p in proposals:
        out[p.kind] = out.get(p.kind, 0) + 1
    return out
