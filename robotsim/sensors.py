"""Vectorised sensing: ray casting, sonar and object sensors, noise, quantisation (design.md §2).

Ray casting walks each ray cell by cell over the obstacle grid (Amanatides–Woo
traversal), for all episodes × rays at once; the area outside the map is a ring of
obstacle cells, so leaving the area is a hit. The same routine detects collisions
along the swept segment of a step.

Two implementations give the very same floats: a walk that steps all rays together
and drops the finished ones (cheapest for many long rays), and a fixed-call "merge"
that computes every boundary crossing up to the length at once (cheapest for short
rays and small batches, e.g. the move check); :func:`cast_rays` picks by the work.
With numba installed (the ``fast`` extra) and ``ROBOTSIM_JIT`` not ``0``, it walks one
ray at a time in :func:`robotsim._jit.walk_rays_kernel` instead: the same floats again,
without numpy's per-call overhead. The numpy code stays the reference and the fallback.
"""

from __future__ import annotations

import math
import os
from types import ModuleType
from typing import NamedTuple

import numpy as np

from robotsim.config import SimConfig

__all__ = [
    "ObjectParams",
    "PaddedGrid",
    "SonarParams",
    "apply_object_noise",
    "apply_sonar_noise",
    "cast_rays",
    "fused_kernels",
    "object_params",
    "object_view",
    "quantise",
    "sonar_params",
]

_DEG = math.pi / 180.0
_TINY = 1e-300
# The merge does rays × crossings² work; above this the walk is faster (bench/sim_kernels.py).
_MERGE_WORK = 64_000


class SonarParams(NamedTuple):
    """The sonar's parameters as the kernels take them (``robotsim._jit.observe_row``)."""

    max_range: float
    noise_sd: float
    miss_prob: float
    ghost_prob: float
    step: float
    no_obstacle: int


class ObjectParams(NamedTuple):
    """The object sensors' parameters as the kernels take them: ``n`` sensors ``width``
    degrees wide, the fan's half width ``half``, and as :class:`SonarParams`."""

    n: int
    width: float
    half: float
    max_range: float
    noise_sd: float
    miss_prob: float
    step: float
    no_obstacle: int


def sonar_params(config: SimConfig) -> SonarParams:
    """``config``'s :class:`SonarParams`."""
    return SonarParams(
        float(config.range_of_sensor),
        float(config.sonar_noise_sd),
        float(config.sonar_miss_prob),
        float(config.sonar_ghost_prob),
        float(config.step_of_range),
        int(config.no_obstacle),
    )


def object_params(config: SimConfig) -> ObjectParams:
    """``config``'s :class:`ObjectParams`."""
    n, w = config.no_of_object_sensors, config.object_sensor_width
    return ObjectParams(
        int(n),
        float(w),
        float(0.5 * n * w),
        float(config.object_sensor_range),
        float(config.object_noise_sd),
        float(config.object_miss_prob),
        float(config.step_of_range),
        int(config.no_obstacle),
    )


class PaddedGrid:
    """The B obstacle grids flattened, with a one-cell ring of obstacles around each map."""

    def __init__(self, occupancy: np.ndarray, cell_size: float) -> None:
        b, rows, cols = occupancy.shape
        padded = np.ones((b, rows + 2, cols + 2), dtype=bool)
        padded[:, 1:-1, 1:-1] = occupancy
        self.flat = padded.reshape(-1)
        self.stride = cols + 2
        self.plane = (rows + 2) * (cols + 2)
        self.cell = float(cell_size)
        self.rows = rows
        self.cols = cols


def cast_rays(
    grid: PaddedGrid,
    episode: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    angle_deg: np.ndarray,
    max_len: np.ndarray | float,
) -> np.ndarray:
    """Distance along each ray to the first obstacle cell (or the area's edge), inf if beyond.

    Args:
        grid: the padded obstacle grids.
        episode: ``(N,)`` episode index of each ray.
        x, y: ``(N,)`` ray origins (inside the area).
        angle_deg: ``(N,)`` ray directions, degrees counter-clockwise from +x.
        max_len: ray length; hits farther than this are reported as ``inf``.

    Returns:
        ``(N,)`` float distance ``t`` with the hit point ``origin + t * direction``.
    """
    jit = _jit_kernels()
    if jit is not None:
        return _jit_rays(jit, grid, episode, x, y, angle_deg, max_len)
    n = x.shape[0]
    c = grid.cell
    if n and c.is_integer() and c > 0:
        lmax = float(np.max(max_len))
        if math.isfinite(lmax):
            k = max(1, math.ceil(max(lmax, 0.0) / c) + 1)
            if n * min(k, grid.cols + 1) * min(k, grid.rows + 1) <= _MERGE_WORK:
                return _merge_rays(grid, episode, x, y, angle_deg, max_len, k)
    return _walk_rays(grid, episode, x, y, angle_deg, max_len)


