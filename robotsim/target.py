"""The moving object: a smooth path through free space, computed ahead for B episodes (D11).

The object ignores the robot, so its whole path is part of the episode's scenario. Its
turning rate is persistent (an AR(1) process with bounded rate), it turns away from
obstacles and walls seen by three look-ahead probes, and it never enters an obstacle
cell: if its next position would be blocked it takes the nearest free heading, or waits.

The step loop is numpy-call-bound at the usual batch sizes, so it keeps x and y stacked
in one ``(2, ...)`` array (one free-space test per probe set), looks the turn of a
blocked episode up in a table, and reuses the tested end points as the new positions;
every float is computed by the same operations, in the same order, as the plain
formulation (tests/robotsim/target_oracle.py; tests/robotsim/test_sim_target_fast.py
holds both loops to it bit for bit).

With numba installed (the ``fast`` extra) and ``ROBOTSIM_JIT`` not ``0``, the loop runs
one episode at a time in :func:`robotsim._jit.object_paths_kernel`, computing each float
as here; it needs cos/sin inside the loop, so it is only used where numba's (libm's)
cos/sin give numpy's floats (:func:`robotsim._jit.trig_matches_numpy`).
"""

from __future__ import annotations

import math
import os
from types import ModuleType
from typing import NamedTuple

import numpy as np

from robotsim.config import SimConfig

__all__ = ["FreeSpace", "ObjectMotion", "free_points", "object_paths"]

_DEG = math.pi / 180.0


class FreeSpace(NamedTuple):
    """The free-space test as the kernel takes it (``robotsim._jit._free``): the free
    flags of every episode's cells, the margin box ``lo..hix``, ``lo..hiy``, the cell
    size, whether ``floor(p / cell)`` is exact (:class:`_FreeTest`), the grid's columns."""

    free: np.ndarray
    lo: float
    hix: float
    hiy: float
    cell: float
    exact_div: bool
    cols: int


class ObjectMotion(NamedTuple):
    """The object's motion parameters and tables (:func:`object_paths`), for both loops.

    Attributes:
        persistence, max_turn: the turning rate's AR(1) factor and bound.
        speed, half_speed: the step's length and its midpoint's distance.
        lookahead, fractions: the probes' length and the fractions of it tested.
        probes: the side probes' angles, in pairs ``(+j*pa, -j*pa)``, j = 1, 2, 3.
        turn_table: :func:`_turn_table` of the probes.
        fallback: the fallback turns, nearest first: ``+mt, -mt, +2mt, …`` to 180 degrees.
    """

    persistence: float
    max_turn: float
    speed: float
    half_speed: float
    lookahead: float
    fractions: np.ndarray
    probes: np.ndarray
    turn_table: np.ndarray
    fallback: np.ndarray


def _turn_table(probes: np.ndarray, max_turn: float) -> np.ndarray:
    """Rate ``±max_turn`` for every pattern of free side probes and side tried first.

    Entry ``code + 2**n * left_first`` (``code`` has bit i set when probe i is free)
    is ``sign(probe) * max_turn`` for the first free probe in the order left, right of
    each pair (right, left when not ``left_first``), or ``±max_turn`` toward the side
    tried first when none is free.
    """
    n = probes.size
    out = np.empty(2 << n)
    for left_first in (False, True):
        order = [i + d for i in range(0, n, 2) for d in ((0, 1) if left_first else (1, 0))]
        for code in range(1 << n):
            pick = next((i for i in order if code >> i & 1), None)
            side = np.sign(probes[pick]) if pick is not None else (1.0 if left_first else -1.0)
            out[code + (1 << n) * left_first] = side * max_turn
    return out


