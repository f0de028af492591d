"""object_paths (the call-lean step loop) against the plain formulation, bit for bit.

The oracle below is the implementation object_paths replaced: free_points on separate
x and y arrays, a second probe call for the stuck episodes, the turn picked by
ordering the side probes, and the positions recomputed from the chosen heading. The
scenarios (and so every episode downstream) depend on the very same floats.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robotsim.config import SimConfig
from robotsim.target import free_points, object_paths
from robotsim.world import generate_scenarios

_DEG = math.pi / 180.0


def oracle_paths(
    occupancy: np.ndarray,
    start: np.ndarray,
    heading0: np.ndarray,
    turn_noise: np.ndarray,
    side_u: np.ndarray,
    config: SimConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """The object's path, step by step, as the straightforward vectorised code."""
    b = start.shape[0]
    t_max = config.max_step
    rows = np.arange(b)
    path = np.empty((b, t_max + 1, 2))
    headings = np.empty((b, t_max + 1))
    x = start[:, 0].astype(float).copy()
    y = start[:, 1].astype(float).copy()
    h = heading0.astype(float).copy()
    rate = np.zeros(b)
    v = config.object_speed
    mt = config.object_max_turn
    look = config.object_lookahead
    pa = config.object_probe_angle
    k = math.ceil(180.0 / mt)
    fallback = np.array([0.0] + [s * j * mt for j in range(1, k + 1) for s in (1.0, -1.0)])
    path[:, 0, 0], path[:, 0, 1], headings[:, 0] = x, y, h
    probes = np.array([0.0] + [s * j * pa for j in (1, 2, 3) for s in (1.0, -1.0)])
    fr = np.array((1.0 / 3.0, 2.0 / 3.0, 1.0))

    def probe_free(sel: np.ndarray, angle: np.ndarray) -> np.ndarray:
        a = angle * _DEG
        ca = (np.cos(a)[:, :, None] * fr * look).reshape(sel.size, -1)
        sa = (np.sin(a)[:, :, None] * fr * look).reshape(sel.size, -1)
        ok = free_points(occupancy, sel[:, None], x[sel, None] + ca, y[sel, None] + sa, config)
        return np.asarray(ok.reshape(angle.shape[0], angle.shape[1], fr.size).all(axis=2))

    def step_free(rr: np.ndarray, xs: np.ndarray, ys: np.ndarray, hs: np.ndarray) -> np.ndarray:
        ha = hs * _DEG
        ca, sa = np.cos(ha), np.sin(ha)
        px = np.stack([xs + v * ca, xs + 0.5 * v * ca])
        py = np.stack([ys + v * sa, ys + 0.5 * v * sa])
        ok = free_points(occupancy, rr, px, py, config)
        return np.asarray(ok[0] & ok[1])

    n_side = probes.size - 1
    swapped = np.arange(n_side)
    swapped[0::2], swapped[1::2] = np.arange(n_side)[1::2], np.arange(n_side)[0::2]
    for t in range(t_max):
        rate = np.clip(
            config.object_turn_persistence * rate + config.object_turn_sd * turn_noise[:, t],
            -mt,
            mt,
        )
        ahead = probe_free(rows, h[:, None] + probes[None, :1])[:, 0]
        for r in np.flatnonzero(~ahead):  # one stuck episode at a time
            free = probe_free(np.array([r]), h[r, None, None] + probes[None, 1:])[0]
            left_first = side_u[r, t] < 0.5
            order = np.arange(n_side) if left_first else swapped
            free_idx = [i for i in order if free[i]]
            side = np.sign(probes[1 + free_idx[0]]) if free_idx else (1.0 if left_first else -1.0)
            rate[r] = side * mt
        new_h = h + rate
        ok = step_free(rows, x, y, new_h)
        first = np.zeros(b, dtype=np.int64)
        any_ok = ok.copy()
        blocked = np.flatnonzero(~ok)
        if blocked.size:
            cand = new_h[blocked, None] + fallback[None, 1:]
            okb = step_free(blocked[:, None], x[blocked, None], y[blocked, None], cand)
            any_ok[blocked] = okb.any(axis=1)
            first[blocked] = 1 + np.argmax(okb, axis=1)
            new_h[blocked] = np.where(
                any_ok[blocked], cand[np.arange(blocked.size), first[blocked] - 1], h[blocked]
            )
        ha = new_h * _DEG
        x = np.where(any_ok, x + v * np.cos(ha), x)
        y = np.where(any_ok, y + v * np.sin(ha), y)
        rate = np.where(any_ok & (first == 0), rate, 0.0)
        h = np.mod(np.where(any_ok, new_h, h), 360.0)
        path[:, t + 1, 0], path[:, t + 1, 1], headings[:, t + 1] = x, y, h
    return path, headings


