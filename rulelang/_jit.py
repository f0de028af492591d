"""Optional numba kernel for the batched matcher's hot call (docs/design.md §3 match step).

:meth:`rulelang.matcher.CompiledMatcher.match_batch` is called once per simulator step
for every rule set in a batch; its numpy version makes a dozen small calls, so at the
batch sizes of an evolution it is bound by numpy's per-call overhead. The kernel
below does the same integer work (lookup of each constrained sensor's row, AND of
the rows' 64-bit words, lowest set bit) as one loop: integers only, so its answers
are exactly the numpy version's (``tests/rulelang/test_matcher.py`` checks it).

It is used when numba is installed (the ``fast`` extra) and the environment
variable ``RULELANG_JIT`` is not ``0``; this module, and numba, are imported on the
first batched match, so ``import rulelang`` stays numpy-only.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from types import ModuleType
from typing import Any, TypeVar

import numpy as np

__all__ = ["AVAILABLE", "infer_step", "kernels_enabled", "match_first_dense"]

F = TypeVar("F", bound=Callable[..., Any])


def _import_numba() -> ModuleType | None:
    try:
        import numba
    except ImportError:
        return None
    return numba


_numba = _import_numba()
AVAILABLE = _numba is not None


def _njit(fn: F, **options: Any) -> F:
    """``numba.njit(cache=True, **options)`` when numba is installed, else the function
    itself."""
    if _numba is None:
        return fn
    try:
        out: F = _numba.njit(cache=True, **options)(fn)
    except RuntimeError:  # no writable cache directory: compile in each process
        out = _numba.njit(**options)(fn)
    return out


def _njit_inline(fn: F) -> F:
    """:func:`_njit` with the function inlined into its numba callers (``inline="always"``):
    the small per-episode helpers of the stacked kernels, whose many array arguments
    would otherwise cost a reference count each per call."""
    return _njit(fn, inline="always")


def kernels_enabled() -> bool:
    """True when numba imported and ``RULELANG_JIT`` is not ``0``."""
    return AVAILABLE and os.environ.get("RULELANG_JIT", "") != "0"


@_njit_inline
def _first_match(
    x: np.ndarray,
    b: int,
    cols: np.ndarray,
    vmin: np.ndarray,
    vmax_off: np.ndarray,
    lut_off: np.ndarray,
    lut: np.ndarray,
    rows: np.ndarray,
    order: np.ndarray,
    g: np.ndarray,
) -> int:
    """The first rule (priority order) matching state ``x[b]``, or -1 (``g``: scratch)."""
    n_c = cols.shape[0]
    n_w = rows.shape[1]
    zero = np.uint64(0)
    one = np.uint64(1)
    for j in range(n_c):
        off = x[b, cols[j]] - vmin[j]
        if off > vmax_off[j]:
            off = vmax_off[j]
        if off < -1:
            off = -1
        g[j] = lut[off + lut_off[j]]
    for w in range(n_w):
        m = rows[g[0], w]
        for j in range(1, n_c):
            if m == zero:
                break
            m &= rows[g[j], w]
        if m != zero:
            low = m & (~m + one)
            p = 0
            while low > one:
                low >>= one
                p += 1
            pos = w * 64 + p
            if pos < order.shape[0]:
                return order[pos]
            return -1
    return -1


@_njit
def infer_step(
    x: np.ndarray,
    act: np.ndarray,
    pending: np.ndarray,
    pos: np.ndarray,
    flat: np.ndarray,
    offset: np.ndarray,
    lengths: np.ndarray,
    cur_entry: np.ndarray,
    cols: np.ndarray,
    vmin: np.ndarray,
    vmax_off: np.ndarray,
    lut_off: np.ndarray,
    lut: np.ndarray,
    rows: np.ndarray,
    order: np.ndarray,
    firings: np.ndarray,
    total: np.ndarray,
    default: np.ndarray,
    out: np.ndarray,
    unmatched: np.ndarray,
) -> tuple[int, int]:
    """One :meth:`rulelang.inference.BatchInference.step` for the episodes a shared-set
    rule decides (strength strategy): continue pending sequences, match, fire.

    Episodes in ascending order, as the numpy code. The active episodes nothing
    matched are listed in ``unmatched`` (their count is returned first) for the
    caller's covering / frozen-state handling; the second value is the change in the
    number of episodes in the middle of a sequence.
    """
    n_b = x.shape[0]
    n_a = default.shape[0]
    g = np.empty(cols.shape[0], dtype=np.int64)
    n_un = 0
    d_pend = 0
    for b in range(n_b):
        for a in range(n_a):
            out[b, a] = default[a]
        if not act[b]:
            continue
        e = pending[b]
        if e >= 0:
            row = offset[e] + pos[b]
            for a in range(n_a):
                out[b, a] = flat[row, a]
            pos[b] += 1
            if pos[b] >= lengths[e]:
                pending[b] = -1
                d_pend -= 1
            continue
        win = _first_match(x, b, cols, vmin, vmax_off, lut_off, lut, rows, order, g)
        if win < 0:
            unmatched[n_un] = b
            n_un += 1
            continue
        e = cur_entry[win]
        firings[b, e] += 1
        total[b] += 1
        row = offset[e]
        for a in range(n_a):
            out[b, a] = flat[row, a]
        if lengths[e] > 1:
            pending[b] = e
            pos[b] = 1
            d_pend += 1
    return n_un, d_pend


@_njit
def match_first_dense(
    x: np.ndarray,
    cols: np.ndarray,
    vmin: np.ndarray,
    vmax_off: np.ndarray,
    lut_off: np.ndarray,
    lut: np.ndarray,
    rows: np.ndarray,
    order: np.ndarray,
    out: np.ndarray,
) -> None:
    """``out[b]`` = original index of the first rule (priority order) matching state ``b``,
    or -1; the dense-table layout of :class:`~rulelang.matcher.CompiledMatcher`.

    Args:
        x: (B, S) int64 states; cols: the C constrained columns; vmin, vmax_off,
            lut_off: per constrained column, the table offsets (as in ``_row_index``);
        lut: value -> global row; rows: (R, W) uint64 bit rows; order: priority -> rule.
    """
    g = np.empty(cols.shape[0], dtype=np.int64)
    for b in range(x.shape[0]):
        out[b] = _first_match(x, b, cols, vmin, vmax_off, lut_off, lut, rows, order, g)


# ----------------------------------------------------------------- stacked rule tables
#
# Many rule sets in one set of flat arrays (``rulelang.stacked``): every rule set (a
# "table") has its own bitset index, built by :func:`table_sizes` / :func:`table_fill`
# in the layout of :class:`~rulelang.matcher.CompiledMatcher` (segments of each
# constrained sensor's value line, a dense value -> row lookup, bit p = priority
# position p), so :func:`table_match` answers what ``CompiledMatcher.match_batch``
# answers for that set.

_DENSE_SPAN = 1 << 16  # rulelang.matcher._DENSE_LIMIT
_INT_MIN = np.iinfo(np.int64).min
_INT_MAX = np.iinfo(np.int64).max
#: lowest set bit of a 64-bit word by a de Bruijn multiply (no loop, exact)
_DEBRUIJN = np.uint64(0x022FDD63CC95386D)
_DEBRUIJN_TABLE = np.zeros(64, dtype=np.int64)
for _i in range(64):
    _DEBRUIJN_TABLE[((1 << _i) * 0x022FDD63CC95386D % (1 << 64)) >> 58] = _i
del _i


@_njit_inline
def lowest_bit(m: np.uint64) -> int:
    """Index of the lowest set bit of a non-zero word."""
    low = m & (~m + np.uint64(1))
    return _DEBRUIJN_TABLE[(low * _DEBRUIJN) >> np.uint64(58)]


@_njit
def _table_intervals(
    t: int,
    n_sensors: int,
    t_rule_off: np.ndarray,
    t_rules: np.ndarray,
    u_cond_off: np.ndarray,
    cond_col: np.ndarray,
    cond_lo: np.ndarray,
    cond_hi: np.ndarray,
    t_strength: np.ndarray,
    order: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Table ``t``'s priority order (written to ``order``, a stable sort by strength,
    highest first) and its effective interval per (priority position, sensor): the
    intersection of the rule's conditions on it, and whether it has any. ``t_rules``
    gives each of the table's rules its conditions (``u_cond_off`` ...), ``t_strength``
    its strength."""
    r0 = t_rule_off[t]
    n = t_rule_off[t + 1] - r0
    key = np.empty(n)
    for i in range(n):
        key[i] = -t_strength[r0 + i]
    perm = np.argsort(key, kind="mergesort")
    lo = np.full((n, n_sensors), _INT_MIN, dtype=np.int64)
    hi = np.full((n, n_sensors), _INT_MAX, dtype=np.int64)
    con = np.zeros((n, n_sensors), dtype=np.bool_)
    for p in range(n):
        order[r0 + p] = perm[p]
        u = t_rules[r0 + perm[p]]
        for c in range(u_cond_off[u], u_cond_off[u + 1]):
            k = cond_col[c]
            con[p, k] = True
            if cond_lo[c] > lo[p, k]:
                lo[p, k] = cond_lo[c]
            if cond_hi[c] < hi[p, k]:
                hi[p, k] = cond_hi[c]
    return lo, hi, con


