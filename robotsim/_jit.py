"""Optional numba kernels for the simulator's hot loops: the ray walk (SPEC §2) and the
object's path (SPEC D11).

Each kernel is a plain loop doing the numpy reference's IEEE operations one value at a
time, in the same order, so the results are the very same floats (no fastmath: LLVM
then neither reorders nor contracts ``a * b + c`` into an FMA). Ties and signed zeros
follow numpy: ``np.minimum(a, b)`` and ``np.maximum(a, b)`` return ``b`` when
``a == b``, ``np.mod`` is numpy's floored remainder built on ``fmod``.

This module imports numba at import time; :mod:`robotsim.sensors` and
:mod:`robotsim.target` import it on their first call (see :func:`kernels_enabled`),
so ``import robotsim`` stays numpy-only. Without numba the kernels are the plain
Python functions below (correct, but slow: the simulator then uses its numpy code).
``cache=True`` keeps the machine code next to this file (``__pycache__``), or, where
that is not writable (a read-only site-packages), in numba's user cache directory
``~/.cache/numba``; ``NUMBA_CACHE_DIR`` overrides both; with neither writable the
kernels are compiled in every process (about 2 s).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from functools import cache
from types import ModuleType
from typing import Any, TypeVar

import numpy as np

__all__ = [
    "AVAILABLE",
    "kernels_enabled",
    "numpy_mod",
    "object_paths_kernel",
    "trig_matches_numpy",
    "walk_rays_kernel",
]

F = TypeVar("F", bound=Callable[..., Any])


def _import_numba() -> ModuleType | None:
    """numba, or None when the optional ``fast`` extra is not installed."""
    try:
        import numba
    except ImportError:
        return None
    return numba


_numba = _import_numba()
AVAILABLE = _numba is not None

_DEG = math.pi / 180.0
_TINY = 1e-300


def _njit(fn: F) -> F:
    """``numba.njit(cache=True)`` when numba is installed, else the function itself.

    With no writable cache directory at all (numba raises at decoration), the kernels
    are compiled in each process instead.
    """
    if _numba is None:
        return fn
    try:
        out: F = _numba.njit(cache=True)(fn)
    except RuntimeError:  # "cannot cache function ...: no locator available"
        out = _numba.njit(fn)
    return out


def kernels_enabled() -> bool:
    """True when numba imported and the environment variable ``ROBOTSIM_JIT`` is not ``0``."""
    return AVAILABLE and os.environ.get("ROBOTSIM_JIT", "") != "0"


@_njit
def _min(a: float, b: float) -> float:
    """``np.minimum`` on two floats: NaN propagates, ``b`` on ties (so ``min(0., -0.) = -0.``)."""
    return a if (a < b or a != a) else b


@_njit
def _max(a: float, b: float) -> float:
    """``np.maximum`` on two floats: NaN propagates, ``b`` on ties."""
    return a if (a > b or a != a) else b


@_njit
def numpy_mod(a: float, b: float) -> float:
    """``np.mod(a, b)`` (numpy's ``npy_divmod`` remainder): ``fmod`` moved to ``b``'s sign."""
    mod = np.fmod(a, b)
    if b == 0.0:
        return mod
    if mod != 0.0:
        if (b < 0.0) != (mod < 0.0):
            mod += b
    else:
        mod = np.copysign(0.0, b)
    return mod


@_njit
def _floor_divide(a: float, b: float) -> float:
    """``np.floor_divide(a, b)`` (numpy's ``npy_divmod`` quotient), for ``b != 0``."""
    mod = np.fmod(a, b)
    div = (a - mod) / b
    if mod != 0.0 and (b < 0.0) != (mod < 0.0):
        div -= 1.0
    if div != 0.0:
        floordiv = np.floor(div)
        if div - floordiv > 0.5:
            floordiv += 1.0
        return floordiv
    return np.copysign(0.0, a / b)


@_njit
def walk_rays_kernel(
    flat: np.ndarray,
    plane: int,
    stride: int,
    c: float,
    episode: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    dx_all: np.ndarray,
    dy_all: np.ndarray,
    length: np.ndarray,
    out: np.ndarray,
) -> None:
    """``robotsim.sensors._walk_rays`` one ray at a time, into ``out``.

    ``dx_all``, ``dy_all`` are the numpy-computed direction cosines; ``length`` and the
    other per-ray inputs are ``(N,)`` arrays. Crossing times are ``(b - x) / d`` with the
    boundary ``b`` a running sum, x stepping first on ties; the reported time is
    ``np.minimum(tmx, tmy)`` as in the numpy walk. Cell reads clip like ``take``.
    """
    last = flat.shape[0] - 1
    for i in range(x.shape[0]):
        xi = x[i]
        yi = y[i]
        ix = np.int64(math.floor(xi / c))
        iy = np.int64(math.floor(yi / c))
        cell = episode[i] * plane + (1 + stride) + iy * stride + ix
        if flat[min(max(cell, 0), last)]:
            out[i] = 0.0
            continue
        dx = dx_all[i]
        dy = dy_all[i]
        if dx == 0.0:
            dx = _TINY
        if dy == 0.0:
            dy = _TINY
        if dx > 0.0:
            bx = np.float64(ix + 1) * c
            sbx = c
            scx = 1
        else:
            bx = np.float64(ix) * c
            sbx = -c
            scx = -1
        if dy > 0.0:
            by = np.float64(iy + 1) * c
            sby = c
            scy = stride
        else:
            by = np.float64(iy) * c
            sby = -c
            scy = -stride
        li = length[i]
        tmx = (bx - xi) / dx
        tmy = (by - yi) / dy
        while True:
            # Only the crossing time of the axis stepped along changes (same division).
            t = _min(tmx, tmy)
            if tmx <= tmy:
                bx += sbx
                cell += scx
                tmx = (bx - xi) / dx
            else:
                by += sby
                cell += scy
                tmy = (by - yi) / dy
            if not t <= li:
                out[i] = np.inf
                break
            if flat[min(max(cell, 0), last)]:
                out[i] = t
                break


@_njit
def _free(
    free: np.ndarray,
    base: float,
    px: float,
    py: float,
    lo: float,
    hix: float,
    hiy: float,
    cs: float,
    exact_div: bool,
    nc: int,
) -> bool:
    """``robotsim.target._FreeTest`` for one point: inside the margin box and a free cell."""
    if not (px >= lo and py >= lo and px <= hix and py <= hiy):
        return False
    if exact_div:
        fx = np.floor(px / cs)
        fy = np.floor(py / cs)
    else:
        fx = _floor_divide(px, cs)
        fy = _floor_divide(py, cs)
    idx = fy * nc
    idx += fx
    idx += base
    k = np.int64(idx)
    return bool(free[min(max(k, 0), free.shape[0] - 1)])


@_njit
def object_paths_kernel(
    free: np.ndarray,
    base: np.ndarray,
    lo: float,
    hix: float,
    hiy: float,
    cs: float,
    exact_div: bool,
    nc: int,
    start: np.ndarray,
    heading0: np.ndarray,
    noise: np.ndarray,
    left_code: np.ndarray,
    pers: float,
    mt: float,
    v: float,
    half_v: float,
    look: float,
    fr: np.ndarray,
    probes: np.ndarray,
    turn_table: np.ndarray,
    fallback: np.ndarray,
    path: np.ndarray,
    head: np.ndarray,
) -> None:
    """``robotsim.target.object_paths``'s step loop for each episode in turn.

    Writes ``path`` ``(B, T+1, 2)`` and ``head`` ``(B, T+1)``. ``noise`` is
    ``object_turn_sd * turn_noise`` and ``left_code`` the table offset of the side
    tried first, both ``(B, T)`` as the numpy code makes them; ``free``, ``base`` and
    the box are the ``_FreeTest``'s. Every value is computed as there:
    ``(cos(a) * fr) * look + x`` for the probes, ``cos(a) * v + x`` for the step.
    """
    n_ep = start.shape[0]
    t_max = noise.shape[1]
    for e in range(n_ep):
        be = base[e]
        x = start[e, 0]
        y = start[e, 1]
        h = heading0[e]
        path[e, 0, 0] = x
        path[e, 0, 1] = y
        head[e, 0] = h
        rate = 0.0
        for t in range(t_max):
            rate = _min(_max(pers * rate + noise[e, t], -mt), mt)
            a = h * _DEG
            ca = np.cos(a)
            sa = np.sin(a)
            ahead = True
            for j in range(fr.shape[0]):
                px = ca * fr[j] * look + x
                py = sa * fr[j] * look + y
                if not _free(free, be, px, py, lo, hix, hiy, cs, exact_div, nc):
                    ahead = False
                    break
            if not ahead:
                code = 0
                for p in range(probes.shape[0]):
                    a = h + probes[p]
                    a *= _DEG
                    ca = np.cos(a)
                    sa = np.sin(a)
                    ok = True
                    for j in range(fr.shape[0]):
                        px = ca * fr[j] * look + x
                        py = sa * fr[j] * look + y
                        if not _free(free, be, px, py, lo, hix, hiy, cs, exact_div, nc):
                            ok = False
                            break
                    if ok:
                        code += 1 << p
                rate = turn_table[code + left_code[e, t]]
            new_h = h + rate
            ha = new_h * _DEG
            ca = np.cos(ha)
            sa = np.sin(ha)
            nx = ca * v + x
            ny = sa * v + y
            ok = _free(free, be, nx, ny, lo, hix, hiy, cs, exact_div, nc) and _free(
                free, be, ca * half_v + x, sa * half_v + y, lo, hix, hiy, cs, exact_div, nc
            )
            if not ok:
                got = False
                for j in range(fallback.shape[0]):
                    cand = new_h + fallback[j]
                    cang = cand * _DEG
                    ca = np.cos(cang)
                    sa = np.sin(cang)
                    ex = ca * v + x
                    ey = sa * v + y
                    if _free(free, be, ex, ey, lo, hix, hiy, cs, exact_div, nc) and _free(
                        free, be, ca * half_v + x, sa * half_v + y, lo, hix, hiy, cs, exact_div, nc
                    ):
                        got = True
                        nx = ex
                        ny = ey
                        new_h = cand
                        break
                if not got:
                    nx = x
                    ny = y
                    new_h = h
                rate = 0.0
            h = numpy_mod(new_h, 360.0)
            x = nx
            y = ny
            path[e, t + 1, 0] = x
            path[e, t + 1, 1] = y
            head[e, t + 1] = h


@_njit
def _cos_sin(a: np.ndarray, out: np.ndarray) -> None:
    for i in range(a.shape[0]):
        out[0, i] = np.cos(a[i])
        out[1, i] = np.sin(a[i])


@cache
def trig_matches_numpy() -> bool:
    """True when numba's cos/sin (libm) give numpy's floats on a spread of angles.

    numpy may use its own SIMD cos/sin on some CPUs or builds; the object-path kernel,
    which needs trig inside its loop, is only used where they agree.
    """
    if not AVAILABLE:
        return False
    rng = np.random.default_rng(20_251_212)
    deg = np.concatenate(
        [
            rng.uniform(-60.0, 420.0, 20_000),
            np.arange(-720.0, 720.0, 0.5),
            rng.integers(-720, 720, 2_000) * 8.0 + rng.choice([0.0, 1.0 / 3.0, 2.5], 2_000),
        ]
    )
    a = deg * _DEG
    got = np.empty((2, a.size))
    _cos_sin(a, got)
    want = np.stack([np.cos(a), np.sin(a)])
    return bool(got.tobytes() == want.tobytes())