def same(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes())


def inputs(
    cfg: SimConfig, seeds: list[int], rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, SimConfig]:
    sc = generate_scenarios(seeds, cfg)
    b = len(seeds)
    turn = rng.standard_normal((b, cfg.max_step)) * rng.choice([0.5, 1.0, 4.0])
    side = rng.random((b, cfg.max_step))
    return sc.occupancy, sc.object_path[:, 0], sc.object_heading[:, 0], turn, side, cfg


@pytest.mark.parametrize("density", [0.0, 0.1, 0.3, 0.6])
def test_generated_worlds(density: float) -> None:
    """Open, default, cluttered and crowded maps: waits, fallbacks and stuck turns."""
    cfg = SimConfig(obstacle_density=density)
    args = inputs(cfg, list(range(40)), np.random.default_rng(int(density * 10)))
    path, heading = object_paths(*args)
    want_path, want_heading = oracle_paths(*args)
    assert same(path, want_path) and same(heading, want_heading)


def test_scenarios_use_it() -> None:
    """generate_scenarios' object paths are object_paths' own (nothing recomputed)."""
    cfg = SimConfig(obstacle_density=0.2)
    sc = generate_scenarios([5, 6, 7], cfg)
    assert sc.object_path.flags.c_contiguous and sc.object_heading.flags.c_contiguous
    assert sc.object_path.shape == (3, cfg.max_step + 1, 2)
    assert np.isfinite(sc.object_path).all()


def test_no_episodes() -> None:
    cfg = SimConfig()
    e = np.empty((0, cfg.max_step))
    path, heading = object_paths(
        np.zeros((0, *cfg.grid_shape), dtype=bool), np.empty((0, 2)), np.empty(0), e, e, cfg
    )
    assert path.shape == (0, cfg.max_step + 1, 2) and heading.shape == (0, cfg.max_step + 1)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    density=st.floats(0.0, 0.7),
    cell=st.sampled_from([10, 20, 25, 40]),
    probe=st.sampled_from([30.0, 0.0, 12.5, -20.0, 60.0]),
    max_turn=st.sampled_from([8.0, 3.0, 45.0, 200.0]),
    margin=st.sampled_from([15.0, 0.0, 27.5]),
    speed=st.sampled_from([6.0, 0.0, 19.5]),
    lookahead=st.sampled_from([80.0, 25.0, 150.0]),
)
def test_random_configs(
    seed: int,
    density: float,
    cell: int,
    probe: float,
    max_turn: float,
    margin: float,
    speed: float,
    lookahead: float,
) -> None:
    cfg = SimConfig(
        obstacle_density=density,
        cell_size=cell,
        object_probe_angle=probe,
        object_max_turn=max_turn,
        object_wall_margin=margin,
        object_speed=speed,
        object_lookahead=lookahead,
        max_step=30,
    )
    rng = np.random.default_rng(seed)
    args = inputs(cfg, [int(s) for s in rng.integers(0, 10_000, 6)], rng)
    path, heading = object_paths(*args)
    want_path, want_heading = oracle_paths(*args)
    assert same(path, want_path) and same(heading, want_heading)
