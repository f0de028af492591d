"""Controller protocols, adapters and baselines."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from robotsim import (
    OBS_NAMES,
    BatchController,
    BatchFromSingle,
    CircleController,
    Controller,
    EpisodeStreams,
    GroupedController,
    RandomController,
    ReactiveController,
    SimConfig,
    SingleFromBatch,
    StopController,
    run_episode,
    run_episodes,
)


def test_baselines_satisfy_the_protocol() -> None:
    for c in (RandomController(), ReactiveController(), StopController(), CircleController()):
        assert isinstance(c, BatchController)
    assert isinstance(SingleFromBatch(ReactiveController()), Controller)


def test_adapters_round_trip_the_reactive_controller() -> None:
    cfg = SimConfig()
    batch = run_episodes("combined", ReactiveController(cfg), range(20), cfg)
    single = SingleFromBatch(ReactiveController(cfg), cfg)
    via = run_episodes("combined", BatchFromSingle(single, cfg), range(20), cfg)
    np.testing.assert_array_equal(batch.payoff, via.payoff)
    np.testing.assert_array_equal(batch.failure, via.failure)


def test_plain_callable_runs_in_batch_and_reference() -> None:
    seen: list[Mapping[str, int]] = []

    def go_slow(obs: Mapping[str, int]) -> Mapping[str, int]:
        seen.append(dict(obs))
        return {"change_in_speed": 5 if obs["speed"] < 10 else 0, "change_in_angle": 0}

    cfg = SimConfig()
    b = run_episodes("avoid", BatchFromSingle(go_slow, cfg), [3], cfg)
    r = run_episode("avoid", go_slow, 3, cfg)
    assert b.steps_survived[0] == r.steps_survived and b.failure[0] == r.failure
    assert set(seen[0]) == set(OBS_NAMES)


def test_reactive_is_row_independent() -> None:
    """Vectorised act gives each row what it would get alone."""
    rng = np.random.default_rng(1)
    cfg = SimConfig()
    obs = np.column_stack(
        [
            rng.integers(0, 9, 50) * 5,
            rng.choice(np.r_[np.arange(0, 201, 10), 220], (50, 10)),
            rng.choice([-10, 0, 10], 50),
            rng.integers(0, 100, 50),
            rng.integers(0, 100, 50),
        ]
    ).astype(np.int64)
    c = ReactiveController(cfg)
    whole = c.act(obs, np.ones(50, dtype=bool))
    for i in range(50):
        np.testing.assert_array_equal(whole[i], c.act(obs[i : i + 1], np.ones(1, dtype=bool))[0])
    assert set(np.unique(whole[:, 0])) <= {-5, 0, 5}
    assert set(np.unique(whole[:, 1])) <= {-10, 0, 10}


def test_reactive_steers_toward_the_object_and_away_from_walls() -> None:
    cfg = SimConfig()
    c = ReactiveController(cfg)
    clear = [220] * 7
    left_obj = np.array([[10, *clear, 50, 220, 220, 0, 5, 5]])
    right_obj = np.array([[10, *clear, 220, 220, 50, 0, 5, 5]])
    wall_left = np.array([[20, 10, 40, 220, 220, 220, 220, 220, 220, 220, 220, 0, 5, 5]])
    on = np.ones(1, dtype=bool)
    assert c.act(left_obj, on)[0, 1] == 10
    assert c.act(right_obj, on)[0, 1] == -10
    assert c.act(wall_left, on)[0, 1] == -10
    blocked = np.array([[20, 220, 220, 20, 20, 20, 220, 220, 220, 220, 220, 0, 5, 5]])
    assert c.act(blocked, on)[0, 0] == -5


def test_random_controller_uses_its_stream() -> None:
    c = RandomController()
    c.reset(EpisodeStreams.from_seeds(range(4)))
    a = c.act(np.zeros((4, 14), dtype=np.int64), np.ones(4, dtype=bool))
    c.reset(EpisodeStreams.from_seeds(range(4)))
    np.testing.assert_array_equal(a, c.act(np.zeros((4, 14), dtype=np.int64), np.ones(4, bool)))


def test_random_controller_episodes_do_not_depend_on_the_batch() -> None:
    """Episode i draws from its own stream, only while it is active."""
    seeds = list(range(100, 106))
    full = run_episodes("avoid", RandomController(), seeds)
    for lo, hi in ((0, 1), (1, 4), (4, 6)):
        part = run_episodes("avoid", RandomController(), seeds[lo:hi])
        np.testing.assert_array_equal(part.payoff, full.payoff[lo:hi])
        np.testing.assert_array_equal(part.steps_survived, full.steps_survived[lo:hi])
    one = run_episode("avoid", RandomController(), seeds[3])
    assert one.steps_survived == full.steps_survived[3]


def test_grouped_controller_gives_each_part_its_rows() -> None:
    """Two controllers (and two tasks) in one batch = each run alone."""
    seeds = list(range(200, 210))
    tasks = ["avoid"] * 4 + ["track"] * 6
    ctl = GroupedController([RandomController(), ReactiveController()], [4, 6])
    both = run_episodes(tasks, ctl, seeds)
    a = run_episodes("avoid", RandomController(), seeds[:4])
    b = run_episodes("track", ReactiveController(), seeds[4:])
    np.testing.assert_array_equal(both.payoff, np.concatenate([a.payoff, b.payoff]))
    np.testing.assert_array_equal(both.failure, np.concatenate([a.failure, b.failure]))
    np.testing.assert_array_equal(both.bumps, np.concatenate([a.bumps, b.bumps]))


def test_a_seed_given_twice_is_the_same_episode_built_once() -> None:
    ss = [np.random.SeedSequence(5, spawn_key=(k,)) for k in range(3)]
    seeds = [ss[0], ss[1], ss[0], 7, ss[2], 7]
    both = run_episodes("combined", RandomController(), seeds, record=True)
    alone = [run_episodes("combined", RandomController(), [s], record=True) for s in seeds]
    for i, one in enumerate(alone):
        assert both.payoff[i] == one.payoff[0]
        assert both.trajectories is not None and one.trajectories is not None
        np.testing.assert_array_equal(both.trajectories.robot[i], one.trajectories.robot[0])
