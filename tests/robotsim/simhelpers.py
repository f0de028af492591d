"""Helpers for the robotsim tests: hand-built one-episode scenarios, a constant controller."""

from __future__ import annotations

import numpy as np

from robotsim import EpisodeStreams, Scenarios, SimConfig, observation_layout


def make_scenario(
    config: SimConfig,
    *,
    robot: tuple[float, float],
    heading: float,
    obstacles: tuple[tuple[int, int], ...] = (),
    obj: tuple[float, float] | None = None,
) -> Scenarios:
    """One episode with obstacle cells at (col, row), the robot at ``robot`` and a still object."""
    rows, cols = config.grid_shape
    occ = np.zeros((1, rows, cols), dtype=bool)
    for col, row in obstacles:
        occ[0, row, col] = True
    t1 = config.max_step + 1
    ox, oy = obj if obj is not None else (robot[0] + 50.0, robot[1])
    path = np.empty((1, t1, 2))
    path[..., 0], path[..., 1] = ox, oy
    layout = observation_layout(config)
    return Scenarios(
        occupancy=occ,
        robot_start=np.array([robot], dtype=float),
        robot_heading=np.array([heading], dtype=float),
        object_path=path,
        object_heading=np.zeros((1, t1)),
        normals=np.zeros((1, t1, layout.n_normals)),
        uniforms=np.full((1, t1, layout.n_uniforms), 0.5),
    )


class ConstantController:
    """Always the same action (a BatchController)."""

    def __init__(self, change_in_speed: int = 0, change_in_angle: int = 0) -> None:
        self.action = (change_in_speed, change_in_angle)

    def reset(self, streams: EpisodeStreams) -> None:
        """Stateless."""

    def act(self, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        """The constant action for every row."""
        return np.tile(np.array(self.action, dtype=np.int64), (obs.shape[0], 1))


EXACT = SimConfig().noiseless()
