"""Where a candidate would act differently from the incumbent (docs/design.md, "Racing").

Every problem's result depends only on its seed, and the decision at a state depends
only on the rules: so a candidate (the incumbent plus an edit) replays the incumbent's
episode exactly up to the first recorded state where its decision differs. On a
problem where it decides as the incumbent at every recorded state, its result *is*
the incumbent's; only the other problems need to be run. That makes a paired
comparison exact on most problems and cheap.

:class:`DecisionTable` holds, for the incumbent's recorded states, the first and the
second matching rule; from them the states an edit changes follow without matching
the whole candidate (:meth:`DecisionTable.changed`). A decision is the *effective*
action (every control variable, unset ones at 0) of the first matching rule, or
"no rule matches" (then the episode's covering, the same for both, decides).
:func:`reference_changed` is the plain version that matches both lists state by state;
tests hold the two to each other.

The shortcut needs decisions that depend on the first matching rule alone: the
strength strategy, one action per rule, covering (not partial matching) for frozen
states. Otherwise every state counts as changed (``exact=False``): correct, not fast.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from rulelang.ast import Rule
from rulelang.schema import Schema
from zeigler.edits import Delete, Edit, Insert, InsertGroup, Move, Rebase, Replace, apply_edit

__all__ = [
    "NO_MATCH",
    "DecisionTable",
    "compact_states",
    "effective_action",
    "match_columns",
    "reference_changed",
]

#: The decision code of a state no rule matches.
NO_MATCH = -1
#: States matched against all rules at once, at most this many at a time (memory bound).
_CHUNK = 16384
#: Rule positions and decision codes: a table holds four of these per recorded state.
_INDEX = np.int32
_INT16_MIN, _INT16_MAX = int(np.iinfo(np.int16).min), int(np.iinfo(np.int16).max)


def compact_states(states: np.ndarray) -> np.ndarray:
    """``states`` as int16 when every reading fits (the robot's do: at most 220), else
    unchanged: a pool holds hundreds of thousands of recorded states, so this halves
    the largest arrays a run keeps. Lossless, so no decision changes."""
    if states.dtype == np.int16 or states.dtype.kind not in "iu" or states.size == 0:
        return states
    if int(states.min()) >= _INT16_MIN and int(states.max()) <= _INT16_MAX:
        return states.astype(np.int16)
    return states


def match_columns(
    rule: Rule, columns: Sequence[np.ndarray], col: Mapping[str, int], n: int
) -> np.ndarray:
    """(n,) bool: the states ``rule`` matches, given as one array of readings per sensor
    (``columns[col[name]]``); a sensor the states do not have never matches."""
    m = np.ones(n, dtype=bool)
    for c in rule.conditions:
        k = col.get(c.sensor)
        if k is None:
            m[:] = False
            return m
        v = columns[k]
        m &= (v >= c.lo) & (v <= c.hi)
    return m


def effective_action(rule: Rule, action_names: Sequence[str]) -> tuple[int, ...] | None:
    """What ``rule`` does in one step: each control variable's value (unset: 0).

    None for a rule with an action sequence (its later steps are not a decision).
    """
    if len(rule.actions) != 1:
        return None
    d = rule.actions[0].as_dict()
    return tuple(int(d.get(a, 0)) for a in action_names)


class DecisionTable:
    """The incumbent's decisions at its recorded states, for fast what-ifs.

    Args:
        rules: the incumbent, in firing order.
        states: ``(S, n_sensors)`` recorded states, columns in ``schema.sensor_names`` order.
        schema: the schema of the rules.
        exact: decisions depend on the first matching rule alone (see the module notes);
            False makes every edit change every state.
    """

    def __init__(
        self, rules: Sequence[Rule], states: np.ndarray, schema: Schema, *, exact: bool = True
    ) -> None:
        self.rules = tuple(rules)
        self.schema = schema
        self.n_states = int(states.shape[0])
        self._col = {s: k for k, s in enumerate(schema.sensor_names)}
        states = compact_states(states)
        self._cols = [np.ascontiguousarray(states[:, k]) for k in range(states.shape[1])]
        self._codes: dict[tuple[int, ...], int] = {}
        acts = [effective_action(r, schema.action_names) for r in self.rules]
        self.exact = exact and all(a is not None for a in acts)
        self.rule_code = np.array([self._code_of(a) for a in acts], dtype=_INDEX)
        self.first, self.second = self._first_two()
        self._derive()

    def _derive(self) -> None:
        """The decision codes and the states grouped by their first matching rule."""
        self.n_states = int(self.first.size)
        self.code = self._decision(self.first)
        order = np.argsort(self.first, kind="stable").astype(_INDEX)
        self._by_first = order
        self._bounds = np.searchsorted(self.first[order], np.arange(-1, len(self.rules) + 1))

    # -- changing the states (the rules stay)

    def append(self, states: np.ndarray) -> None:
        """Add states at the end (their decisions are computed; the others are kept)."""
        new = DecisionTable(self.rules, states, self.schema, exact=self.exact)
        self._cols = [np.concatenate([a, b]) for a, b in zip(self._cols, new._cols, strict=True)]
        self.first = np.concatenate([self.first, new.first])
        self.second = np.concatenate([self.second, new.second])
        self._derive()

    def keep(self, mask: np.ndarray) -> None:
        """Keep only the states where ``mask`` is True."""
        self._cols = [c[mask] for c in self._cols]
        self.first = self.first[mask]
        self.second = self.second[mask]
        self._derive()

    # -- building

    def _code_of(self, action: tuple[int, ...] | None) -> int:
        if action is None:
            return -2  # a sequence: never equal to anything (self.exact is False)
        code = self._codes.get(action)
        if code is None:
            code = self._codes[action] = len(self._codes)
        return code

    def state(self, k: int) -> np.ndarray:
        """The ``k``-th state's readings, in the schema's sensor order."""
        return np.array([int(c[k]) for c in self._cols], dtype=np.int64)

    def states(self, ks: np.ndarray) -> np.ndarray:
        """``(len(ks), n_sensors)`` the readings of the states ``ks``."""
        return np.stack([c[ks] for c in self._cols], axis=1).astype(np.int64)

    def match(self, rule: Rule) -> np.ndarray:
        """(S,) bool: the states ``rule`` matches."""
        return match_columns(rule, self._cols, self._col, self.n_states)

    def _first_two(self) -> tuple[np.ndarray, np.ndarray]:
        """Per state, the first and the second matching rule position (-1: none)."""
        s, n = self.n_states, len(self.rules)
        first = np.full(s, -1, dtype=_INDEX)
        second = np.full(s, -1, dtype=_INDEX)
        if n == 0 or s == 0:
            return first, second
        for lo in range(0, s, _CHUNK):
            hi = min(s, lo + _CHUNK)
            m = np.empty((hi - lo, n), dtype=bool)
            for i, r in enumerate(self.rules):
                m[:, i] = self._match_rows(r, lo, hi)
            hit = m.any(axis=1)
            f = np.where(hit, m.argmax(axis=1), -1)
            rows = np.flatnonzero(hit)
            m[rows, f[rows]] = False
            hit2 = m.any(axis=1)
            first[lo:hi] = f
            second[lo:hi] = np.where(hit2, m.argmax(axis=1), -1)
        return first, second

    def _match_rows(self, rule: Rule, lo: int, hi: int) -> np.ndarray:
        m = np.ones(hi - lo, dtype=bool)
        for c in rule.conditions:
            k = self._col.get(c.sensor)
            if k is None:
                m[:] = False
                return m
            v = self._cols[k][lo:hi]
            m &= (v >= c.lo) & (v <= c.hi)
        return m

    def _decision(self, pos: np.ndarray) -> np.ndarray:
        codes = np.append(self.rule_code, _INDEX(NO_MATCH))  # index -1 -> no match
        return codes[pos]

    def _at_first(self, i: int) -> np.ndarray:
        """States whose first matching rule is ``i`` (-1: none matches)."""
        return self._by_first[self._bounds[i + 1] : self._bounds[i + 2]]

    # -- what-ifs

    def changed(self, edit: Edit) -> np.ndarray:
        """(S,) bool: the states where the candidate ``edit`` makes decides otherwise."""
        if not self.exact:
            return np.ones(self.n_states, dtype=bool)
        if isinstance(edit, Replace):
            return self._replace(edit.index, edit.rule)
        if isinstance(edit, Insert):
            return self._insert(edit.index, (edit.rule,))
        if isinstance(edit, InsertGroup):
            return self._insert(edit.index, edit.rules)
        if isinstance(edit, Delete):
            return self._delete(edit.index)
        if isinstance(edit, Move):
            return self._move(edit.index, edit.before)
        if isinstance(edit, Rebase):
            return self._full(apply_edit(self.rules, edit))
        raise TypeError(f"not an edit: {edit!r}")  # pragma: no cover

    def _new_code(self, rule: Rule) -> int | None:
        a = effective_action(rule, self.schema.action_names)
        return None if a is None else self._code_of(a)

    def _replace(self, i: int, rule: Rule) -> np.ndarray:
        c = self._new_code(rule)
        if c is None:
            return np.ones(self.n_states, dtype=bool)
        m = self.match(rule)
        out = np.zeros(self.n_states, dtype=bool)
        # states whose winner was below i (or none): the new rule takes them where it matches
        below = m & ((self.first > i) | (self.first < 0)) & (self.code != c)
        out |= below
        # states rule i won: the new rule where it matches, else the next matching rule
        at = self._at_first(i)
        new = np.where(m[at], c, self._decision(self.second[at]))
        out[at] = new != self.code[at]
        return out

    def _insert(self, j: int, rules: Sequence[Rule]) -> np.ndarray:
        out = np.zeros(self.n_states, dtype=bool)
        taken = np.zeros(self.n_states, dtype=bool)  # an earlier new rule already decides
        reach = (self.first >= j) | (self.first < 0)
        for r in rules:
            c = self._new_code(r)
            if c is None:
                return np.ones(self.n_states, dtype=bool)
            m = self.match(r) & reach & ~taken
            out |= m & (self.code != c)
            taken |= m
        return out

    def _delete(self, i: int) -> np.ndarray:
        out = np.zeros(self.n_states, dtype=bool)
        at = self._at_first(i)
        out[at] = self._decision(self.second[at]) != self.code[at]
        return out

    def _move(self, i: int, before: int) -> np.ndarray:
        out = np.zeros(self.n_states, dtype=bool)
        ci = self.rule_code[i]
        if before < i:  # up: rule i now beats the rules from `before` to i - 1
            m = self.match(self.rules[i])
            sel = m & (self.first >= before) & (self.first < i)
            out[sel] = self.code[sel] != ci
            return out
        # down: where rule i won, a rule between it and `before` now wins if one matches
        at = self._at_first(i)
        s = self.second[at]
        new = np.where((s >= 0) & (s < before), self._decision(s), ci)
        out[at] = new != self.code[at]
        return out

    def _full(self, rules: Sequence[Rule]) -> np.ndarray:
        """The general case: match the whole candidate list."""
        other = DecisionTable.__new__(DecisionTable)
        other.rules = tuple(rules)
        other.schema = self.schema
        other.n_states = self.n_states
        other._col = self._col
        other._cols = self._cols
        other._codes = self._codes  # shared: codes must mean the same actions
        acts = [effective_action(r, self.schema.action_names) for r in other.rules]
        if any(a is None for a in acts):
            return np.ones(self.n_states, dtype=bool)
        other.rule_code = np.array([other._code_of(a) for a in acts], dtype=_INDEX)
        first, _ = other._first_two()
        return other._decision(first) != self.code


def reference_changed(
    rules: Sequence[Rule], edit: Edit, states: Sequence[Mapping[str, int]], schema: Schema
) -> np.ndarray:
    """Plain :meth:`DecisionTable.changed`: both lists matched state by state."""
    new = apply_edit(rules, edit)
    names = schema.action_names

    def decide(rs: Sequence[Rule], state: Mapping[str, int]) -> object:
        for r in rs:
            if r.matches(dict(state)):
                return effective_action(r, names)
        return "no rule matches"

    return np.array([decide(rules, s) != decide(new, s) for s in states], dtype=bool)
