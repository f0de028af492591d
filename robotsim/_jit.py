"""Optional numba kernels for the simulator's hot loops: the ray walk (docs/design.md §2), the
object's path (docs/design.md D11) and the batch simulator's per-step work (docs/design.md §2, §4):
:func:`observe_kernel` / :func:`object_obs_kernel` for ``BatchSim.observe`` and
:func:`step_kernel` / :func:`loss_kernel` for ``BatchSim.step``, each pair with numpy's
``arctan2`` called between them (numpy's SIMD arctan2 is not libm's here).

The kernels take their parameters as named tuples (``robotsim.observation.Columns``,
``robotsim.sensors.SonarParams`` …). Those called every simulator step
(:func:`observe_kernel`, :func:`object_obs_kernel`, :func:`step_kernel`,
:func:`loss_kernel`) also take them as plain tuples (``tuple(t)``) and rebuild them:
numba types a plain tuple in C, a named one in Python, about 1 µs a tuple a call.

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
kernels are compiled in every process (about 2 s). The cache next to this file is
dropped when a file of :data:`KERNEL_TYPES` changed (:mod:`robotsim._numba_cache`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from functools import cache
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from robotsim import _numba_cache
from robotsim.observation import Columns
from robotsim.robot import ActionLimits, RobotArrays
from robotsim.sensors import ObjectParams, SonarParams

if TYPE_CHECKING:
    from robotsim.target import FreeSpace, ObjectMotion

__all__ = [
    "ATAN2_MARGIN",
    "AVAILABLE",
    "KERNEL_TYPES",
    "fused_enabled",
    "kernels_enabled",
    "loss_kernel",
    "numpy_mod",
    "object_obs_kernel",
    "object_obs_row",
    "object_paths_kernel",
    "object_which_sure",
    "observe_kernel",
    "observe_row",
    "state_row",
    "step_kernel",
    "step_row",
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

#: the files defining the named tuples the kernels take (``robotsim.observation.Columns``,
#: ``robotsim.sensors.SonarParams`` …): the cached machine code depends on them too
KERNEL_TYPES = tuple(
    str(Path(__file__).with_name(f"{m}.py")) for m in ("observation", "robot", "sensors", "target")
)
if AVAILABLE:
    _numba_cache.drop_stale(__file__, KERNEL_TYPES)

_DEG = math.pi / 180.0
_TINY = 1e-300


def _njit(fn: F, **options: Any) -> F:
    """``numba.njit(cache=True, **options)`` when numba is installed, else the function
    itself.

    With no writable cache directory at all (numba raises at decoration), the kernels
    are compiled in each process instead.
    """
    if _numba is None:
        return fn
    try:
        out: F = _numba.njit(cache=True, **options)(fn)
    except RuntimeError:  # "cannot cache function ...: no locator available"
        out = _numba.njit(**options)(fn)
    return out


def _njit_inline(fn: F) -> F:
    """:func:`_njit` with the function inlined into its numba callers (``inline="always"``).

    A call from one compiled function to another is not inlined by LLVM (each is its
    own library), and passing a dozen array arguments costs more than the small
    per-ray and per-row helpers do; inlined, they cost nothing.
    """
    return _njit(fn, inline="always")


def kernels_enabled() -> bool:
    """True when numba imported and the environment variable ``ROBOTSIM_JIT`` is not ``0``."""
    return AVAILABLE and os.environ.get("ROBOTSIM_JIT", "") != "0"


@_njit_inline
def _min(a: float, b: float) -> float:
    """``np.minimum`` on two floats: NaN propagates, ``b`` on ties (so ``min(0., -0.) = -0.``)."""
    return a if (a < b or a != a) else b


@_njit_inline
def _max(a: float, b: float) -> float:
    """``np.maximum`` on two floats: NaN propagates, ``b`` on ties."""
    return a if (a > b or a != a) else b


@_njit_inline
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


@_njit_inline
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


@_njit_inline
def _walk_one(
    flat: np.ndarray,
    plane: int,
    stride: int,
    c: float,
    episode: int,
    xi: float,
    yi: float,
    dx: float,
    dy: float,
    li: float,
) -> float:
    """One ray of ``robotsim.sensors._walk_rays``: its hit distance, ``inf`` beyond ``li``.

    Crossing times are ``(b - x) / d`` with the boundary ``b`` a running sum, x stepping
    first on ties; the reported time is ``np.minimum(tmx, tmy)`` as in the numpy walk.
    Cell reads clip like ``take``.
    """
    last = flat.shape[0] - 1
    ix = np.int64(math.floor(xi / c))
    iy = np.int64(math.floor(yi / c))
    cell = episode * plane + (1 + stride) + iy * stride + ix
    if flat[min(max(cell, 0), last)]:
        return 0.0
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
            return np.inf
        if flat[min(max(cell, 0), last)]:
            return t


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
    """``robotsim.sensors._walk_rays`` one ray at a time (:func:`_walk_one`), into ``out``.

    ``dx_all``, ``dy_all`` are the numpy-computed direction cosines; ``length`` and the
    other per-ray inputs are ``(N,)`` arrays.
    """
    for i in range(x.shape[0]):
        out[i] = _walk_one(
            flat, plane, stride, c, episode[i], x[i], y[i], dx_all[i], dy_all[i], length[i]
        )


@_njit_inline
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


@_njit_inline
def _probe_free(
    free: np.ndarray,
    base: float,
    ca: float,
    sa: float,
    x: float,
    y: float,
    fr: np.ndarray,
    look: float,
    lo: float,
    hix: float,
    hiy: float,
    cs: float,
    exact_div: bool,
    nc: int,
) -> bool:
    """Every look-ahead point of one probe direction (cos ``ca``, sin ``sa``) is free."""
    for j in range(fr.shape[0]):
        px = ca * fr[j] * look + x
        py = sa * fr[j] * look + y
        if not _free(free, base, px, py, lo, hix, hiy, cs, exact_div, nc):
            return False
    return True


@_njit_inline
def _side_turn(
    free: np.ndarray,
    base: float,
    h: float,
    x: float,
    y: float,
    left: int,
    fr: np.ndarray,
    look: float,
    probes: np.ndarray,
    turn_table: np.ndarray,
    lo: float,
    hix: float,
    hiy: float,
    cs: float,
    exact_div: bool,
    nc: int,
) -> float:
    """The turn table's rate for the free side probes from ``(x, y)`` along heading ``h``
    and the side tried first (``left``, the table offset)."""
    code = 0
    for p in range(probes.shape[0]):
        a = h + probes[p]
        a *= _DEG
        ca = np.cos(a)
        sa = np.sin(a)
        if _probe_free(free, base, ca, sa, x, y, fr, look, lo, hix, hiy, cs, exact_div, nc):
            code += 1 << p
    return turn_table[code + left]


@_njit_inline
def _fallback(
    free: np.ndarray,
    base: float,
    h: float,
    new_h: float,
    x: float,
    y: float,
    v: float,
    half_v: float,
    fallback: np.ndarray,
    lo: float,
    hix: float,
    hiy: float,
    cs: float,
    exact_div: bool,
    nc: int,
) -> tuple[float, float, float]:
    """The step along the nearest free heading of ``new_h + fallback``: its end point and
    heading; the object waits at ``(x, y)``, heading ``h``, when none is free."""
    for j in range(fallback.shape[0]):
        cand = new_h + fallback[j]
        cang = cand * _DEG
        ca = np.cos(cang)
        sa = np.sin(cang)
        ex = ca * v + x
        ey = sa * v + y
        if _free(free, base, ex, ey, lo, hix, hiy, cs, exact_div, nc) and _free(
            free, base, ca * half_v + x, sa * half_v + y, lo, hix, hiy, cs, exact_div, nc
        ):
            return ex, ey, cand
    return x, y, h


@_njit_inline
def _object_path(
    e: int,
    space: FreeSpace,
    be: float,
    start: np.ndarray,
    heading0: np.ndarray,
    noise: np.ndarray,
    left_code: np.ndarray,
    motion: ObjectMotion,
    path: np.ndarray,
    head: np.ndarray,
) -> None:
    """Episode ``e``'s path and headings (:func:`object_paths_kernel`)."""
    free, lo, hix, hiy, cs, exact_div, nc = space
    pers, mt, v, half_v, look, fr, probes, turn_table, fallback = motion
    x = start[e, 0]
    y = start[e, 1]
    h = heading0[e]
    path[e, 0, 0] = x
    path[e, 0, 1] = y
    head[e, 0] = h
    rate = 0.0
    for t in range(noise.shape[1]):
        rate = _min(_max(pers * rate + noise[e, t], -mt), mt)
        a = h * _DEG
        ca = np.cos(a)
        sa = np.sin(a)
        if not _probe_free(free, be, ca, sa, x, y, fr, look, lo, hix, hiy, cs, exact_div, nc):
            rate = _side_turn(
                free, be, h, x, y, left_code[e, t], fr, look, probes, turn_table,
                lo, hix, hiy, cs, exact_div, nc,
            )  # fmt: skip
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
            nx, ny, new_h = _fallback(
                free, be, h, new_h, x, y, v, half_v, fallback, lo, hix, hiy, cs, exact_div, nc
            )
            rate = 0.0
        h = numpy_mod(new_h, 360.0)
        x = nx
        y = ny
        path[e, t + 1, 0] = x
        path[e, t + 1, 1] = y
        head[e, t + 1] = h


