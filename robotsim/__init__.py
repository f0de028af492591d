"""robotsim: a 2-D robot with sonar and object sensors tracking a moving object (docs/design.md §4).

Importing the package loads numpy only; matplotlib is imported when a picture is drawn,
and gymnasium when ``robotsim.RobotSimEnv`` (``robotsim.gym_env``) is first used.
"""

from __future__ import annotations

from typing import Any

from robotsim.batch import BatchSim, EpisodeResults, Trajectories, run_episodes
from robotsim.config import ACTION_NAMES, OBS_NAMES, SimConfig, SimConfigError, obs_names
from robotsim.controllers import (
    BatchController,
    BatchFromSingle,
    CircleController,
    Controller,
    GroupedController,
    RandomController,
    ReactiveController,
    SingleFromBatch,
    StopController,
)
from robotsim.observation import ObservationLayout, Sensor, observation_layout
from robotsim.reference import EpisodeResult, run_episode
from robotsim.render import render_episode, render_gif
from robotsim.streams import EpisodeStreams
from robotsim.tasks import TASKS, Failure, Task, get_task, payoff, progress
from robotsim.world import Scenarios, generate_scenarios, seed_sequences

__all__ = [
    "ACTION_NAMES",
    "OBS_NAMES",
    "TASKS",
    "BatchController",
    "BatchFromSingle",
    "BatchSim",
    "CircleController",
    "Controller",
    "EpisodeResult",
    "EpisodeResults",
    "EpisodeStreams",
    "Failure",
    "GroupedController",
    "ObservationLayout",
    "RandomController",
    "ReactiveController",
    "RobotSimEnv",
    "Scenarios",
    "Sensor",
    "SimConfig",
    "SimConfigError",
    "SingleFromBatch",
    "StopController",
    "Task",
    "Trajectories",
    "generate_scenarios",
    "get_task",
    "obs_names",
    "observation_layout",
    "payoff",
    "progress",
    "render_episode",
    "render_gif",
    "run_episode",
    "run_episodes",
    "seed_sequences",
]


def __getattr__(name: str) -> Any:
    if name == "RobotSimEnv":
        from robotsim.gym_env import RobotSimEnv

        return RobotSimEnv
    raise AttributeError(f"module 'robotsim' has no attribute {name!r}")
