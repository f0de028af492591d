"""The moving object: a smooth path through free space, computed ahead for B episodes (SPEC D11).

The object ignores the robot, so its whole path is part of the episode's scenario. Its
turning rate is persistent (an AR(1) process with bounded rate), it turns away from
obstacles and walls seen by three look-ahead probes, and it never enters an obstacle
cell: if its next position would be blocked it takes the nearest free heading, or waits.
"""

from __future__ import annotations

import math

import numpy as np

from robotsim.config import SimConfig

__all__ = ["free_points", "object_paths"]

_DEG = math.pi / 180.0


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


def object_paths(
    occupancy: np.ndarray,
    start: np.ndarray,
    heading0: np.ndarray,
    turn_noise: np.ndarray,
    side_u: np.ndarray,
    config: SimConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """Object positions ``(B, T+1, 2)`` and headings ``(B, T+1)`` for B episodes.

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
    # Fallback headings, nearest first: 0, +mt, -mt, +2mt, ... up to 180 degrees.
    k = math.ceil(180.0 / mt)
    fallback = np.array([0.0] + [s * j * mt for j in range(1, k + 1) for s in (1.0, -1.0)])
    path[:, 0, 0], path[:, 0, 1], headings[:, 0] = x, y, h

    probes = np.array([0.0] + [s * j * pa for j in (1, 2, 3) for s in (1.0, -1.0)])
    fracs = (1.0 / 3.0, 2.0 / 3.0, 1.0)

    fr = np.array(fracs)

    def probe_free(sel: np.ndarray, angle: np.ndarray) -> np.ndarray:
        a = angle * _DEG
        ca = (np.cos(a)[:, :, None] * fr * look).reshape(sel.size, -1)
        sa = (np.sin(a)[:, :, None] * fr * look).reshape(sel.size, -1)
        # sel[:, None] broadcasts against the points inside free_points.
        ok = free_points(occupancy, sel[:, None], x[sel, None] + ca, y[sel, None] + sa, config)
        return np.asarray(ok.reshape(angle.shape[0], angle.shape[1], fr.size).all(axis=2))

    def step_free(rr: np.ndarray, xs: np.ndarray, ys: np.ndarray, hs: np.ndarray) -> np.ndarray:
        # The end point and the midpoint of the step, tested in one call.
        ha = hs * _DEG
        ca, sa = np.cos(ha), np.sin(ha)
        px = np.stack([xs + v * ca, xs + 0.5 * v * ca])
        py = np.stack([ys + v * sa, ys + 0.5 * v * sa])
        ok = free_points(occupancy, rr, px, py, config)  # rr broadcasts against the points
        return np.asarray(ok[0] & ok[1])

    n_side = probes.size - 1
    side_order = (np.arange(n_side), _swap_pairs(n_side))
    for t in range(t_max):
        # np.clip's bounds, without its per-call overhead (no NaN here).
        rate = np.minimum(
            np.maximum(
                config.object_turn_persistence * rate + config.object_turn_sd * turn_noise[:, t],
                -mt,
            ),
            mt,
        )
        # Look ahead along a fan of directions; if the way ahead is blocked, turn as
        # hard as allowed toward the nearest free direction (ties broken at random).
        ahead = probe_free(rows, h[:, None] + probes[None, :1])[:, 0]
        stuck = np.flatnonzero(~ahead)
        if stuck.size:
            free = probe_free(stuck, h[stuck, None] + probes[None, 1:])
            left_first = side_u[stuck, t] < 0.5
            order = np.where(left_first[:, None], *side_order)
            ar = np.arange(stuck.size)
            free_ordered = free[ar[:, None], order]
            pick = order[ar, np.argmax(free_ordered, axis=1)]
            side = np.sign(probes[1 + pick])
            side = np.where(free_ordered.any(axis=1), side, np.where(left_first, 1.0, -1.0))
            rate[stuck] = side * mt
        # The next step: the chosen heading if free, else the nearest free fallback heading.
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


def _swap_pairs(n: int) -> np.ndarray:
    """Side-probe order 1, 0, 3, 2, ...: the right-hand probe of each pair first."""
    out = np.arange(n)
    out[0::2], out[1::2] = np.arange(n)[1::2], np.arange(n)[0::2]
    return out