@_njit
def object_paths_kernel(
    space: FreeSpace,
    base: np.ndarray,
    start: np.ndarray,
    heading0: np.ndarray,
    noise: np.ndarray,
    left_code: np.ndarray,
    motion: ObjectMotion,
    path: np.ndarray,
    head: np.ndarray,
) -> None:
    """``robotsim.target.object_paths``'s step loop for each episode in turn.

    Writes ``path`` ``(B, T+1, 2)`` and ``head`` ``(B, T+1)``. ``space`` (a
    ``robotsim.target.FreeSpace``) and ``base`` are the ``_FreeTest``'s; ``noise`` is
    ``object_turn_sd * turn_noise`` and ``left_code`` the table offset of the side tried
    first, both ``(B, T)`` as the numpy code makes them; ``motion`` is a
    ``robotsim.target.ObjectMotion``. Every value is computed as there: ``(cos(a) * fr)
    * look + x`` for the probes, ``cos(a) * v + x`` for the step.
    """
    for e in range(start.shape[0]):
        _object_path(e, space, base[e], start, heading0, noise, left_code, motion, path, head)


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


def fused_enabled() -> bool:
    """True when the fused observe/step kernels may run: :func:`kernels_enabled` and
    numba's cos and sin give numpy's floats here (:func:`trig_matches_numpy`).

    The object's bearing is numpy's ``arctan2`` in every case, called between two
    kernels: numpy may use its own SIMD arctan2 (AVX-512 here), whose last bits differ
    from libm's on some inputs.
    """
    return kernels_enabled() and trig_matches_numpy()


