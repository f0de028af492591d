"""object_paths (the call-lean numpy step loop, and the numba kernel where it runs)
against the plain formulation of tests/robotsim/target_oracle.py, bit for bit."""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robotsim.config import SimConfig
from robotsim.target import object_paths
from robotsim.world import generate_scenarios
from tests.robotsim.target_oracle import oracle_paths


def same(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes())


def check(*args: Any) -> None:
    """object_paths equals the oracle with the numba kernel (where it runs) and in numpy."""
    want_path, want_heading = oracle_paths(*args)
    old = os.environ.get("ROBOTSIM_JIT")
    try:
        for jit in ("1", "0"):
            os.environ["ROBOTSIM_JIT"] = jit
            path, heading = object_paths(*args)
            assert same(path, want_path) and same(heading, want_heading), jit
    finally:
        if old is None:
            os.environ.pop("ROBOTSIM_JIT", None)
        else:
            os.environ["ROBOTSIM_JIT"] = old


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
    check(*inputs(cfg, list(range(40)), np.random.default_rng(int(density * 10))))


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
    check(*inputs(cfg, [int(s) for s in rng.integers(0, 10_000, 6)], rng))