def _motion(config: SimConfig) -> ObjectMotion:
    """``config``'s :class:`ObjectMotion`."""
    mt = config.object_max_turn
    pa = config.object_probe_angle
    v = config.object_speed
    k = math.ceil(180.0 / mt)
    fallback = np.array([s * j * mt for j in range(1, k + 1) for s in (1.0, -1.0)])
    probes = np.array([s * j * pa for j in (1, 2, 3) for s in (1.0, -1.0)])
    return ObjectMotion(
        float(config.object_turn_persistence),
        float(mt),
        float(v),
        float(0.5 * v),
        float(config.object_lookahead),
        np.array((1.0 / 3.0, 2.0 / 3.0, 1.0)),
        probes,
        _turn_table(probes, mt),
        fallback,
    )


def free_points(
    occupancy: np.ndarray, rows: np.ndarray, x: np.ndarray, y: np.ndarray, config: SimConfig
) -> np.ndarray:
    """True where point ``(x, y)`` of episode ``rows`` is in a free cell away from the walls."""
    m = config.object_wall_margin
    inside = (x >= m) & (x <= config.maxx - m) & (y >= m) & (y <= config.maxy - m)
    nr, nc = config.grid_shape
    ix = (x // config.cell_size).astype(np.int64)
    iy = (y // config.cell_size).astype(np.int64)
    flat = np.take(occupancy.reshape(-1), (rows * nr + iy) * nc + ix, mode="clip")
    return np.asarray(inside & ~flat)


class _FreeTest:
    """:func:`free_points` for stacked points ``p[0] = x, p[1] = y`` of shape ``(2, B, ...)``.

    Cell indices are summed in floats (exact: small integers); a point outside the
    margin box may get any index, it is masked by ``inside`` (``take`` clips). For a
    point ``x >= 0`` (inside, with a margin >= 0) and an integer cell size ``c``,
    ``floor(x / c)`` equals ``x // c`` (numpy's exact floor): ``(k*c - d) / c`` with
    ``d`` at least one ulp of ``x`` lies more than half an ulp of ``k`` below ``k``, so
    it never rounds up to ``k``. The division is an order of magnitude cheaper.
    """

    def __init__(self, occupancy: np.ndarray, config: SimConfig) -> None:
        m = config.object_wall_margin
        self.lo = m
        self.hi = np.array([config.maxx - m, config.maxy - m], dtype=float)
        self.cs = float(config.cell_size)
        self.exact_div = self.cs.is_integer() and self.cs > 0 and m >= 0
        self.nc = config.grid_shape[1]
        self.free = ~occupancy.reshape(-1)
        b = occupancy.shape[0]
        self.base = np.arange(b, dtype=float) * float(occupancy[0].size) if b else np.zeros(0)

    @property
    def space(self) -> FreeSpace:
        """This test as the kernel takes it."""
        hix, hiy = float(self.hi[0]), float(self.hi[1])
        return FreeSpace(self.free, float(self.lo), hix, hiy, self.cs, self.exact_div, self.nc)

    def __call__(self, p: np.ndarray, base: np.ndarray) -> np.ndarray:
        """Free flags of shape ``p.shape[1:]``; ``base`` broadcasts against ``p[0]``."""
        hi = self.hi.reshape((2, *(1,) * (p.ndim - 1)))
        ok = p >= self.lo
        ok &= p <= hi
        inside = ok[0] & ok[1]
        if self.exact_div:
            f = p / self.cs
            np.floor(f, out=f)
        else:
            f = p // self.cs
        idx = f[1] * self.nc
        idx += f[0]
        idx += base
        inside &= self.free.take(idx.astype(np.int64), mode="clip")
        return inside


def _jit_kernels() -> ModuleType | None:
    """:mod:`robotsim._jit` when numba imports (on the first call), ``ROBOTSIM_JIT`` is
    not ``0`` and numba's cos/sin agree with numpy's here; else None."""
    if os.environ.get("ROBOTSIM_JIT", "") == "0":
        return None
    from robotsim import _jit

    return _jit if _jit.AVAILABLE and _jit.trig_matches_numpy() else None


def _draws(
    turn_noise: np.ndarray, side_u: np.ndarray, motion: ObjectMotion, config: SimConfig
) -> tuple[np.ndarray, np.ndarray]:
    """The ``(B, T)`` turning-rate noise (``object_turn_sd * turn_noise``) and the turn
    table's offset of the side tried first (from ``side_u``)."""
    t_max = config.max_step
    noise = config.object_turn_sd * turn_noise[:, :t_max]
    left = np.where(side_u[:, :t_max] < 0.5, 1 << motion.probes.size, 0)
    return noise, left


def _jit_paths(
    jit: ModuleType,
    free: _FreeTest,
    start: np.ndarray,
    heading0: np.ndarray,
    turn_noise: np.ndarray,
    side_u: np.ndarray,
    config: SimConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`object_paths` by the compiled loop, from the same tables and draws."""
    b = start.shape[0]
    t_max = config.max_step
    motion = _motion(config)
    noise, left = _draws(turn_noise, side_u, motion, config)
    path = np.empty((b, t_max + 1, 2))
    head = np.empty((b, t_max + 1))
    jit.object_paths_kernel(
        free.space,
        free.base,
        np.ascontiguousarray(start, dtype=np.float64),
        np.ascontiguousarray(heading0, dtype=np.float64),
        np.ascontiguousarray(noise, dtype=np.float64),
        np.ascontiguousarray(left, dtype=np.int64),
        motion,
        path,
        head,
    )
    return path, head


def object_paths(
    occupancy: np.ndarray,
    start: np.ndarray,
    heading0: np.ndarray,
    turn_noise: np.ndarray,
    side_u: np.ndarray,
    config: SimConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """Object positions ``(B, T+1, 2)`` and headings ``(B, T+1)`` for B episodes.

    Per step: the turning rate is ``clip(persistence * rate + turn_sd * noise, ±max_turn)``;
    if the centre look-ahead probe (points at 1/3, 2/3 and 1 of the look-ahead distance)
    is blocked, the rate becomes ``±max_turn`` toward the first free side probe (``±pa``,
    ``±2pa``, ``±3pa`` for ``pa = object_probe_angle``, nearest first, the side tried
    first drawn from ``side_u``; with none free, that side). The object then steps
    ``object_speed`` along the new heading if the end point and midpoint are free, else
    along the nearest free heading of ``new ± k·max_turn`` (rate reset to 0), else it
    waits.

    Args:
        occupancy: ``(B, rows, cols)`` obstacle grid.
        start: ``(B, 2)`` start positions (in cleared free space).
        heading0: ``(B,)`` start headings, degrees.
        turn_noise: ``(B, T)`` standard normal draws for the turning rate.
        side_u: ``(B, T)`` U(0,1) draws breaking ties between turning left and right.
        config: the simulator configuration.
    """
    b = start.shape[0]
    t_max = config.max_step
    if b == 0:
        return np.empty((0, t_max + 1, 2)), np.empty((0, t_max + 1))
    free = _FreeTest(occupancy, config)
    jit = _jit_kernels()
    if jit is not None:
        return _jit_paths(jit, free, start, heading0, turn_noise, side_u, config)
    return _numpy_paths(free, start, heading0, turn_noise, side_u, config)


def _numpy_paths(
    free: _FreeTest,
    start: np.ndarray,
    heading0: np.ndarray,
    turn_noise: np.ndarray,
    side_u: np.ndarray,
    config: SimConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`object_paths` in numpy: all episodes step by step."""
    b = start.shape[0]
    t_max = config.max_step
    m = _motion(config)
    # Positions and headings are written step-major and transposed once at the end.
    path_t = np.empty((t_max + 1, 2, b))
    head_t = np.empty((t_max + 1, b))
    pos = path_t[0]
    pos[0] = start[:, 0]
    pos[1] = start[:, 1]
    h = heading0.astype(float).copy()
    head_t[0] = h
    rate = np.zeros(b)
    # Per-step draws, step-major so each step reads one contiguous row.
    noise, left = _draws(turn_noise, side_u, m, config)
    noise_t = np.ascontiguousarray(noise.T)
    left_t = np.ascontiguousarray(left.T)
    reach = np.array([m.speed, m.half_speed])  # the step's end point and midpoint
    cs_s = np.empty((2, b))
    for t in range(t_max):
        # np.clip's bounds, without its per-call overhead (no NaN here).
        rate = np.minimum(np.maximum(m.persistence * rate + noise_t[t], -m.max_turn), m.max_turn)
        _look_ahead(free, pos, h, rate, left_t[t], m, cs_s)
        new_h = h + rate
        nxt = path_t[t + 1]
        ok = _move(free, pos, h, new_h, nxt, m, reach, cs_s)
        if ok is not None:
            rate = np.where(ok, rate, 0.0)
        h = np.mod(new_h, 360.0)
        head_t[t + 1] = h
        pos = nxt
    return np.ascontiguousarray(path_t.transpose(2, 0, 1)), np.ascontiguousarray(head_t.T)


def _look_ahead(
    free: _FreeTest,
    pos: np.ndarray,
    h: np.ndarray,
    rate: np.ndarray,
    left: np.ndarray,
    m: ObjectMotion,
    cs_s: np.ndarray,
) -> None:
    """Look ahead along a fan of directions; where the way ahead is blocked, turn as hard
    as allowed toward the nearest free direction (``rate`` in place; ``left``: the
    turn table's offset of the side tried first, ties broken at random)."""
    a = h * _DEG
    np.cos(a, out=cs_s[0])
    np.sin(a, out=cs_s[1])
    off = cs_s[..., None] * m.fractions
    off *= m.lookahead
    off += pos[:, :, None]
    ahead = free(off, free.base[:, None]).all(axis=1)
    if ahead.all():
        return
    stuck = np.flatnonzero(~ahead)
    a = h[stuck, None] + m.probes
    a *= _DEG
    cs_p = np.empty((2, *a.shape))
    np.cos(a, out=cs_p[0])
    np.sin(a, out=cs_p[1])
    off = cs_p[..., None] * m.fractions
    off *= m.lookahead
    off += pos[:, stuck, None, None]
    pf = free(off, free.base[stuck, None, None]).all(axis=2)
    # The turn of a blocked episode as a function of which side probes are free and
    # of the side tried first, tabulated: index = sum(free_i << i) + 64 * left_first.
    code_w = 1 << np.arange(m.probes.size)
    rate[stuck] = m.turn_table[pf @ code_w + left[stuck]]


def _move(
    free: _FreeTest,
    pos: np.ndarray,
    h: np.ndarray,
    new_h: np.ndarray,
    nxt: np.ndarray,
    m: ObjectMotion,
    reach: np.ndarray,
    cs_s: np.ndarray,
) -> np.ndarray | None:
    """The next step into ``nxt``: along ``new_h`` if free, else the nearest free fallback
    heading (``new_h`` in place), else waiting; the episodes that took ``new_h`` as it
    was, or None when all did. The tested end points are the new positions."""
    ha = new_h * _DEG
    np.cos(ha, out=cs_s[0])
    np.sin(ha, out=cs_s[1])
    pts = cs_s[:, None, :] * reach[:, None]
    pts += pos[:, None, :]
    fs = free(pts, free.base[None, :])
    ok = fs[0] & fs[1]
    nxt[...] = pts[:, 0, :]
    if ok.all():
        return None
    blocked = np.flatnonzero(~ok)
    cand = new_h[blocked, None] + m.fallback
    ca = cand * _DEG
    cs_b = np.stack([np.cos(ca), np.sin(ca)])
    pb = cs_b[:, None, :, :] * reach[:, None, None]
    pb += pos[:, None, blocked, None]
    fb = free(pb, free.base[None, blocked, None])
    okb = fb[0] & fb[1]
    first = np.argmax(okb, axis=1)
    got = okb[np.arange(blocked.size), first]
    ends = pb[:, 0, np.arange(blocked.size), first]
    nxt[:, blocked] = np.where(got, ends, pos[:, blocked])
    new_h[blocked] = np.where(got, cand[np.arange(blocked.size), first], h[blocked])
    return ok