@_njit_inline
def _quantise(d: float, seen: bool, step: float, limit: float, no_obstacle: int) -> int:
    """``robotsim.sensors.quantise`` on one reading."""
    if not seen:
        return no_obstacle
    q = _min(_max(d, 0.0), limit)
    q = _min(np.floor(q / step + 0.5) * step, limit)
    return int(q)


@_njit_inline
def _object_offset(rx: float, ry: float, ox: float, oy: float, r: int, out: np.ndarray) -> None:
    """``robotsim.sensors.object_view``'s ``dy``, ``dx`` and distance into ``out[:, r]``."""
    dx = ox - rx
    dy = oy - ry
    out[0, r] = dy
    out[1, r] = dx
    out[2, r] = np.sqrt(dx * dx + dy * dy)


@_njit_inline
def _object_which(
    atan: float, heading: float, dist: float, n: int, w: float, half: float, rng: float
) -> int:
    """``robotsim.sensors.object_view``'s sensor (-1 for none) from ``arctan2(dy, dx)``."""
    bearing = atan / _DEG
    rel = numpy_mod(bearing - heading + 180.0, 360.0) - 180.0
    if not np.isfinite(rel):
        rel = 360.0
    pos = int(np.floor((half - rel) / w))
    if pos >= 0 and pos < n and dist <= rng:
        return pos
    return -1


