"""The Gymnasium environment (optional ``gym`` extra)."""

from __future__ import annotations

import numpy as np
import pytest

from robotsim import ReactiveController, SimConfig, SingleFromBatch, obs_names, run_episodes

gymnasium = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

from robotsim.gym_env import RobotSimEnv  # noqa: E402


@pytest.mark.parametrize("task", ["avoid", "track", "combined"])
def test_check_env(task: str) -> None:
    check_env(RobotSimEnv(task), skip_render_check=True)


def test_env_replays_run_episodes() -> None:
    cfg = SimConfig()
    env = RobotSimEnv("combined", cfg)
    ctrl = SingleFromBatch(ReactiveController(cfg), cfg)
    ctrl.reset(np.random.default_rng(0))
    obs, info = env.reset(seed=1, options={"episode_seed": 12})
    assert info["episode_seed"] == 12 and env.observation_space.contains(obs)
    names = obs_names(cfg)
    total, done, steps = 0.0, False, 0
    while not done:
        a = ctrl(dict(zip(names, (int(v) for v in obs), strict=True)))
        obs, reward, done, truncated, info = env.step(env.encode_action(list(a.values())))
        assert env.action_space.contains(env.encode_action(list(a.values())))
        assert not truncated
        total += reward
        steps += 1
    res = run_episodes("combined", ReactiveController(cfg), [12], cfg)
    assert total == pytest.approx(float(res.payoff[0]))
    assert info["steps_survived"] == res.steps_survived[0]
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2, dtype=np.int64))


def test_reset_seed_is_deterministic() -> None:
    env = RobotSimEnv("avoid")
    a, _ = env.reset(seed=5)
    b, _ = env.reset(seed=5)
    np.testing.assert_array_equal(a, b)
