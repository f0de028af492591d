"""cast_rays (the vectorised grid walk) against a plain one-ray-at-a-time walk, bit for bit.

The oracle below is the straightforward Amanatides–Woo traversal the batched code
started from; the optimised version must return the very same floats (the noise and
quantisation downstream, and the batch == reference tests, rely on it).
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from robotsim.config import SimConfig
from robotsim.sensors import PaddedGrid, cast_rays
from robotsim.world import generate_scenarios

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
) -> None:
    got = cast_rays(PaddedGrid(occupancy, cell), ep, x, y, ang, length)
    _, rows, cols = occupancy.shape
    for i in range(x.size):
        padded = np.ones((rows + 2, cols + 2), dtype=bool)
        padded[1:-1, 1:-1] = occupancy[ep[i]]
        want = walk_one(padded, cell, float(x[i]), float(y[i]), float(ang[i]), float(length[i]))
        assert got[i] == want or (math.isinf(want) and math.isinf(got[i])), (i, got[i], want)


def test_generated_worlds_random_rays() -> None:
    cfg = SimConfig()
    sc = generate_scenarios(list(range(6)), cfg)
    rng = np.random.default_rng(11)
    n = 3000
    ep = rng.integers(0, 6, n)
    x = rng.uniform(0.0, cfg.maxx, n)
    y = rng.uniform(0.0, cfg.maxy, n)
    ang = rng.uniform(-360.0, 720.0, n)
    length = rng.choice([200.0, 40.0, 5.0, 0.0], n)
    check(sc.occupancy, ep, x, y, ang, length, float(cfg.cell_size))


def test_grid_aligned_starts_and_axis_and_diagonal_rays() -> None:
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
    check(sc.occupancy, ep, x, y, ang, length, float(cfg.cell_size))


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    density=st.floats(0.0, 0.6),
    n=st.integers(0, 40),
)
def test_random_small_grids(seed: int, density: float, n: int) -> None:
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
    check(occ, ep, x, y, ang, length, cell)
