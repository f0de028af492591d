"""numpy's PCG64 streams inside numba kernels: the same numbers as ``np.random.Generator``.

A stream is six uint64 words, ``(state_hi, state_lo, inc_hi, inc_lo, has_uint32,
uinteger)``: the 128-bit LCG state and increment of numpy's ``PCG64`` and its buffered
32-bit half (:func:`robotsim.streams.pack_state` reads them from a bit generator). On it,

- :func:`next_uint64` is ``PCG64.random_raw()`` (the LCG step, then the XSL-RR output);
- :func:`next_double` is ``Generator.random()`` (the top 53 bits over 2**53);
- :func:`standard_normal` is ``Generator.standard_normal()`` (numpy's 256-level ziggurat
  with its tables, taken from numba's copy of them, and its exponential tail);
- :func:`integers` is ``Generator.integers(n)`` for ``1 <= n < 2**32`` (Lemire's
  multiply-shift on 32-bit draws, rejecting below the threshold, as numpy does; a
  32-bit draw takes the buffered half of the last 64-bit one first).

The simulator draws an episode's sensor noise lazily with them (only for the steps the
episode lives), and the rule-controlled episode loop draws covering rules' actions from
the episode's controller stream. :func:`matches_numpy` checks the whole set against
numpy once per process; callers use the kernels only where it holds.

This module needs numba (it is imported by the kernels' callers only when numba is
installed): the 128-bit multiply is an LLVM intrinsic.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from robotsim.streams import pack_state

__all__ = [
    "ZIGGURAT",
    "integers",
    "matches_numpy",
    "next_double",
    "next_uint32",
    "next_uint64",
    "standard_normal",
]

_MULT_HI = np.uint64(0x2360ED051FC65DA4)  # PCG's default 128-bit multiplier
_MULT_LO = np.uint64(0x4385DF649FCCF645)


def _ziggurat() -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    """numpy's ziggurat tables for doubles (ki, wi, fi, r, 1/r), as numba ships them."""
    from numba.np.random import _constants as z

    return (
        np.ascontiguousarray(z.ki_double, dtype=np.uint64),
        np.ascontiguousarray(z.wi_double, dtype=np.float64),
        np.ascontiguousarray(z.fi_double, dtype=np.float64),
        float(z.ziggurat_nor_r),
        float(z.ziggurat_nor_inv_r),
    )


#: the tables :func:`standard_normal` takes: ``(ki, wi, fi, r, 1 / r)``
ZIGGURAT = _ziggurat()


