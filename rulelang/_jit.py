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


def _njit(fn: F) -> F:
    """``numba.njit(cache=True)`` when numba is installed, else the function itself."""
    if _numba is None:
        return fn
    try:
        out: F = _numba.njit(cache=True)(fn)
    except RuntimeError:  # no writable cache directory: compile in each process
        out = _numba.njit(fn)
    return out


def kernels_enabled() -> bool:
    """True when numba imported and ``RULELANG_JIT`` is not ``0``."""
    return AVAILABLE and os.environ.get("RULELANG_JIT", "") != "0"


@_njit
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
