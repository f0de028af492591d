"""A Gymnasium environment over the batched simulator with B = 1 (needs the ``gym`` extra).

Observations are the int64 sensor vector in ``obs_names(config)`` order, bounded by
:class:`robotsim.observation.ObservationLayout`'s ``low`` and ``high``. Actions are
``MultiDiscrete([3, 3], start=[-1, -1])``: ``(k_speed, k_angle)`` in {-1, 0, 1}² meaning
``k_speed * CHANGE_IN_SPEED`` and ``k_angle * MAX_ANGLE_CHANGE`` (use
:meth:`RobotSimEnv.encode_action` for raw schema values). The reward is 0 until the
episode ends, then the docs/design.md §4 payoff.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from robotsim.batch import BatchSim
from robotsim.config import SimConfig
from robotsim.observation import observation_layout
from robotsim.tasks import Failure, Task, get_task
from robotsim.world import generate_scenarios

__all__ = ["RobotSimEnv"]


class RobotSimEnv(gym.Env[np.ndarray, np.ndarray]):
    """One robot episode at a time on ``avoid``, ``track`` or ``combined``.

    ``reset(seed=s)`` seeds the env's generator, which draws the episode seed;
    ``reset(options={"episode_seed": k})`` replays exactly the episode that
    ``run_episodes(task, controller, [k], config)`` runs.
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 - Gymnasium's convention

    def __init__(self, task: str | Task = "combined", config: SimConfig | None = None) -> None:
        self.task = get_task(task)
        self.config = config or SimConfig()
        c = self.config
        layout = observation_layout(c)
        low = np.array(layout.low, dtype=np.int64)
        high = np.array(layout.high, dtype=np.int64)
        self.observation_space = spaces.Box(low, high, dtype=np.int64)
        self._limits = np.array([c.change_in_speed, c.max_angle_change], dtype=np.int64)
        self.action_space = spaces.MultiDiscrete([3, 3], start=[-1, -1])
        self._sim: BatchSim | None = None

    def encode_action(self, raw: np.ndarray | list[int] | tuple[int, int]) -> np.ndarray:
        """The env action for raw ``(change_in_speed, change_in_angle)`` values (their signs
        after clipping to the limits, as ``run_episodes`` would apply them)."""
        from robotsim.robot import clip_actions

        a = clip_actions(np.asarray(raw, dtype=np.int64).reshape(1, 2), self.config)[0]
        return (a // self._limits).astype(np.int64)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start a new episode; returns the first observation and an empty info dict."""
        super().reset(seed=seed)
        if options and "episode_seed" in options:
            episode_seed = int(options["episode_seed"])
        else:
            episode_seed = int(self.np_random.integers(0, 2**63 - 1))
        self._sim = BatchSim(
            self.task, generate_scenarios([episode_seed], self.config), self.config
        )
        return self._sim.observe()[0].copy(), {"episode_seed": episode_seed}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply one action; reward is the payoff on the final step, else 0."""
        sim = self._sim
        if sim is None:
            raise RuntimeError("call reset() before step()")
        if sim.done:
            raise RuntimeError("the episode has ended; call reset()")
        k = np.asarray(action, dtype=np.int64).reshape(1, 2)
        if not ((k >= -1) & (k <= 1)).all():
            raise ValueError(f"action must be in {{-1, 0, 1}}^2, got {action!r}")
        sim.step(k * self._limits)
        obs = sim.observe(np.array([0]))[0].copy()
        terminated = sim.done
        info: dict[str, Any] = {}
        reward = 0.0
        if terminated:
            res = sim.results()
            reward = float(res.payoff[0])
            info = {
                "payoff": reward,
                "success": bool(res.success[0]),
                "failure": Failure(int(res.failure[0])).name.lower(),
                "steps_survived": int(res.steps_survived[0]),
            }
        return obs, reward, terminated, False, info