@_njit
def _cut_points(lo: np.ndarray, hi: np.ndarray, con: np.ndarray, k: int) -> np.ndarray:
    """Sorted distinct ``lo`` and ``hi + 1`` of the non-empty intervals on sensor ``k``
    (``[0]`` when there are none), as ``CompiledMatcher`` cuts the value line."""
    n = lo.shape[0]
    buf = np.empty(2 * n, dtype=np.int64)
    m = 0
    for p in range(n):
        if con[p, k] and lo[p, k] <= hi[p, k]:
            buf[m] = lo[p, k]
            buf[m + 1] = hi[p, k] + 1
            m += 2
    if m == 0:
        return np.zeros(1, dtype=np.int64)
    return np.unique(buf[:m])


@_njit
def table_sizes(
    n_sensors: int,
    t_rule_off: np.ndarray,
    t_rules: np.ndarray,
    u_cond_off: np.ndarray,
    cond_col: np.ndarray,
    cond_lo: np.ndarray,
    cond_hi: np.ndarray,
    t_strength: np.ndarray,
    order: np.ndarray,
    sizes: np.ndarray,
) -> bool:
    """Per table: constrained sensors, bitset rows (segments) and lookup entries into
    ``sizes`` (T, 3), the priority orders into ``order``; False when some sensor's
    cut points span more than the dense limit (then the tables do not apply)."""
    for t in range(t_rule_off.shape[0] - 1):
        lo, hi, con = _table_intervals(
            t,
            n_sensors,
            t_rule_off,
            t_rules,
            u_cond_off,
            cond_col,
            cond_lo,
            cond_hi,
            t_strength,
            order,
        )
        n_c = 0
        n_r = 0
        n_l = 0
        for k in range(n_sensors):
            if not con[:, k].any():
                continue
            pts = _cut_points(lo, hi, con, k)
            span = pts[-1] - pts[0] + 1
            if span > _DENSE_SPAN:
                return False
            n_c += 1
            n_r += pts.shape[0] + 1
            n_l += span + 2
        sizes[t, 0] = n_c
        sizes[t, 1] = n_r
        sizes[t, 2] = n_l
    return True