def _jit_kernels() -> ModuleType | None:
    """:mod:`robotsim._jit` when its kernels are on: numba imports (on the first call)
    and the environment variable ``ROBOTSIM_JIT`` is not ``0``; else None."""
    if os.environ.get("ROBOTSIM_JIT", "") == "0":
        return None
    from robotsim import _jit

    return _jit if _jit.AVAILABLE else None


def fused_kernels() -> ModuleType | None:
    """:mod:`robotsim._jit` when :func:`_jit_kernels` and numba's cos, sin and arctan2 give
    numpy's floats here (:func:`robotsim._jit.fused_enabled`): the fused observe/step
    kernels (``robotsim.batch``) compute them inside their loops. Else None."""
    jit = _jit_kernels()
    return jit if jit is not None and jit.fused_enabled() else None


def _jit_rays(
    jit: ModuleType,
    grid: PaddedGrid,
    episode: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    angle_deg: np.ndarray,
    max_len: np.ndarray | float,
) -> np.ndarray:
    """:func:`cast_rays` by the compiled walk; the direction cosines come from numpy."""
    n = x.shape[0]
    a = angle_deg * _DEG
    dx = np.ascontiguousarray(np.cos(a), dtype=np.float64)
    dy = np.ascontiguousarray(np.sin(a), dtype=np.float64)
    length = np.empty(n)
    length[...] = max_len
    out = np.empty(n)
    jit.walk_rays_kernel(
        grid.flat,
        grid.plane,
        grid.stride,
        grid.cell,
        np.ascontiguousarray(episode, dtype=np.int64),
        np.ascontiguousarray(x, dtype=np.float64),
        np.ascontiguousarray(y, dtype=np.float64),
        dx,
        dy,
        length,
        out,
    )
    return out


class _RayStart(NamedTuple):
    """Each ray's direction ``(dx, dy)`` (a ray parallel to an axis gets a tiny positive
    component instead, so its crossing time there is inf), its length, and the cell of
    its origin: column, row and index into ``PaddedGrid.flat``."""

    dx: np.ndarray
    dy: np.ndarray
    length: np.ndarray
    ix: np.ndarray
    iy: np.ndarray
    cell: np.ndarray


def _ray_start(
    grid: PaddedGrid,
    episode: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    angle_deg: np.ndarray,
    max_len: np.ndarray | float,
) -> _RayStart:
    """Where the numpy walks start from (:class:`_RayStart`)."""
    n = x.shape[0]
    a = angle_deg * _DEG
    dx = np.cos(a)
    dy = np.sin(a)
    c = grid.cell
    length = np.broadcast_to(np.asarray(max_len, dtype=float), (n,))
    ix = np.floor(x / c).astype(np.int64)
    iy = np.floor(y / c).astype(np.int64)
    stride = grid.stride
    cell = episode.astype(np.int64) * grid.plane + (1 + stride) + iy * stride + ix
    dx = np.where(dx == 0.0, _TINY, dx)
    dy = np.where(dy == 0.0, _TINY, dy)
    return _RayStart(dx, dy, length, ix, iy, cell)


def _walk_rays(
    grid: PaddedGrid,
    episode: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    angle_deg: np.ndarray,
    max_len: np.ndarray | float,
) -> np.ndarray:
    """:func:`cast_rays` by walking: each loop step takes every ray to its next cell."""
    hit = np.full(x.shape[0], np.inf)
    f, k = _walk_start(grid, x, y, _ray_start(grid, episode, x, y, angle_deg, max_len), hit)
    _walk(grid.flat, f, k, hit)
    return hit


