"""Rule matching for the inference engine (design.md §3): compiled bitset matcher, plain reference.

:class:`CompiledMatcher` precomputes, for every sensor a rule conditions on, the
"segments" of the value line on which the set of rules satisfied by that sensor
is constant (cut at every ``lo`` and ``hi + 1`` of the rules' intervals). Each
segment holds one row of bits — bit ``p`` for the rule at position ``p`` of the
strategy's priority order (:meth:`rulelang.resolution.Strategy.order`) — both as
uint64 words (for numpy batches) and as one Python integer (for single states).
A state's match set is the AND over sensors of the rows of the segments its
readings fall in; the winner is the lowest set bit.

Reading semantics, shared by the compiled and the reference matcher:

- a condition ``[lo hi]`` holds when ``lo <= reading <= hi``, exactly as
  :meth:`rulelang.ast.Condition.matches`; a reading off the domain's grid is
  tested against the intervals like any other integer, and a reading outside
  the domain's range satisfies no (validated) interval, so it matches no rule
  that conditions on that sensor — it never raises;
- in a single-state mapping a sensor that is missing makes every rule that
  conditions on it fail (as :meth:`rulelang.ast.Rule.matches`); rules that do
  not mention it are unaffected.
"""

from __future__ import annotations

import os
from bisect import bisect_right
from collections.abc import Mapping, Sequence

import numpy as np

from rulelang.ast import Rule
from rulelang.resolution import Strategy, lookup, random_pick
from rulelang.schema import Schema

__all__ = [
    "CompiledMatcher",
    "ReferenceMatcher",
    "Strategy",
    "lowest_set_bit",
    "priority_order",
    "reference_matching",
    "reference_winner",
]

#: Past this many integers between a sensor's smallest and largest cut point the
#: matcher maps readings to segments with ``np.searchsorted`` instead of a dense table.
_DENSE_LIMIT = 1 << 16


def priority_order(rules: Sequence[Rule], strategy: Strategy | str) -> np.ndarray:
    """Original indices of ``rules`` in ``strategy``'s priority order
    (:meth:`rulelang.resolution.Strategy.order`), as an int64 array."""
    return np.asarray(lookup(strategy).order(rules), dtype=np.int64)


def reference_matching(rules: Sequence[Rule], state: Mapping[str, int]) -> list[int]:
    """Indices of the rules matching ``state``, ascending, conditions tested in order."""
    return [i for i, r in enumerate(rules) if _holds(r, state)]


class ReferenceMatcher:
    """The plain Python matcher: rules sorted once by priority (stable), first match wins.

    Conditions are tested in order; this is the yardstick the compiled matcher is
    tested and benchmarked against.
    """

    def __init__(self, rules: Sequence[Rule], strategy: Strategy | str = Strategy.STRENGTH) -> None:
        self.rules = tuple(rules)
        self.strategy = lookup(strategy)
        self._sorted = [(i, self.rules[i]) for i in self.strategy.order(self.rules)]

    def winner(self, state: Mapping[str, int], *, u: float | None = None) -> int:
        """Index of the winning rule, or -1; a strategy that draws needs ``u``
        (:meth:`rulelang.resolution.Strategy.among`)."""
        if self.strategy.draws:
            matches = [i for i, r in self._sorted if _holds(r, state)]
            return self.strategy.among(self.rules, matches, u)
        for i, r in self._sorted:
            if _holds(r, state):
                return i
        return -1


def _holds(rule: Rule, state: Mapping[str, int]) -> bool:
    for c in rule.conditions:
        v = state.get(c.sensor)
        if v is None or not (c.lo <= v <= c.hi):
            return False
    return True


def reference_winner(
    rules: Sequence[Rule],
    state: Mapping[str, int],
    strategy: Strategy | str = Strategy.STRENGTH,
    *,
    u: float | None = None,
) -> int:
    """The winning rule's index by plain Python (:class:`ReferenceMatcher`), or -1."""
    return ReferenceMatcher(rules, strategy).winner(state, u=u)


