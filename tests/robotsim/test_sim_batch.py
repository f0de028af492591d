"""Batched stepping: seeded determinism, batch independence, agreement with the reference."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robotsim import (
    EpisodeResults,
    RandomController,
    ReactiveController,
    SimConfig,
    generate_scenarios,
    run_episode,
    run_episodes,
)

FIELDS = ("payoff", "success", "steps_survived", "failure", "distance", "max_displacement", "bumps")


def assert_same(a: EpisodeResults, i: int, b: EpisodeResults, j: int) -> None:
    for f in FIELDS:
        assert getattr(a, f)[i] == getattr(b, f)[j], f


@pytest.mark.parametrize("task", ["avoid", "track", "combined"])
def test_seeded_determinism(task: str) -> None:
    cfg = SimConfig()
    a = run_episodes(task, ReactiveController(cfg), range(40), cfg, record=True)
    b = run_episodes(task, ReactiveController(cfg), range(40), cfg, record=True)
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    assert a.trajectories is not None and b.trajectories is not None
    np.testing.assert_array_equal(a.trajectories.obs, b.trajectories.obs)
    np.testing.assert_array_equal(a.trajectories.robot, b.trajectories.robot)


def test_scenarios_depend_only_on_their_seed() -> None:
    cfg = SimConfig()
    big = generate_scenarios([3, 11, 42, 7], cfg)
    one = generate_scenarios([42], cfg)
    for name in ("occupancy", "robot_start", "object_path", "normals", "uniforms"):
        np.testing.assert_array_equal(getattr(big, name)[2], getattr(one, name)[0])
    other = generate_scenarios([43], cfg)
    assert not np.array_equal(other.occupancy, one.occupancy)


@pytest.mark.parametrize("task", ["avoid", "track", "combined"])
def test_episode_result_does_not_depend_on_the_batch(task: str) -> None:
    """Noise on: seed s gives the same episode alone, in a batch, or split across workers."""
    cfg = SimConfig()
    seeds = list(range(100, 130))
    whole = run_episodes(task, ReactiveController(cfg), seeds, cfg)
    halves = [
        run_episodes(task, ReactiveController(cfg), seeds[:13], cfg),
        run_episodes(task, ReactiveController(cfg), seeds[13:], cfg),
    ]
    rev = run_episodes(task, ReactiveController(cfg), seeds[::-1], cfg)
    for i, _s in enumerate(seeds):
        part, k = (halves[0], i) if i < 13 else (halves[1], i - 13)
        assert_same(whole, i, part, k)
        assert_same(whole, i, rev, len(seeds) - 1 - i)


def test_seed_sequences_are_not_consumed() -> None:
    cfg = SimConfig()
    seqs = [np.random.SeedSequence(5), np.random.SeedSequence(6)]
    a = run_episodes("avoid", ReactiveController(cfg), seqs, cfg)
    b = run_episodes("avoid", ReactiveController(cfg), seqs, cfg)
    c = run_episodes("avoid", ReactiveController(cfg), [5, 6], cfg)
    np.testing.assert_array_equal(a.payoff, b.payoff)
    np.testing.assert_array_equal(a.payoff, c.payoff)


def test_bad_seed_is_rejected() -> None:
    with pytest.raises(TypeError, match="seed"):
        run_episodes("avoid", ReactiveController(), [-1])


def check_against_reference(task: str, seeds: list[int], cfg: SimConfig) -> None:
    batch = run_episodes(task, ReactiveController(cfg), seeds, cfg, record=True)
    tr = batch.trajectories
    assert tr is not None
    for i, s in enumerate(seeds):
        ref = run_episode(task, ReactiveController(cfg), s, cfg)
        assert ref.failure == batch.failure[i]
        assert ref.steps_survived == batch.steps_survived[i]
        assert ref.payoff == batch.payoff[i]
        assert ref.success == batch.success[i]
        n = len(ref.observations)
        # Quantised readings identical; positions equal to float rounding.
        np.testing.assert_array_equal(np.array(ref.observations), tr.obs[i, :n])
        np.testing.assert_array_equal(np.array(ref.actions), tr.actions[i, :n])
        m = len(ref.robot)
        np.testing.assert_allclose(np.array(ref.robot), tr.robot[i, :m], rtol=0, atol=1e-9)
        np.testing.assert_allclose(np.array(ref.heading), tr.heading[i, :m], rtol=0, atol=1e-9)
        assert abs(ref.distance - batch.distance[i]) < 1e-9
        assert abs(ref.max_displacement - batch.max_displacement[i]) < 1e-9


@settings(max_examples=25, deadline=None)
@given(
    st.sampled_from(["avoid", "track", "combined"]),
    st.lists(st.integers(0, 2**32), min_size=1, max_size=3, unique=True),
    st.sampled_from([0.0, 0.1, 0.25]),
)
def test_batch_equals_reference_noise_off(task: str, seeds: list[int], density: float) -> None:
    check_against_reference(task, seeds, SimConfig(obstacle_density=density).noiseless())


@pytest.mark.parametrize("task", ["avoid", "combined"])
def test_batch_equals_reference_with_noise_and_other_sensors(task: str) -> None:
    cfg = SimConfig(rays_per_cell=3, object_sensor_width=10.0, cell_size=10)
    check_against_reference(task, [1, 2, 3, 4], cfg)


def test_random_controller_agrees_with_reference_for_one_seed() -> None:
    """The controller's stream for a one-seed batch is the one the reference uses."""
    cfg = SimConfig()
    b = run_episodes("avoid", RandomController(cfg), [77], cfg)
    r = run_episode("avoid", RandomController(cfg), 77, cfg)
    assert r.steps_survived == b.steps_survived[0] and r.payoff == b.payoff[0]


def test_empty_batch() -> None:
    res = run_episodes("combined", ReactiveController(), [])
    assert res.payoff.shape == (0,) and res.success_rate == 0.0