@_njit
def table_fill(
    n_sensors: int,
    t_rule_off: np.ndarray,
    t_rules: np.ndarray,
    u_cond_off: np.ndarray,
    cond_col: np.ndarray,
    cond_lo: np.ndarray,
    cond_hi: np.ndarray,
    t_strength: np.ndarray,
    order: np.ndarray,
    t_col_off: np.ndarray,
    t_row_base: np.ndarray,
    t_words: np.ndarray,
    lut_base: np.ndarray,
    c_col: np.ndarray,
    c_vmin: np.ndarray,
    c_vmax_off: np.ndarray,
    c_lut_off: np.ndarray,
    lut: np.ndarray,
    rows: np.ndarray,
) -> None:
    """Fill the tables :func:`table_sizes` measured: per constrained sensor of table t
    (``c_*`` from ``t_col_off[t]``) its column, value offsets and lookup start; the
    lookup ``lut`` (value -> table-local row) and the bit rows (``rows`` from
    ``t_row_base[t]``, ``t_words[t]`` words a row)."""
    for t in range(t_rule_off.shape[0] - 1):
        n = t_rule_off[t + 1] - t_rule_off[t]
        lo, hi, con = _table_intervals(
            t,
            n_sensors,
            t_rule_off,
            t_rules,
            u_cond_off,
            cond_col,
            cond_lo,
            cond_hi,
            t_strength,
            order,
        )
        n_w = t_words[t]
        j = t_col_off[t]
        row = 0  # table-local row of the sensor's first segment
        lb = lut_base[t]
        for k in range(n_sensors):
            if not con[:, k].any():
                continue
            pts = _cut_points(lo, hi, con, k)
            n_seg = pts.shape[0] + 1
            span = pts[-1] - pts[0] + 1
            c_col[j] = k
            c_vmin[j] = pts[0]
            c_vmax_off[j] = span
            c_lut_off[j] = lb + 1
            # value v = pts[0] - 1 + q  ->  row + (number of cut points <= v)
            s = 0
            for q in range(span + 2):
                v = pts[0] - 1 + q
                while s < pts.shape[0] and pts[s] <= v:
                    s += 1
                lut[lb + q] = row + s
            lb += span + 2
            # rules not constraining k: their bit in every segment
            base = t_row_base[t] + row * n_w
            for p in range(n):
                if not con[p, k]:
                    for g in range(n_seg):
                        rows[base + g * n_w + p // 64] |= np.uint64(1) << np.uint64(p % 64)
                elif lo[p, k] <= hi[p, k]:
                    # segments g whose first value pts[g - 1] lies in [lo, hi]
                    g0 = np.searchsorted(pts, lo[p, k]) + 1
                    g1 = np.searchsorted(pts, hi[p, k] + 1)
                    for g in range(g0, g1 + 1):
                        rows[base + g * n_w + p // 64] |= np.uint64(1) << np.uint64(p % 64)
            row += n_seg
            j += 1


@_njit_inline
def table_match(
    t: int,
    x: np.ndarray,
    b: int,
    t_rule_off: np.ndarray,
    order: np.ndarray,
    t_col_off: np.ndarray,
    t_row_base: np.ndarray,
    t_words: np.ndarray,
    c_col: np.ndarray,
    c_vmin: np.ndarray,
    c_vmax_off: np.ndarray,
    c_lut_off: np.ndarray,
    lut: np.ndarray,
    rows: np.ndarray,
    g: np.ndarray,
) -> int:
    """The first rule of table ``t`` (priority order) matching state ``x[b]``, as its index
    in the table's rule set (original order), or -1. ``g``: scratch of at least as many
    entries as the table has constrained sensors."""
    r0 = t_rule_off[t]
    n = t_rule_off[t + 1] - r0
    if n == 0:
        return -1
    j0 = t_col_off[t]
    n_c = t_col_off[t + 1] - j0
    if n_c == 0:  # no rule conditions on anything: the first in priority order fires
        return order[r0]
    n_w = t_words[t]
    base = t_row_base[t]
    zero = np.uint64(0)
    for j in range(n_c):
        jj = j0 + j
        off = x[b, c_col[jj]] - c_vmin[jj]
        if off > c_vmax_off[jj]:
            off = c_vmax_off[jj]
        if off < -1:
            off = -1
        g[j] = base + lut[off + c_lut_off[jj]] * n_w
    for w in range(n_w):
        m = rows[g[0] + w]
        for j in range(1, n_c):
            if m == zero:
                break
            m &= rows[g[j] + w]
        if m != zero:
            p = w * 64 + lowest_bit(m)
            if p < n:
                return order[r0 + p]
            return -1
    return -1


# ------------------------------------------------------------ deciding from the tables
#
# One episode's step of :class:`~rulelang.inference.BatchInference` for the strength
# strategy (no partial matching), from the stacked tables: a pending sequence goes on;
# else the episode's rule set matches (its winner outranks the covering rules, strength
# 0, unless its strength is negative: then a matching cover fires instead); else its own
# covering rules (creation order); else the frozen-state answer: nothing (policy
# ``none``), an R0 rule (the subtask), or a new covering rule, which the caller makes
# with :func:`add_cover` once it has drawn the rule's action from the episode's stream.
# The argument tuples are built by ``rulelang.stacked.StackedRules``.

#: ``g_r0`` codes: the frozen state goes straight to covering; nothing fires
R0_NONE = -1
FROZEN_NOTHING = -3
#: :func:`decide`'s answers: the action is in ``out``; a covering rule is needed
DECIDED = 0
NEEDS_COVER = 1


@_njit_inline
def _fire(
    u: int,
    b: int,
    out: np.ndarray,
    ob: int,
    acts: tuple,
    eps: tuple,
) -> None:
    """Act with unique rule ``u``'s first action; a longer sequence becomes pending."""
    u_act_off, u_act_len, act_rows, _default = acts
    ep_pend, ep_pos = eps[1], eps[2]
    row = u_act_off[u]
    for a in range(act_rows.shape[1]):
        out[ob, a] = act_rows[row, a]
    if u_act_len[u] > 1:
        ep_pend[b] = u
        ep_pos[b] = 1


@_njit_inline
def _match(t: int, x: np.ndarray, b: int, tables: tuple, g: np.ndarray) -> int:
    """:func:`table_match` of table ``t`` for state ``x[b]``, from the stacked tables."""
    t_rule_off, _t_rules, order, t_col_off, t_row_base, t_words = tables[:6]
    c_col, c_vmin, c_vmax_off, c_lut_off, lut, rows = tables[6:12]
    return table_match(
        t,
        x,
        b,
        t_rule_off,
        order,
        t_col_off,
        t_row_base,
        t_words,
        c_col,
        c_vmin,
        c_vmax_off,
        c_lut_off,
        lut,
        rows,
        g,
    )


@_njit_inline
def _go_on(b: int, out: np.ndarray, ob: int, acts: tuple, eps: tuple) -> None:
    """The next action of episode ``b``'s pending sequence into ``out[ob]``."""
    u_act_off, u_act_len, act_rows = acts[0], acts[1], acts[2]
    ep_pend, ep_pos = eps[1], eps[2]
    u = ep_pend[b]
    row = u_act_off[u] + ep_pos[b]
    for a in range(act_rows.shape[1]):
        out[ob, a] = act_rows[row, a]
    ep_pos[b] += 1
    if ep_pos[b] >= u_act_len[u]:
        ep_pend[b] = -1


@_njit_inline
def _fire_set(
    t: int, w: int, b: int, out: np.ndarray, ob: int, tables: tuple, acts: tuple, eps: tuple
) -> None:
    """Fire rule ``w`` of table ``t`` (the episode's rule set) and count it."""
    t_rule_off, t_rules = tables[0], tables[1]
    total, ep_fire_base, set_fire = eps[3], eps[4], eps[5]
    set_fire[ep_fire_base[b] + w] += 1
    total[b] += 1
    _fire(t_rules[t_rule_off[t] + w], b, out, ob, acts, eps)


@_njit_inline
def _own_cover(x: np.ndarray, b: int, out: np.ndarray, ob: int, eps: tuple, covers: tuple) -> bool:
    """Fire episode ``b``'s first covering rule (creation order) that matches ``x[b]``;
    False when none does."""
    total, ep_cov_head = eps[3], eps[7]
    cv_lo, cv_hi, cv_next, cv_act, cv_fire = covers[:5]
    c = ep_cov_head[b]
    while c >= 0:
        ok = True
        for k in range(cv_lo.shape[1]):
            v = x[b, k]
            if v < cv_lo[c, k] or v > cv_hi[c, k]:
                ok = False
                break
        if ok:
            cv_fire[c] += 1
            total[b] += 1
            for a in range(cv_act.shape[1]):
                out[ob, a] = cv_act[c, a]
            return True
        c = cv_next[c]
    return False


@_njit_inline
def _frozen(
    x: np.ndarray,
    b: int,
    out: np.ndarray,
    ob: int,
    tables: tuple,
    acts: tuple,
    groups: tuple,
    eps: tuple,
    g: np.ndarray,
) -> int:
    """The frozen-state answer of episode ``b``: nothing (the default action), an R0 rule
    (the subtask), or :data:`NEEDS_COVER`."""
    t_rule_off, t_rules = tables[0], tables[1]
    g_r0, g_r0_base = groups[1], groups[3]
    grp = eps[0][b]
    total, r0_fired = eps[3], eps[6]
    r0 = g_r0[grp]
    if r0 == FROZEN_NOTHING:
        default = acts[3]
        for a in range(default.shape[0]):
            out[ob, a] = default[a]
        return DECIDED
    if r0 >= 0:
        w = _match(r0, x, b, tables, g)
        if w >= 0:
            r0_fired[g_r0_base[grp] + w] = True
            total[b] += 1
            _fire(t_rules[t_rule_off[r0] + w], b, out, ob, acts, eps)
            return DECIDED
    return NEEDS_COVER


@_njit_inline
def decide(
    x: np.ndarray,
    b: int,
    out: np.ndarray,
    ob: int,
    tables: tuple,
    acts: tuple,
    groups: tuple,
    eps: tuple,
    covers: tuple,
    g: np.ndarray,
) -> int:
    """Episode ``b``'s action for state ``x[b]`` into ``out[ob]``, with the firing counts;
    :data:`NEEDS_COVER` when it is a new covering rule (``out`` untouched)."""
    t_rule_off, t_strength = tables[0], tables[12]
    ep_group, ep_pend, ep_cov_head = eps[0], eps[1], eps[7]
    if ep_pend[b] >= 0:  # the rest of a sequence
        _go_on(b, out, ob, acts, eps)
        return DECIDED
    t = groups[0][ep_group[b]]
    w = _match(t, x, b, tables, g)
    # A matching rule of strength >= 0 outranks every covering rule (strength 0, made
    # later); one of negative strength fires only if none of the episode's covers match.
    if w >= 0 and (t_strength[t_rule_off[t] + w] >= 0.0 or ep_cov_head[b] < 0):
        _fire_set(t, w, b, out, ob, tables, acts, eps)
        return DECIDED
    if _own_cover(x, b, out, ob, eps, covers):
        return DECIDED
    if w >= 0:  # negative strength, and no cover matches
        _fire_set(t, w, b, out, ob, tables, acts, eps)
        return DECIDED
    return _frozen(x, b, out, ob, tables, acts, groups, eps, g)


@_njit_inline
def add_cover(
    x: np.ndarray,
    b: int,
    out: np.ndarray,
    ob: int,
    picks: np.ndarray,
    domains: tuple,
    groups: tuple,
    eps: tuple,
    covers: tuple,
) -> int:
    """Make episode ``b``'s covering rule for state ``x[b]`` (``rulelang.engine.
    make_cover_rule``: each sensor not excluded whose reading lies in its domain's range
    gets the domain values around the reading, ``window`` more on each side; action
    variable ``a`` gets its domain's value number ``picks[a]``), fire it, and return its
    number. The cover arrays must have room for it."""
    dom_off, dom_vals, adom_off, adom_vals = domains
    g_cfg, cfg_window, cfg_exclude = groups[2], groups[4], groups[5]
    ep_group, total, ep_cov_head, ep_cov_tail = eps[0], eps[3], eps[7], eps[8]
    cv_lo, cv_hi, cv_next, cv_act, cv_fire, cv_count, cv_ep = covers
    c = cv_count[0]
    cv_count[0] = c + 1
    cv_ep[c] = b
    cfg = g_cfg[ep_group[b]]
    win = cfg_window[cfg]
    for k in range(cv_lo.shape[1]):
        cv_lo[c, k] = _INT_MIN
        cv_hi[c, k] = _INT_MAX
        if cfg_exclude[cfg, k]:
            continue
        v = x[b, k]
        d0 = dom_off[k]
        n_v = dom_off[k + 1] - d0
        vals = dom_vals[d0 : d0 + n_v]
        if v < vals[0] or v > vals[n_v - 1]:
            continue
        lo_k = np.searchsorted(vals, v, side="right") - 1 - win
        hi_k = np.searchsorted(vals, v, side="left") + win
        cv_lo[c, k] = vals[max(lo_k, 0)]
        cv_hi[c, k] = vals[min(hi_k, n_v - 1)]
    for a in range(cv_act.shape[1]):
        cv_act[c, a] = adom_vals[adom_off[a] + picks[a]]
        out[ob, a] = cv_act[c, a]
    cv_next[c] = -1
    cv_fire[c] = 1
    total[b] += 1
    if ep_cov_head[b] < 0:
        ep_cov_head[b] = c
    else:
        cv_next[ep_cov_tail[b]] = c
    ep_cov_tail[b] = c
    return c