#: how far libm's arctan2 may be from numpy's (radians): the largest difference seen
#: is one unit in the last place (4.4e-16, tests/robotsim/test_sim_streams_jit.py); a margin
#: of thousands of them
ATAN2_MARGIN = 1e-12


@_njit_inline
def _object_pos(a: float, heading: float, w: float, half: float) -> tuple[float, float]:
    """``_object_which``'s wrapped bearing (before ``- 180``) and sensor position for
    ``arctan2 = a``."""
    m = numpy_mod(a / _DEG - heading + 180.0, 360.0)
    return m, np.floor((half - (m - 180.0)) / w)


@_njit_inline
def object_which_sure(
    dy: float,
    dx: float,
    heading: float,
    dist: float,
    n: int,
    w: float,
    half: float,
    rng: float,
    margin: float,
) -> int:
    """:func:`_object_which` of ``np.arctan2(dy, dx)`` computed with libm's ``arctan2``, or
    -2 when the answer is not certain: when numpy's value, within ``margin`` of libm's,
    could fall in another sensor (or across the wrap at ±180°).

    The sensor index is a non-increasing function of the arctangent between two wraps
    (every step is a correctly rounded, hence monotone, operation), so when both ends
    of ``[a - margin, a + margin]`` give the same index, every value between does.
    """
    if not dist <= rng:
        return -1
    a = np.arctan2(dy, dx)
    if not np.isfinite(a):
        return -2
    m_lo, p_lo = _object_pos(a - margin, heading, w, half)
    m_hi, p_hi = _object_pos(a + margin, heading, w, half)
    if not (m_lo <= m_hi and p_lo == p_hi):
        return -2
    pos = int(p_lo)
    if pos >= 0 and pos < n:
        return pos
    return -1


@_njit_inline
def _ray(
    flat: np.ndarray,
    plane: int,
    stride: int,
    c: float,
    i: int,
    xi: float,
    yi: float,
    a: float,
    k: int,
    rng: float,
    rays: tuple,
    same_pos: bool,
    rays_per_cell: int,
) -> None:
    """Cast ray ``k`` along angle ``a`` (radians) from ``(xi, yi)`` into ``rays`` (its angle,
    hit distance, cosine and sine at index ``k``), reusing the
    episode's last step's rays (``rays``: their angles, distances, cosines and sines,
    and the position they were cast from) when one had the very same angle: its
    distance when the robot has not moved (the grid does not change), else its cosine
    and sine. The candidates are this ray and its neighbours one or two cells away
    (a turn of one or two cells' width)."""
    ray_a, ray_d, ray_c, ray_s, _ = rays
    n = ray_a.shape[1]
    found = False
    for q in (0, -rays_per_cell, rays_per_cell, -2 * rays_per_cell, 2 * rays_per_cell):
        m = k + q
        if m >= 0 and m < n and ray_a[i, m] == a:
            found = True
            break
    if found:
        ca = ray_c[i, m]
        sa = ray_s[i, m]
        d = ray_d[i, m] if same_pos else _walk_one(flat, plane, stride, c, i, xi, yi, ca, sa, rng)
    else:
        ca = np.cos(a)
        sa = np.sin(a)
        d = _walk_one(flat, plane, stride, c, i, xi, yi, ca, sa, rng)
    # A slot may be overwritten before a later ray reads it: it then holds this step's
    # ray from this position, as good a match.
    ray_a[i, k] = a
    ray_d[i, k] = d
    ray_c[i, k] = ca
    ray_s[i, k] = sa


@_njit_inline
def state_row(obs: np.ndarray, i: int, t: int, cols: Columns, robot: RobotArrays) -> None:
    """``robotsim.observation.ObservationLayout.write_state`` for episode ``i``: the columns
    computed from the robot's state (``robot``: a ``robotsim.robot.RobotArrays``) at
    step ``t``, at the layout's ``cols`` (``robotsim.observation.Columns``)."""
    obs[i, cols.speed] = robot.speed[i]
    obs[i, cols.last_turn] = robot.last_turn[i]
    obs[i, cols.time] = t
    obs[i, cols.steps] = robot.moved[i]