def _walk_start(
    grid: PaddedGrid, x: np.ndarray, y: np.ndarray, start: _RayStart, hit: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The rays' walk state packed in two arrays, floats ``(x, y, next x and y boundary,
    dx, dy, length, boundary steps)`` and ints ``(ray, cell, y step, x step - y step)``,
    for the rays that do not start in an obstacle (their ``hit`` is set to 0)."""
    n = x.shape[0]
    c = grid.cell
    stride = grid.stride
    dx, dy, length, ix, iy, cell = start
    start_occ = grid.flat.take(cell, mode="clip")
    # The walk works on compacted copies of the rays still going.
    if start_occ.any():
        hit[start_occ] = 0.0
        live = ~start_occ
        orig = np.flatnonzero(live)
        x, y, ix, iy, dx, dy, length, cell = (v[live] for v in (x, y, ix, iy, dx, dy, length, cell))
    else:
        orig = np.arange(n)
    px = dx > 0
    py = dy > 0
    # Coordinates of the next cell boundary on each axis, and the steps between them.
    # Per-ray values live in two packed arrays so compaction is two gathers.
    f = np.stack(
        [
            x,
            y,
            (ix + px) * c,
            (iy + py) * c,
            dx,
            dy,
            length,
            np.where(px, c, -c),
            np.where(py, c, -c),
        ]
    )
    scx = np.where(px, 1, -1)
    scy = np.where(py, stride, -stride)
    return f, np.stack([orig, cell, scy, scx - scy])


def _walk(flat: np.ndarray, f: np.ndarray, k: np.ndarray, hit: np.ndarray) -> None:
    """Walk the rays of :func:`_walk_start` to their hits (into ``hit``)."""
    n_alive = k.shape[1]
    # The loop is numpy-call-bound at the usual batch sizes, so it makes few, cheap
    # calls; ``b += s * mask`` adds s or 0, exactly as a masked add would.
    with np.errstate(over="ignore"):
        while n_alive:
            x, y, bx, by, dx, dy, length, sbx, sby = f
            orig, cell, scy, dsc = k
            alive = np.ones(n_alive, dtype=bool)
            found = np.full(n_alive, np.inf)
            while True:
                tmx = (bx - x) / dx
                tmy = (by - y) / dy
                ux = tmx <= tmy  # ties step along x first
                t = np.minimum(tmx, tmy)
                bx += sbx * ux
                by += sby * ~ux
                cell += scy
                cell += dsc * ux
                # alive: still walking and within length; got: of those, now in an obstacle.
                alive &= t <= length
                got = flat.take(cell, mode="clip")
                got &= alive
                np.putmask(found, got, t)
                alive ^= got
                n_alive = int(np.count_nonzero(alive))
                if n_alive < 0.25 * alive.size:
                    # Compact: keep working only on the rays still going.
                    hit[orig] = found
                    f = f[:, alive]
                    k = k[:, alive]
                    break


def _merge_rays(
    grid: PaddedGrid,
    episode: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    angle_deg: np.ndarray,
    max_len: np.ndarray | float,
    k: int,
) -> np.ndarray:
    """:func:`cast_rays` with a fixed number of numpy calls, for an integer cell size.

    The walk visits the x-boundary crossings at times ``tmx_i = (bx_i - x) / dx`` with
    ``bx_i = (ix + px ± i) * c`` (the walk's running sums, exactly: integers times an
    integer ``c``) and likewise ``tmy_j``; both sequences are non-decreasing, and the
    walk takes x first on ties, so x-crossing i comes after ``#(tmy < tmx_i)``
    y-crossings and y-crossing j after ``#(tmx <= tmy_j)`` x-crossings. That fixes the
    cell each crossing enters. The hit is the smallest crossing time within the length
    that enters an obstacle: crossings after the walk's first hit may get wrong cells
    (the counts see only ``k`` crossings per axis) but are no earlier. With
    ``k = ceil(max_len / c) + 1`` the crossings kept cover the length (crossing i is at
    least ``i * c`` away along its axis, less rounding), and the walk reaches the ring
    of obstacles within cols (rows) crossings of an axis.
    """
    c = grid.cell
    stride = grid.stride
    dx, dy, length, ix, iy, cell = _ray_start(grid, episode, x, y, angle_deg, max_len)
    px = dx > 0
    py = dy > 0
    sx = np.where(px, 1, -1)
    sy = np.where(py, 1, -1)
    # Crossing index on axis 0, ray on axis 1: reductions over the short axis stay cheap.
    kx = np.arange(min(k, grid.cols + 1))[:, None]
    ky = np.arange(min(k, grid.rows + 1))[:, None]
    with np.errstate(over="ignore"):
        tmx = (((ix + px) + sx * kx) * c - x) / dx
        tmy = (((iy + py) + sy * ky) * c - y) / dy
    steps_y = (tmy[None, :, :] < tmx[:, None, :]).sum(axis=1)
    steps_x = (tmx[None, :, :] <= tmy[:, None, :]).sum(axis=1)
    scy = sy * stride
    flat = grid.flat
    cell_x = cell + (kx + 1) * sx + steps_y * scy
    cell_y = cell + (ky + 1) * scy + steps_x * sx
    hit_x = flat.take(cell_x, mode="clip")
    hit_x &= tmx <= length
    hit_y = flat.take(cell_y, mode="clip")
    hit_y &= tmy <= length
    t = np.minimum(
        np.where(hit_x, tmx, np.inf).min(axis=0), np.where(hit_y, tmy, np.inf).min(axis=0)
    )
    return np.where(flat.take(cell, mode="clip"), 0.0, t)


def quantise(distance: np.ndarray, seen: np.ndarray, config: SimConfig, limit: int) -> np.ndarray:
    """Schema grid value of each reading: ``round(d / STEP) * STEP`` in 0..limit, or NO_OBSTACLE."""
    step = config.step_of_range
    # np.clip's bounds without its per-call overhead (NaN passes through either way).
    q = np.minimum(np.maximum(distance, 0.0), float(limit))
    q = np.minimum(np.floor(q / step + 0.5) * step, limit)
    return np.where(seen, q, config.no_obstacle).astype(np.int64)


def apply_sonar_noise(
    distance: np.ndarray,
    normal: np.ndarray,
    u_miss: np.ndarray,
    u_ghost: np.ndarray,
    u_ghost_dist: np.ndarray,
    config: SimConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """Noisy sonar distances and seen flags from true distances (inf = nothing in range).

    A real echo is missed with probability ``sonar_miss_prob``, otherwise it gets
    Gaussian noise of s.d. ``sonar_noise_sd``; a cell that sees nothing reads a ghost
    at a uniform distance in 0..range with probability ``sonar_ghost_prob``.
    """
    seen = np.isfinite(distance)
    real = seen & (u_miss >= config.sonar_miss_prob)
    ghost = (u_ghost < config.sonar_ghost_prob) > seen  # and not seen
    noisy = np.where(real, distance + config.sonar_noise_sd * normal, 0.0)
    noisy = np.where(ghost, u_ghost_dist * config.range_of_sensor, noisy)
    return noisy, real | ghost


def apply_object_noise(
    distance: np.ndarray,
    seen: np.ndarray,
    normal: np.ndarray,
    u_miss: np.ndarray,
    config: SimConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """Noisy object-sensor distances and seen flags (Gaussian noise and misses, no ghosts)."""
    real = seen & (u_miss >= config.object_miss_prob)
    return np.where(real, distance + config.object_noise_sd * normal, 0.0), real


def object_view(
    rx: np.ndarray,
    ry: np.ndarray,
    heading: np.ndarray,
    ox: np.ndarray,
    oy: np.ndarray,
    config: SimConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """Which object sensor sees the object (``-1`` for none) and its true distance.

    The sensors' views are half-open angular intervals that tile the fan, so at
    most one sensor sees the object; it must also be within ``object_sensor_range``.
    """
    dx = ox - rx
    dy = oy - ry
    dist = np.sqrt(dx * dx + dy * dy)
    bearing = np.arctan2(dy, dx) / _DEG
    rel = np.mod(bearing - heading + 180.0, 360.0) - 180.0
    n = config.no_of_object_sensors
    w = config.object_sensor_width
    half = 0.5 * n * w
    rel = np.where(np.isfinite(rel), rel, 360.0)
    pos = np.floor((half - rel) / w).astype(np.int64)
    in_view = (pos >= 0) & (pos < n) & (dist <= config.object_sensor_range)
    return np.where(in_view, pos, -1), dist
