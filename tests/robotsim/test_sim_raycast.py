"""cast_rays (the vectorised grid walk) against a plain one-ray-at-a-time walk, bit for bit.

The oracle below is the straightforward Amanatides–Woo traversal the batched code
started from; the optimised versions (the compacting walk and the fixed-call merge
that cast_rays picks between) must return the very same floats (the noise and
quantisation downstream, and the batch == reference tests, rely on it).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robotsim.config import SimConfig
from robotsim.sensors import PaddedGrid, _merge_rays, _walk_rays, cast_rays
from robotsim.world import generate_scenarios

Caster = Callable[..., np.ndarray]


def merge(
    grid: PaddedGrid,
    ep: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    ang: np.ndarray,
    length: np.ndarray | float,
) -> np.ndarray:
    """The fixed-call merge, forced (cast_rays only uses it for small work)."""
    k = math.ceil(max(float(np.max(length)), 0.0) / grid.cell) + 1 if np.size(x) else 1
    return _merge_rays(grid, ep, x, y, ang, length, k)


CASTERS = pytest.mark.parametrize(
    "cast", [cast_rays, _walk_rays, merge], ids=["cast_rays", "walk", "merge"]
)

_DEG = math.pi / 180.0
_TINY = 1e-300


def walk_one(
    padded: np.ndarray, c: float, x: float, y: float, angle: float, length: float
) -> float:
    """One ray through one padded grid, cell by cell (x wins ties), as plain Python."""
    a = np.float64(angle) * _DEG
    dx, dy = float(np.cos(a)), float(np.sin(a))
    ix, iy = math.floor(x / c), math.floor(y / c)
    if padded[iy + 1, ix + 1]:
        return 0.0
    dx = _TINY if dx == 0.0 else dx
    dy = _TINY if dy == 0.0 else dy
    bx = (ix + (dx > 0)) * c
    by = (iy + (dy > 0)) * c
    sbx = c if dx > 0 else -c
    sby = c if dy > 0 else -c
    while True:
        with np.errstate(over="ignore"):
            tmx = float(np.float64(bx - x) / np.float64(dx))
            tmy = float(np.float64(by - y) / np.float64(dy))
        if tmx <= tmy:
            t = tmx
            bx += sbx
            ix += 1 if dx > 0 else -1
        else:
            t = tmy
            by += sby
            iy += 1 if dy > 0 else -1
        if t > length:
            return math.inf
        if padded[iy + 1, ix + 1]:
            return t


def check(
    occupancy: np.ndarray,
    ep: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    ang: np.ndarray,
    length: np.ndarray,
    cell: float,
    cast: Caster = cast_rays,
) -> None:
    got = cast(PaddedGrid(occupancy, cell), ep, x, y, ang, length)
    assert got.shape == x.shape and got.dtype == np.float64
    _, rows, cols = occupancy.shape
    for i in range(x.size):
        padded = np.ones((rows + 2, cols + 2), dtype=bool)
        padded[1:-1, 1:-1] = occupancy[ep[i]]
        want = walk_one(padded, cell, float(x[i]), float(y[i]), float(ang[i]), float(length[i]))
        # Same float, same sign of zero (inf compares equal to inf).
        assert np.float64(got[i]).tobytes() == np.float64(want).tobytes(), (i, got[i], want)


@CASTERS
def test_generated_worlds_random_rays(cast: Caster) -> None:
    cfg = SimConfig()
    sc = generate_scenarios(list(range(6)), cfg)
    rng = np.random.default_rng(11)
    n = 3000
    ep = rng.integers(0, 6, n)
    x = rng.uniform(0.0, cfg.maxx, n)
    y = rng.uniform(0.0, cfg.maxy, n)
    ang = rng.uniform(-360.0, 720.0, n)
    length = rng.choice([200.0, 40.0, 5.0, 0.0], n)
    check(sc.occupancy, ep, x, y, ang, length, float(cfg.cell_size), cast)


@CASTERS
def test_grid_aligned_starts_and_axis_and_diagonal_rays(cast: Caster) -> None:
    """Rays from cell corners and edges along the axes and diagonals: the tie cases."""
    cfg = SimConfig(obstacle_density=0.3)
    sc = generate_scenarios([3, 4], cfg)
    rng = np.random.default_rng(5)
    n = 2000
    ep = rng.integers(0, 2, n)
    x = rng.integers(0, cfg.maxx // 10, n) * 10.0
    y = rng.integers(0, cfg.maxy // 10, n) * 10.0
    ang = rng.choice([0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0, -90.0, 360.0], n)
    length = rng.choice([200.0, 40.0, 20.0], n)
    check(sc.occupancy, ep, x, y, ang, length, float(cfg.cell_size), cast)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    density=st.floats(0.0, 0.6),
    n=st.integers(0, 40),
    which=st.sampled_from(["cast_rays", "walk", "merge"]),
)
def test_random_small_grids(seed: int, density: float, n: int, which: str) -> None:
    rng = np.random.default_rng(seed)
    occ = rng.random((2, 6, 8)) < density
    cell = 10.0
    ep = rng.integers(0, 2, n)
    x = rng.uniform(0.0, 80.0, n)
    y = rng.uniform(0.0, 60.0, n)
    snap = rng.random(n) < 0.3
    x[snap] = np.floor(x[snap] / 5.0) * 5.0
    y[snap] = np.floor(y[snap] / 5.0) * 5.0
    ang = np.where(rng.random(n) < 0.3, rng.integers(0, 8, n) * 45.0, rng.uniform(0, 360, n))
    length = rng.uniform(0.0, 120.0, n)
    cast = {"cast_rays": cast_rays, "walk": _walk_rays, "merge": merge}[which]
    check(occ, ep, x, y, ang, length, cell, cast)


@settings(max_examples=150, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    density=st.floats(0.0, 0.7),
    cell=st.sampled_from([10.0, 20.0, 25.0, 7.0]),
    shape=st.tuples(st.integers(1, 7), st.integers(1, 7)),
    n=st.integers(0, 60),
    scalar_length=st.booleans(),
    which=st.sampled_from(["cast_rays", "walk", "merge"]),
)
def test_ties_corners_axes_and_lengths(
    seed: int,
    density: float,
    cell: float,
    shape: tuple[int, int],
    n: int,
    scalar_length: bool,
    which: str,
) -> None:
    """Starts on cell corners and edges, axis-parallel and diagonal rays, lengths on
    cell multiples, per-ray or one length: where crossing times tie."""
    rng = np.random.default_rng(seed)
    rows, cols = shape
    occ = rng.random((3, rows, cols)) < density
    ep = rng.integers(0, 3, n)
    # A mix of grid points (corners / edges, incl. the far edge), and free positions.
    gx = rng.integers(0, 2 * cols + 1, n) * (cell / 2)
    gy = rng.integers(0, 2 * rows + 1, n) * (cell / 2)
    fx = rng.uniform(0.0, cols * cell, n)
    fy = rng.uniform(0.0, rows * cell, n)
    pick = rng.choice([0, 0, 1, 2], n)
    x = np.where(pick == 0, gx, np.where(pick == 1, fx, gx))
    y = np.where(pick == 0, gy, np.where(pick == 1, fy, fy))
    ang = np.where(
        rng.random(n) < 0.7,
        rng.integers(-8, 17, n) * 45.0,
        rng.uniform(-360.0, 360.0, n),
    )
    lengths = np.where(
        rng.random(n) < 0.5,
        rng.integers(0, 11, n) * (cell / 2),
        rng.uniform(0.0, 1.5 * cell * max(rows, cols), n),
    )
    cast = {"cast_rays": cast_rays, "walk": _walk_rays, "merge": merge}[which]
    if scalar_length:
        length = float(lengths[0]) if n else 40.0
        got = cast(PaddedGrid(occ, cell), ep, x, y, ang, length)
        check(occ, ep, x, y, ang, np.full(n, length), cell, lambda *a: got)
    else:
        check(occ, ep, x, y, ang, lengths, cell, cast)


@pytest.mark.parametrize("length", [math.inf, 1e6], ids=["inf", "huge"])
def test_unbounded_rays_stop_at_the_ring(length: float) -> None:
    """Any ray ends at an obstacle or the ring around the map, however long it may be."""
    cfg = SimConfig(obstacle_density=0.05)
    sc = generate_scenarios([1, 2], cfg)
    rng = np.random.default_rng(3)
    n = 300
    ep = rng.integers(0, 2, n)
    x = rng.uniform(0.0, cfg.maxx, n)
    y = rng.uniform(0.0, cfg.maxy, n)
    ang = np.where(rng.random(n) < 0.3, rng.integers(0, 8, n) * 45.0, rng.uniform(0, 360, n))
    for cast in (cast_rays, _walk_rays):
        check(sc.occupancy, ep, x, y, ang, np.full(n, length), float(cfg.cell_size), cast)
    got = cast_rays(PaddedGrid(sc.occupancy, cfg.cell_size), ep, x, y, ang, length)
    assert np.isfinite(got).all()


def test_non_integer_cell_size_uses_the_walk() -> None:
    """The merge needs c * integer to be exact; a fractional cell size falls back."""
    rng = np.random.default_rng(8)
    occ = rng.random((2, 5, 6)) < 0.3
    cell = 0.1
    n = 400
    ep = rng.integers(0, 2, n)
    x = rng.uniform(0.0, 0.6, n)
    y = rng.uniform(0.0, 0.5, n)
    ang = rng.uniform(0.0, 360.0, n)
    check(occ, ep, x, y, ang, rng.uniform(0.0, 0.8, n), cell, cast_rays)