@_njit_inline
def observe_row(
    flat: np.ndarray,
    plane: int,
    stride: int,
    c: float,
    i: int,
    r: int,
    t: int,
    robot: RobotArrays,
    ray_offsets: np.ndarray,
    rays_per_cell: int,
    normals: np.ndarray,
    uniforms: np.ndarray,
    ni: int,
    nt: int,
    object_path: np.ndarray,
    sonar: SonarParams,
    cols: Columns,
    obs: np.ndarray,
    offset: np.ndarray,
    rays: tuple,
    use_rays: bool,
) -> None:
    """:func:`observe_kernel` for episode ``i`` (``offset`` column ``r``), its noise read
    from ``normals[ni, nt]`` and ``uniforms[ni, nt]``.

    With ``use_rays``, ``rays`` is ``(angles, distances, cosines, sines, position)``
    ``(B, R)``, ``(B, 2)`` of each episode's last step: a ray cast along the very same
    angle as then takes its cosine and sine from there, and its distance too when the
    robot is where it was (the same floats: the walk depends on nothing else); the
    arrays then hold this step's rays. A robot at rest half of the time and not turning
    half of the time makes this worth it.
    """
    ns = ray_offsets.shape[0] // rays_per_cell
    rng = sonar.max_range
    xi = robot.x[i]
    yi = robot.y[i]
    hi = robot.heading[i]
    ray_d, ray_xy = rays[1], rays[4]
    same_pos = use_rays and ray_xy[i, 0] == xi and ray_xy[i, 1] == yi
    k = 0
    for s in range(ns):
        d = 0.0
        for j in range(rays_per_cell):
            a = (hi + ray_offsets[k]) * _DEG
            if use_rays:
                _ray(flat, plane, stride, c, i, xi, yi, a, k, rng, rays, same_pos, rays_per_cell)
                v = ray_d[i, k]
            else:
                v = _walk_one(flat, plane, stride, c, i, xi, yi, np.cos(a), np.sin(a), rng)
            d = v if j == 0 else _min(d, v)
            k += 1
        # a miss, Gaussian noise or a ghost (robotsim.sensors.apply_sonar_noise); written
        # out here, not in a helper: inlined, one costs this loop about 5%
        seen = np.isfinite(d)
        real = seen and uniforms[ni, nt, cols.sonar_miss + s] >= sonar.miss_prob
        ghost = uniforms[ni, nt, cols.sonar_ghost + s] < sonar.ghost_prob and not seen
        noisy = d + sonar.noise_sd * normals[ni, nt, cols.sonar_normals + s] if real else 0.0
        if ghost:
            noisy = uniforms[ni, nt, cols.ghost_distance + s] * rng
        obs[i, cols.sonar + s] = _quantise(noisy, real or ghost, sonar.step, rng, sonar.no_obstacle)
    if use_rays:
        ray_xy[i, 0] = xi
        ray_xy[i, 1] = yi
    _object_offset(xi, yi, object_path[i, t, 0], object_path[i, t, 1], r, offset)
    state_row(obs, i, t, cols, robot)


@_njit
def observe_kernel(
    flat: np.ndarray,
    plane: int,
    stride: int,
    c: float,
    idx: np.ndarray,
    t: int,
    robot: tuple,
    ray_offsets: np.ndarray,
    rays_per_cell: int,
    normals: np.ndarray,
    uniforms: np.ndarray,
    object_path: np.ndarray,
    sonar: tuple,
    cols: tuple,
    obs: np.ndarray,
    offset: np.ndarray,
) -> None:
    """``robotsim.batch.BatchSim.observe``'s numpy code for rows ``idx`` at time ``t``,
    but the object sensors (:func:`object_obs_kernel` after numpy's ``arctan2``).

    Writes the observation rows of ``obs`` at the layout's ``cols``
    (``robotsim.observation.Columns``) and the object's offsets (``dy``, ``dx``,
    distance) into ``offset`` ``(3, len(idx))``. ``robot`` is a
    ``robotsim.robot.RobotArrays``, ``sonar`` a ``robotsim.sensors.SonarParams``, each
    (and ``cols``) a named or a plain tuple. Each
    sonar ray is the walk (:func:`_walk_one`) along ``cos((h + offset) * DEG)``; a cell
    reads the least of its rays, then noise and :func:`_quantise` as in the numpy code
    (docs/design.md §2).
    """
    robot, sonar, cols = RobotArrays(*robot), SonarParams(*sonar), Columns(*cols)
    none = np.zeros((0, 0))
    rays = (none, none, none, none, none)
    for r in range(idx.shape[0]):
        i = idx[r]
        observe_row(
            flat,
            plane,
            stride,
            c,
            i,
            r,
            t,
            robot,
            ray_offsets,
            rays_per_cell,
            normals,
            uniforms,
            i,
            t,
            object_path,
            sonar,
            cols,
            obs,
            offset,
            rays,
            False,
        )


