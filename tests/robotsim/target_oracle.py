"""The moving object's path written plainly: the oracle ``robotsim.target.object_paths``
is held to, bit for bit (tests/robotsim/test_sim_target_fast.py; bench/sim_kernels.py
times against it).

It is the straightforward vectorised formulation: free_points on separate x and y
arrays, a second probe call for each stuck episode, the turn picked by ordering the
side probes, and the positions recomputed from the chosen heading. The scenarios (and
so every episode downstream) depend on the very same floats.
"""

from __future__ import annotations

import math

import numpy as np

from robotsim.config import SimConfig
from robotsim.target import free_points

__all__ = ["oracle_paths"]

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