def _use_jit() -> bool:
    """The numba kernel (``rulelang._jit``) is installed and not switched off."""
    if os.environ.get("RULELANG_JIT", "") == "0":
        return False
    global _JIT_AVAILABLE
    if _JIT_AVAILABLE is None:
        from rulelang import _jit

        _JIT_AVAILABLE = _jit.AVAILABLE
    return _JIT_AVAILABLE


_JIT_AVAILABLE: bool | None = None

#: the dense tables of a matcher for the numba kernels: constrained columns, value
#: offsets (minimum, clip, table start), value -> row table, bit rows, priority order
JitTables = tuple[
    np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray
]


def lowest_set_bit(words: np.ndarray) -> np.ndarray:
    """Index of the lowest set bit of each row of ``words`` (B, W) uint64; -1 for empty rows.

    Finds the first non-zero word, isolates its lowest bit with ``x & -x`` and reads
    the exponent of that power of two (exact in float64) with ``np.frexp``.
    """
    b, w = words.shape
    if w == 0 or b == 0:
        return np.full(b, -1, dtype=np.int64)
    nz = words != 0
    first = nz.argmax(axis=1)
    x = words[np.arange(b), first]
    low = x & (~x + np.uint64(1))
    exp = np.frexp(low.astype(np.float64))[1].astype(np.int64) - 1
    out = first.astype(np.int64) * 64 + exp
    out[x == 0] = -1
    return out