@_njit_inline
def object_obs_row(
    i: int,
    which: int,
    dist: float,
    normals: np.ndarray,
    uniforms: np.ndarray,
    ni: int,
    nt: int,
    objs: ObjectParams,
    cols: Columns,
    obs: np.ndarray,
) -> None:
    """The object-sensor columns of ``obs[i]`` when sensor ``which`` (-1: none) sees the
    object at ``dist``: misses, noise (``normals[ni, nt]``, ``uniforms[ni, nt]``),
    :func:`_quantise` (``objs``: a ``robotsim.sensors.ObjectParams``)."""
    for q in range(objs.n):
        real = which == q and uniforms[ni, nt, cols.object_miss + q] >= objs.miss_prob
        noisy = dist + objs.noise_sd * normals[ni, nt, cols.object_normals + q] if real else 0.0
        obs[i, cols.objects + q] = _quantise(
            noisy, real, objs.step, objs.max_range, objs.no_obstacle
        )


@_njit
def object_obs_kernel(
    idx: np.ndarray,
    t: int,
    heading: np.ndarray,
    atan: np.ndarray,
    offset: np.ndarray,
    normals: np.ndarray,
    uniforms: np.ndarray,
    objs: tuple,
    cols: tuple,
    obs: np.ndarray,
) -> None:
    """The object-sensor columns of ``obs`` for rows ``idx``: :func:`_object_which` with
    ``atan = np.arctan2(offset[0], offset[1])``, misses, noise, :func:`_quantise`
    (``objs``: a ``robotsim.sensors.ObjectParams``; it and ``cols`` named or plain tuples)."""
    objs, cols = ObjectParams(*objs), Columns(*cols)
    for r in range(idx.shape[0]):
        i = idx[r]
        dist = offset[2, r]
        which = _object_which(
            atan[r], heading[i], dist, objs.n, objs.width, objs.half, objs.max_range
        )
        object_obs_row(i, which, dist, normals, uniforms, i, t, objs, cols, obs)


@_njit_inline
def _snap(a: float, lim: float) -> int:
    """``robotsim.robot.clip_actions`` on one value with limit ``lim``."""
    q = _min(_max(a, -lim), lim) / lim
    return int(np.sign(q) * np.floor(np.abs(q) + 0.5) * lim)