@intrinsic
def _mul128(typingctx: Any, ahi: Any, alo: Any, bhi: Any, blo: Any) -> Any:
    """``(a * b) mod 2**128`` of two 128-bit numbers given as (hi, lo) uint64 halves."""
    sig = types.UniTuple(types.uint64, 2)(types.uint64, types.uint64, types.uint64, types.uint64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        i128 = ir.IntType(128)
        i64 = ir.IntType(64)
        sh = ir.Constant(i128, 64)
        ah, al, bh, bl = args
        a = builder.or_(builder.shl(builder.zext(ah, i128), sh), builder.zext(al, i128))
        b = builder.or_(builder.shl(builder.zext(bh, i128), sh), builder.zext(bl, i128))
        p = builder.mul(a, b)
        hi = builder.trunc(builder.lshr(p, sh), i64)
        lo = builder.trunc(p, i64)
        return context.make_tuple(builder, signature.return_type, (hi, lo))

    return sig, codegen


@njit(cache=True, inline="always")
def next_uint64(st: np.ndarray, k: int) -> np.uint64:
    """The next 64-bit output of stream ``st[k]`` (``PCG64.random_raw()``)."""
    hi: np.uint64
    lo: np.uint64
    hi, lo = _mul128(st[k, 0], st[k, 1], _MULT_HI, _MULT_LO)  # type: ignore[call-arg]
    lo2 = lo + st[k, 3]
    carry = np.uint64(1) if lo2 < lo else np.uint64(0)
    hi2 = hi + st[k, 2] + carry
    st[k, 0] = hi2
    st[k, 1] = lo2
    x = hi2 ^ lo2
    rot = hi2 >> np.uint64(58)
    return (x >> rot) | (x << ((np.uint64(64) - rot) & np.uint64(63)))


@njit(cache=True, inline="always")
def next_uint32(st: np.ndarray, k: int) -> np.uint64:
    """The next 32-bit output (numpy's buffered halves: low half first, then high)."""
    if st[k, 4]:
        st[k, 4] = np.uint64(0)
        return st[k, 5]
    v = next_uint64(st, k)
    st[k, 4] = np.uint64(1)
    st[k, 5] = v >> np.uint64(32)
    return v & np.uint64(0xFFFFFFFF)


@njit(cache=True, inline="always")
def next_double(st: np.ndarray, k: int) -> float:
    """``Generator.random()``: a double in [0, 1) from the top 53 bits."""
    return np.float64(np.int64(next_uint64(st, k) >> np.uint64(11))) * (1.0 / 9007199254740992.0)


@njit(cache=True, inline="always")
def integers(st: np.ndarray, k: int, n: int) -> int:
    """``Generator.integers(n)`` for ``1 <= n < 2**32``: uniform in ``0 .. n-1``."""
    rng = np.uint64(n - 1)
    if rng == np.uint64(0):
        return 0
    excl = np.uint64(n)
    m = next_uint32(st, k) * excl
    left = m & np.uint64(0xFFFFFFFF)
    if left < excl:
        threshold = (np.uint64(0xFFFFFFFF) - rng) % excl
        while left < threshold:
            m = next_uint32(st, k) * excl
            left = m & np.uint64(0xFFFFFFFF)
    return int(np.int64(m >> np.uint64(32)))


@njit(cache=True, inline="always")
def standard_normal(
    st: np.ndarray,
    k: int,
    ki: np.ndarray,
    wi: np.ndarray,
    fi: np.ndarray,
    r: float,
    inv_r: float,
) -> float:
    """``Generator.standard_normal()``: the ziggurat (:data:`ZIGGURAT` tables)."""
    while True:
        bits = next_uint64(st, k)
        idx = bits & np.uint64(0xFF)
        bits >>= np.uint64(8)
        sign = bits & np.uint64(1)
        rabs = (bits >> np.uint64(1)) & np.uint64(0x000FFFFFFFFFFFFF)
        x = np.float64(np.int64(rabs)) * wi[idx]
        if sign:
            x = -x
        if rabs < ki[idx]:
            return x
        if idx == 0:  # the tail beyond r
            while True:
                xx = -inv_r * np.log1p(-next_double(st, k))
                yy = -np.log1p(-next_double(st, k))
                if yy + yy > xx * xx:
                    if (rabs >> np.uint64(8)) & np.uint64(1):
                        return -(r + xx)
                    return r + xx
        elif (fi[idx - 1] - fi[idx]) * next_double(st, k) + fi[idx] < np.exp(-0.5 * x * x):
            return x


@njit(cache=True)
def _draw_all(st: np.ndarray, ns: np.ndarray, kinds: np.ndarray, out: np.ndarray) -> None:
    ki, wi, fi, r, inv_r = ZIGGURAT
    for i in range(ns.shape[0]):
        if kinds[i] == 0:
            out[i] = integers(st, 0, ns[i])
        elif kinds[i] == 1:
            out[i] = next_double(st, 0)
        else:
            out[i] = standard_normal(st, 0, ki, wi, fi, r, inv_r)


def _numpy_draw(gen: np.random.Generator, kind: int, n: int) -> float:
    if kind == 0:
        return float(gen.integers(n))
    return float(gen.random() if kind == 1 else gen.standard_normal())


@cache
def matches_numpy() -> bool:
    """True when these kernels draw numpy's numbers here: a mixed sequence of integers,
    doubles and normals (tails included) from a few seeds, compared bit for bit."""
    mix = np.random.default_rng(20_261_221)
    for seed in range(3):
        bg = np.random.PCG64(seed)
        gen = np.random.Generator(bg)
        m = 12_000
        ns = mix.choice(np.array([1, 2, 3, 7, 23, 101, 2**31 + 11]), size=m).astype(np.int64)
        kinds = mix.choice(np.array([0, 1, 2, 2, 2]), size=m).astype(np.int64)
        st = pack_state(bg)[None, :].copy()
        got = np.empty(m)
        _draw_all(st, ns, kinds, got)
        want = np.array(
            [_numpy_draw(gen, k, n) for n, k in zip(ns.tolist(), kinds.tolist(), strict=True)]
        )
        if got.tobytes() != want.tobytes() or pack_state(bg).tobytes() != st[0].tobytes():
            return False
    return True