class CompiledMatcher:
    """Bitset index of a rule sequence over a schema's sensors (docs/design.md §3 match step).

    Args:
        rules: the rules; results are indices into this sequence.
        schema: gives the column order of batched states (``schema.sensor_names``).
        order: a :class:`~rulelang.resolution.Strategy` or its name (bits laid out in
            its :func:`priority_order`) or an explicit permutation of
            ``range(len(rules))``, highest priority first.

    Raises:
        ValueError: a rule conditions on a sensor the schema does not have.
    """

    def __init__(
        self,
        rules: Sequence[Rule],
        schema: Schema,
        *,
        order: Strategy | str | Sequence[int] = Strategy.STRENGTH,
    ) -> None:
        self.rules: tuple[Rule, ...] = tuple(rules)
        self.schema = schema
        n = len(self.rules)
        self.order: np.ndarray = _permutation(self.rules, order)
        self._order_list: list[int] = self.order.tolist()
        self.n_rules = n
        self.n_words = (n + 63) // 64
        lo, hi, constrained = _intervals(self.rules, self._order_list, schema.sensor_names)
        self._strength_prio = np.array(
            [max(self.rules[i].strength, 0.0) for i in self._order_list], dtype=np.float64
        )
        # single-state tables (Python ints), made on first use: batched runs never need them
        self._py_tables: list[tuple[str, dict[int, int], list[int], list[int]]] | None = None
        self._build_segments(lo, hi, constrained)
        self._build_dense()

    def _build_segments(self, lo: np.ndarray, hi: np.ndarray, constrained: np.ndarray) -> None:
        """Per constrained sensor its cut points and one bit row per segment, stacked."""
        n = self.n_rules
        self._cols: list[int] = []  # constrained columns, in schema order
        self._points: list[np.ndarray] = []
        self._row_base: list[int] = []
        row_blocks: list[np.ndarray] = []
        base = 0
        for k in range(constrained.shape[1]):
            ck = constrained[:, k]
            if not ck.any():
                continue
            pts, words = _segment_rows(lo[:, k], hi[:, k], ck, self.n_words)
            self._cols.append(k)
            self._points.append(pts)
            self._row_base.append(base)
            row_blocks.append(words)
            base += words.shape[0]
        self._rows = (
            np.concatenate(row_blocks)
            if row_blocks
            else np.zeros((0, self.n_words), dtype=np.uint64)
        )
        self._word0 = (
            np.ascontiguousarray(self._rows[:, 0]) if self.n_words else np.zeros(0, np.uint64)
        )
        self._all_int = (1 << n) - 1
        self._all_words = _pack(np.ones((1, n), dtype=bool), self.n_words)[0]
        self._cols_arr = np.asarray(self._cols, dtype=np.int64)
        self._all_cols = self._cols == list(range(constrained.shape[1]))

    def _build_dense(self) -> None:
        """Flat lookup table value -> global row, used when every span is small."""
        spans = [int(p[-1] - p[0]) + 1 for p in self._points]
        self._dense = all(s <= _DENSE_LIMIT for s in spans)
        if not self._dense or not self._points:
            return
        vmin = np.array([p[0] for p in self._points], dtype=np.int64)
        size = np.array(spans, dtype=np.int64)
        lut_base = np.concatenate([[0], np.cumsum(size + 2)[:-1]]).astype(np.int64)
        parts = []
        for pts, span, rb in zip(self._points, spans, self._row_base, strict=True):
            values = np.arange(pts[0] - 1, pts[0] + span + 1, dtype=np.int64)
            parts.append(rb + np.searchsorted(pts, values, side="right"))
        self._lut = np.concatenate(parts).astype(np.intp)
        self._vmin = vmin
        self._vmax_off = size  # offsets are clipped into [-1, size]
        self._lut_off = lut_base + 1

    # ---------------------------------------------------------------- batched

    def _check(self, states: np.ndarray) -> np.ndarray:
        x = np.asarray(states)
        if x.ndim != 2 or x.shape[1] != len(self.schema.sensors):
            raise ValueError(
                f"states must have shape (B, {len(self.schema.sensors)}), got {x.shape}"
            )
        return x.astype(np.int64, copy=False)

    def _row_index(self, x: np.ndarray) -> np.ndarray:
        """(B, S) readings -> (B, C) global row indices, C = constrained sensors."""
        sub = x if self._all_cols else x[:, self._cols_arr]
        if self._dense:
            off = sub - self._vmin
            np.minimum(off, self._vmax_off, out=off)
            np.maximum(off, -1, out=off)
            off += self._lut_off
            return self._lut.take(off)
        out = np.empty(sub.shape, dtype=np.intp)
        for j, pts in enumerate(self._points):
            out[:, j] = self._row_base[j] + np.searchsorted(pts, sub[:, j], side="right")
        return out

    def match_mask_batch(self, states: np.ndarray) -> np.ndarray:
        """All matching rules of each state: (B, W) uint64, bit p = priority position p."""
        x = self._check(states)
        b = x.shape[0]
        if not self._cols:
            return np.tile(self._all_words, (b, 1))
        g = self._row_index(x)
        m = self._rows[g[:, 0]]
        for j in range(1, g.shape[1]):
            np.bitwise_and(m, self._rows[g[:, j]], out=m)
        return m

    def jit_tables(self) -> JitTables | None:
        """The dense tables the numba kernels take (``rulelang._jit``), or None when
        they do not apply (no kernels, no rules, no constrained sensor, sparse tables)."""
        if not (self.n_rules and self._cols and self._dense and _use_jit()):
            return None
        return (
            self._cols_arr,
            self._vmin,
            np.asarray(self._vmax_off, dtype=np.int64),
            np.asarray(self._lut_off, dtype=np.int64),
            self._lut,
            self._rows,
            self.order,
        )

    def match_batch(self, states: np.ndarray) -> np.ndarray:
        """Winner (lowest priority position that matches) per state: (B,) original index or -1.

        Words are ANDed lazily in blocks of growing width (1, 8, 64, … words, the last
        block taking all the rest once it would cover half of them): a state
        whose block has a match is settled and drops out, so the work per state is
        about as many words as its winner's position needs, not all of them. When a
        block settles under 10% of the states left, the rest are likely frozen and
        the remaining words are done in one sweep.
        """
        x = self._check(states)
        b = x.shape[0]
        out = np.full(b, -1, dtype=np.int64)
        if self.n_rules == 0 or b == 0:
            return out
        if not self._cols:
            out[:] = self._order_list[0]
            return out
        tables = self.jit_tables()
        if tables is not None:
            from rulelang import _jit

            _jit.match_first_dense(np.ascontiguousarray(x), *tables, out)
            return out
        g = self._row_index(x)
        # Block 1: word 0 alone, from a contiguous 1-D copy (the cheapest gather).
        m0 = self._word0[g[:, 0]]
        for j in range(1, g.shape[1]):
            m0 &= self._word0[g[:, j]]
        pos = lowest_set_bit(m0[:, None])
        hit = pos >= 0
        out[hit] = self.order[pos[hit]]
        todo = np.flatnonzero(~hit)
        w0, width = 1, 8
        n_before, settled = b, int(hit.sum())
        while todo.size and w0 < self.n_words:
            # Under 10% settled: the rest are likely frozen, so finish in one sweep;
            # likewise when the next block would cover half the remaining words.
            if 10 * settled < n_before or w0 + 2 * width >= self.n_words:
                width = self.n_words - w0
            w1 = w0 + width
            gt = g[todo]
            m = self._rows[gt[:, 0], w0:w1]
            for j in range(1, gt.shape[1]):
                m &= self._rows[gt[:, j], w0:w1]
            pos = lowest_set_bit(m)
            hit = pos >= 0
            out[todo[hit]] = self.order[pos[hit] + 64 * w0]
            n_before, settled = todo.size, int(hit.sum())
            todo = todo[~hit]
            w0, width = w1, 8 * width
        return out

    def pick_random_batch(self, masks: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Strength-proportional draw among each row's matches, in priority order
        (:func:`rulelang.resolution.random_pick`); -1 if none.

        The matches of each row are packed left into a (B, K) array, K the largest
        match count, so the running sums are exactly those of the one-state draw.
        """
        b = masks.shape[0]
        out = np.full(b, -1, dtype=np.int64)
        if b == 0 or self.n_rules == 0:
            return out
        bits = np.unpackbits(
            np.ascontiguousarray(masks).view(np.uint8),
            axis=1,
            bitorder="little",
            count=self.n_rules,
        )
        rows, cols = np.nonzero(bits)
        if rows.size == 0:
            return out
        count = np.bincount(rows, minlength=b)
        start = np.concatenate([[0], np.cumsum(count)[:-1]])
        rank = np.arange(rows.size) - start[rows]
        k = int(count.max())
        w = np.zeros((b, k), dtype=np.float64)
        w[rows, rank] = self._strength_prio[cols]
        pos = np.zeros((b, k), dtype=np.int64)
        pos[rows, rank] = cols
        top = w.max(axis=1)
        np.divide(w, np.where(top > 0.0, top, 1.0)[:, None], out=w)
        cum = np.cumsum(w, axis=1)
        total = cum[:, -1]
        u = np.asarray(u, dtype=np.float64)
        above = cum > (u * total)[:, None]
        pick_w = np.where(above.any(axis=1), above.argmax(axis=1), count - 1)
        pick_u = np.minimum((u * count).astype(np.int64), np.maximum(count - 1, 0))
        pick = np.where(total > 0.0, pick_w, pick_u)
        hit = count > 0
        out[hit] = self.order[pos[hit, pick[hit]]]
        return out

    # ----------------------------------------------------------- single state

    @property
    def _py(self) -> list[tuple[str, dict[int, int], list[int], list[int]]]:
        """Per constrained sensor: name, value -> row int (dense domains), row ints, points."""
        if self._py_tables is None:
            tables = []
            names = self.schema.sensor_names
            for j, k in enumerate(self._cols):
                lo = self._row_base[j]
                pts = self._points[j]
                words = self._rows[lo : lo + pts.size + 1]
                ints = [int.from_bytes(r.tobytes(), "little") for r in words]
                d = self.schema.sensors[k].domain
                by_value: dict[int, int] = {}
                if (d.hi - d.lo) // d.step + 1 + len(d.extra) <= _DENSE_LIMIT:
                    dom = d.values
                    seg_of = np.searchsorted(pts, np.asarray(dom, dtype=np.int64), side="right")
                    by_value = {int(v): ints[int(i)] for v, i in zip(dom, seg_of, strict=True)}
                tables.append((names[k], by_value, ints, pts.tolist()))
            self._py_tables = tables
        return self._py_tables

    def mask(self, state: Mapping[str, int]) -> int:
        """Matching rules of one state as a Python int, bit p = priority position p."""
        m = self._all_int
        for name, by_value, ints, pts in self._py:
            v = state.get(name)
            if v is None:
                m &= ints[0]
            else:
                row = by_value.get(v)
                m &= ints[bisect_right(pts, v)] if row is None else row
            if not m:
                return 0
        return m

    def winner(self, state: Mapping[str, int]) -> int:
        """Index of the winning rule for one state, or -1 (fast: Python ints as bitsets)."""
        m = self.mask(state)
        if not m:
            return -1
        return self._order_list[(m & -m).bit_length() - 1]

    def matching(self, state: Mapping[str, int]) -> list[int]:
        """Indices of all rules matching one state, ascending."""
        m = self.mask(state)
        out = []
        while m:
            low = m & -m
            out.append(self._order_list[low.bit_length() - 1])
            m ^= low
        out.sort()
        return out

    def pick_random(self, state: Mapping[str, int], u: float) -> int:
        """Strength-proportional draw among one state's matches (same as the batched draw)."""
        m = self.mask(state)
        pos = []
        while m:
            low = m & -m
            pos.append(low.bit_length() - 1)
            m ^= low
        if not pos:
            return -1
        k = random_pick([float(self._strength_prio[p]) for p in pos], u)
        return self._order_list[pos[k]]


def _permutation(rules: Sequence[Rule], order: Strategy | str | Sequence[int]) -> np.ndarray:
    """A strategy's priority order of ``rules``, or an explicit permutation checked."""
    if isinstance(order, (str, Strategy)):
        return priority_order(rules, order)
    perm = np.asarray(order, dtype=np.int64)
    if sorted(perm.tolist()) != list(range(len(rules))):
        raise ValueError("order must be a permutation of the rule indices")
    return perm


def _intervals(
    rules: Sequence[Rule], order: Sequence[int], sensors: Sequence[str]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Effective interval per (rule in priority order, sensor), the intersection of its
    conditions (int64 extremes where it has none), and whether it has any.

    Raises:
        ValueError: a rule conditions on a sensor not in ``sensors``.
    """
    n = len(order)
    col = {s: k for k, s in enumerate(sensors)}
    lo = np.full((n, len(sensors)), np.iinfo(np.int64).min, dtype=np.int64)
    hi = np.full((n, len(sensors)), np.iinfo(np.int64).max, dtype=np.int64)
    constrained = np.zeros((n, len(sensors)), dtype=bool)
    ps: list[int] = []
    ks: list[int] = []
    los: list[int] = []
    his: list[int] = []
    for p, i in enumerate(order):
        for c in rules[i].conditions:
            k = col.get(c.sensor)
            if k is None:
                raise ValueError(f"rule {i} conditions on unknown sensor {c.sensor!r}")
            ps.append(p)
            ks.append(k)
            los.append(c.lo)
            his.append(c.hi)
    if ps:
        where = (np.asarray(ps, dtype=np.intp), np.asarray(ks, dtype=np.intp))
        constrained[where] = True
        np.maximum.at(lo, where, np.asarray(los, dtype=np.int64))
        np.minimum.at(hi, where, np.asarray(his, dtype=np.int64))
    return lo, hi, constrained


def _segment_rows(
    lo: np.ndarray, hi: np.ndarray, ck: np.ndarray, n_words: int
) -> tuple[np.ndarray, np.ndarray]:
    """One sensor's cut points (every ``lo`` and ``hi + 1`` of its non-empty intervals)
    and, per segment, the bit row of the rules it satisfies (those not constraining it
    included)."""
    nonempty = ck & (lo <= hi)
    pts = np.unique(np.concatenate([lo[nonempty], hi[nonempty] + 1]))
    if pts.size == 0:  # every constraint on this sensor is empty
        pts = np.zeros(1, dtype=np.int64)
    reps = np.concatenate([[pts[0] - 1], pts])  # one value inside each segment
    sat = (~ck)[None, :] | ((lo[None, :] <= reps[:, None]) & (reps[:, None] <= hi[None, :]))
    return pts, _pack(sat, n_words)


def _pack(bits: np.ndarray, n_words: int) -> np.ndarray:
    """(K, n) bool -> (K, n_words) little-endian uint64, bit j of the row = column j."""
    k, n = bits.shape
    padded = np.zeros((k, n_words * 64), dtype=bool)
    padded[:, :n] = bits
    packed = np.packbits(padded, axis=1, bitorder="little")
    return np.ascontiguousarray(packed).view("<u8").astype(np.uint64, copy=False)