@_njit_inline
def step_row(
    flat: np.ndarray,
    plane: int,
    stride: int,
    c: float,
    i: int,
    r: int,
    t: int,
    act_speed: float,
    act_angle: float,
    limits: ActionLimits,
    robot: RobotArrays,
    robot_start: np.ndarray,
    fail_on_collision: np.ndarray,
    ends: tuple,
    object_path: np.ndarray,
    collision_code: int,
    clipped: np.ndarray,
    offset: np.ndarray,
) -> None:
    """:func:`step_kernel` for episode ``i`` with the action ``(act_speed, act_angle)``
    (``clipped`` and ``offset`` column/row ``r``); ``limits`` is a
    ``robotsim.robot.ActionLimits``, ``robot`` a ``robotsim.robot.RobotArrays``,
    ``ends`` ``(active, failure, survived, end_step, collision_point)`` (a call of more
    than 30 arguments could not be inlined)."""
    x, y, heading, speed, last_turn, moved, distance, max_disp, bumps = robot
    active, failure, survived, end_step, collision_point = ends
    a0 = _snap(act_speed, limits.change_in_speed)
    a1 = _snap(act_angle, limits.max_angle_change)
    clipped[r, 0] = a0
    clipped[r, 1] = a1
    sp = min(max(speed[i] + a0, 0), limits.max_speed)
    hd = numpy_mod(heading[i] + np.float64(a1), 360.0)
    heading[i] = hd
    last_turn[i] = a1
    if sp > 0:
        rad = hd * _DEG
        dx = np.cos(rad)
        dy = np.sin(rad)
        fsp = np.float64(sp)
        xi = x[i]
        yi = y[i]
        hit_t = _walk_one(flat, plane, stride, c, i, xi, yi, dx, dy, fsp)
        if hit_t <= fsp:
            collision_point[i, 0] = xi + hit_t * dx
            collision_point[i, 1] = yi + hit_t * dy
            if fail_on_collision[i]:
                active[i] = False
                failure[i] = collision_code
                survived[i] = t
                end_step[i] = t
            else:
                bumps[i] += 1
            sp = 0
        else:
            xi = xi + fsp * dx
            yi = yi + fsp * dy
            x[i] = xi
            y[i] = yi
            moved[i] += 1
            distance[i] += fsp
            ddx = xi - robot_start[i, 0]
            ddy = yi - robot_start[i, 1]
            max_disp[i] = _max(max_disp[i], np.sqrt(ddx * ddx + ddy * ddy))
    speed[i] = sp
    _object_offset(x[i], y[i], object_path[i, t + 1, 0], object_path[i, t + 1, 1], r, offset)


@_njit
def step_kernel(
    flat: np.ndarray,
    plane: int,
    stride: int,
    c: float,
    idx: np.ndarray,
    t: int,
    actions: np.ndarray,
    limits: tuple,
    robot: tuple,
    robot_start: np.ndarray,
    fail_on_collision: np.ndarray,
    ends: tuple,
    object_path: np.ndarray,
    collision_code: int,
    clipped: np.ndarray,
    offset: np.ndarray,
) -> None:
    """``robotsim.batch.BatchSim.step``'s numpy code for rows ``idx`` at step ``t``, but
    the loss test (:func:`loss_kernel` after numpy's ``arctan2``).

    ``actions`` are the float64 ``(B, 2)`` actions, ``limits`` a
    ``robotsim.robot.ActionLimits``; the clipped actions go to ``clipped`` ``(len(idx),
    2)``. Per row (:func:`step_row`): clip and apply the action, walk the swept segment
    (:func:`_walk_one`), then stop (collision or bump) or move, and the distance
    bookkeeping; the object's offset at ``t + 1`` goes to ``offset`` as in
    :func:`observe_kernel` (``limits`` and ``robot`` named or plain tuples).
    """
    limits, robot = ActionLimits(*limits), RobotArrays(*robot)
    for r in range(idx.shape[0]):
        i = idx[r]
        step_row(
            flat,
            plane,
            stride,
            c,
            i,
            r,
            t,
            actions[i, 0],
            actions[i, 1],
            limits,
            robot,
            robot_start,
            fail_on_collision,
            ends,
            object_path,
            collision_code,
            clipped,
            offset,
        )


@_njit
def loss_kernel(
    idx: np.ndarray,
    t: int,
    heading: np.ndarray,
    atan: np.ndarray,
    offset: np.ndarray,
    objs: tuple,
    fail_on_loss: np.ndarray,
    ends: tuple,
    lost_code: int,
) -> None:
    """The loss test of :func:`step_kernel`'s rows: an active row with ``fail_on_loss``
    whose object no sensor sees (:func:`_object_which`) ends with ``lost_code`` at ``t``
    (``ends`` as :func:`step_row`'s; ``objs`` a named or plain tuple)."""
    objs = ObjectParams(*objs)
    active, failure, survived, end_step, _ = ends
    for r in range(idx.shape[0]):
        i = idx[r]
        if (
            active[i]
            and fail_on_loss[i]
            and _object_which(
                atan[r], heading[i], offset[2, r], objs.n, objs.width, objs.half, objs.max_range
            )
            < 0
        ):
            active[i] = False
            failure[i] = lost_code
            survived[i] = t
            end_step[i] = t
