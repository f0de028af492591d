"""Repairs: a raced new rule narrowed to the problems where it helped (docs/design.md §8.4).

A candidate that inserts a rule has run, in the race, on the screening problems it
changes. On each of them the state where it first decides otherwise is one of the
incumbent's recorded states, and the paired difference of C_p is known. A *repair*
narrows the new rule so that it keeps the first states of the problems it helped and
loses those of the problems it hurt: on one sensor at a time, the interval of grid
values whose problems' differences sum highest replaces the rule's interval there (or
becomes a new condition), at most ``max_cuts`` times while the sum grows. A problem
whose first state the narrowed rule no longer takes may still change later in its
episode, so the kept sum is a prediction; the next race measures the repair like any
other candidate.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rulelang.ast import Condition, Rule
from rulelang.schema import Schema
from zeigler.divergence import match_columns
from zeigler.refine import sensor_values

__all__ = ["Repair", "best_interval", "narrow_to_gain", "validated_repair"]


@dataclass(frozen=True, slots=True)
class Repair:
    """A narrowed rule and the sum of the paired differences of the states it keeps."""

    rule: Rule
    predicted: float
    kept: int


def best_interval(bins: np.ndarray) -> tuple[int, int, float]:
    """The contiguous run ``[a, b]`` of ``bins`` with the largest sum; among equal sums
    the widest, then the first (empty bins at its ends stay in: nothing was seen there
    against the rule)."""
    n = int(bins.size)
    if n == 0:
        raise ValueError("no bins")
    s = np.concatenate(([0.0], np.cumsum(bins, dtype=np.float64)))
    a = np.arange(n)[:, None]
    b = np.arange(n)[None, :]
    total = np.where(b >= a, s[1:][None, :] - s[:-1][:, None], -np.inf)
    best = total.max()
    near = np.isclose(total, best, rtol=0.0, atol=1e-9) & (b >= a)
    width = np.where(near, b - a, -1)
    k = int(np.argmax(width))  # first of the widest, row-major: smallest a
    ia, ib = divmod(k, n)
    return ia, ib, float(total[ia, ib])


def _matches(rule: Rule, states: np.ndarray, col: dict[str, int]) -> np.ndarray:
    return match_columns(rule, list(states.T), col, states.shape[0])


def _with(rule: Rule, cond: Condition) -> Rule:
    """``rule`` with ``cond`` in place of its condition on that sensor, or added."""
    conds = tuple(cond if c.sensor == cond.sensor else c for c in rule.conditions)
    if rule.condition_for(cond.sensor) is None:
        conds += (cond,)
    return Rule(conds, rule.actions, rule.strength)


def narrow_to_gain(
    rule: Rule,
    schema: Schema,
    sensors: Sequence[str],
    states: np.ndarray,
    gains: np.ndarray,
    *,
    max_cuts: int = 2,
) -> Repair | None:
    """``rule`` narrowed toward the states of positive gain (module notes).

    Args:
        rule: the new rule of a raced candidate.
        schema: the rules' schema; ``states`` columns are its sensors, in order.
        sensors: the sensors a new condition may read (the rule's own may always be cut).
        states: ``(m, n_sensors)`` the first changed state of each raced problem.
        gains: ``(m,)`` the paired C_p difference on each.
        max_cuts: conditions narrowed or added at most.

    Returns:
        The narrowed rule when some cut raises the kept sum, else None.
    """
    if states.shape[0] != gains.shape[0]:
        raise ValueError("states and gains differ in length")
    col = {s: k for k, s in enumerate(schema.sensor_names)}
    readable = list(dict.fromkeys([*(c.sensor for c in rule.conditions), *sensors]))
    cur = rule
    keep = _matches(cur, states, col)
    total = float(gains[keep].sum())
    for _ in range(max_cuts):
        best: tuple[float, Condition] | None = None
        w = gains[keep]
        for s in readable:
            grid = np.asarray(sensor_values(schema, s), dtype=np.int64)
            c = cur.condition_for(s)
            lo = 0 if c is None else int(np.searchsorted(grid, c.lo))
            hi = grid.size - 1 if c is None else int(np.searchsorted(grid, c.hi, side="right")) - 1
            if hi < lo:
                continue
            idx = np.abs(states[keep, col[s]][:, None] - grid[None, :]).argmin(axis=1)
            bins = np.bincount(idx, weights=w, minlength=grid.size)[lo : hi + 1]
            a, b, t = best_interval(bins)
            if (a, b) == (0, hi - lo) or t <= total + 1e-9:
                continue
            if best is None or t > best[0]:
                best = (t, Condition(s, int(grid[lo + a]), int(grid[lo + b])))
        if best is None:
            break
        cur = _with(cur, best[1])
        keep = _matches(cur, states, col)
        total = float(gains[keep].sum())
    if cur == rule:
        return None
    return Repair(cur, total, int(keep.sum()))


def validated_repair(
    rule: Rule,
    schema: Schema,
    sensors: Sequence[str],
    states: np.ndarray,
    gains: np.ndarray,
    fold: np.ndarray,
    *,
    max_cuts: int = 2,
) -> Repair | None:
    """A repair fitted on one fold of the problems (``fold`` True, then False) that also
    gains on the other: the kept sum of the problems it was not fitted on exceeds the
    rule's own sum there. Of the two folds' repairs that pass, the one with the larger
    held-out gain; its ``predicted`` and ``kept`` count every problem."""
    col = {s: k for k, s in enumerate(schema.sensor_names)}
    best: tuple[float, Repair] | None = None
    for part in (fold, ~fold):
        if not part.any() or part.all():
            continue
        fix = narrow_to_gain(rule, schema, sensors, states[part], gains[part], max_cuts=max_cuts)
        if fix is None:
            continue
        keep = _matches(fix.rule, states, col)
        other = ~part
        held = float(gains[other & keep].sum() - gains[other].sum())
        if held <= 0 or (best is not None and held <= best[0]):
            continue
        best = (held, Repair(fix.rule, float(gains[keep].sum()), int(keep.sum())))
    return None if best is None else best[1]
