"""The three tasks, their failure reasons and the episode payoff (design.md §4, D9)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from robotsim.config import SimConfig

__all__ = ["TASKS", "Failure", "Task", "get_task", "payoff"]


class Failure(IntEnum):
    """Why an episode ended without success (stored as int8 codes in results)."""

    NONE = 0
    COLLISION = 1  #: hit an obstacle or left the area
    LOST = 2  #: the object left every object sensor's view or range
    TOO_CLOSE = 3  #: survived MAX_STEP steps but never got min_distance from the start (D9)


@dataclass(frozen=True, slots=True)
class Task:
    """What counts as failure in an episode.

    Attributes:
        name: ``avoid``, ``track`` or ``combined``.
        fail_on_collision: a collision ends the episode as a failure; otherwise the robot
            is stopped where it was (speed 0) and the episode goes on.
        fail_on_loss: losing the object ends the episode as a failure.
        needs_distance: success also requires reaching ``min_distance`` from the start.
    """

    name: str
    fail_on_collision: bool
    fail_on_loss: bool
    needs_distance: bool


TASKS: dict[str, Task] = {
    "avoid": Task("avoid", fail_on_collision=True, fail_on_loss=False, needs_distance=True),
    "track": Task("track", fail_on_collision=False, fail_on_loss=True, needs_distance=False),
    "combined": Task("combined", fail_on_collision=True, fail_on_loss=True, needs_distance=True),
}


def get_task(task: str | Task) -> Task:
    """The :class:`Task` named ``task`` (a Task is returned as is)."""
    if isinstance(task, Task):
        return task
    try:
        return TASKS[task]
    except KeyError:
        raise ValueError(f"unknown task {task!r}; expected one of {', '.join(TASKS)}") from None


def payoff(
    steps_survived: np.ndarray,
    success: np.ndarray,
    config: SimConfig,
    *,
    progress: np.ndarray | float = 1.0,
) -> np.ndarray:
    """Episode payoff: 1.0 on success, else ``0.5 * n / (MAX_STEP - 1) * progress`` (design.md §4).

    ``n`` is capped at MAX_STEP - 1, so a failed episode never scores above 0.5.
    ``progress`` (1 by default, which is the dissertation's formula) is the share of
    D9's minimum distance a failed episode reached; see :func:`progress`.
    """
    n = np.minimum(np.asarray(steps_survived, dtype=np.float64), config.max_step - 1)
    failed = 0.5 * n / (config.max_step - 1) * np.asarray(progress, dtype=np.float64)
    return np.where(np.asarray(success, dtype=bool), 1.0, failed)


def progress(max_displacement: np.ndarray | float, task: Task, config: SimConfig) -> np.ndarray:
    """Share of D9's minimum distance reached, in 0..1; 1 when the task or config ignores it.

    With ``config.distance_shaping`` a robot that stops or circles near the start no
    longer earns the best failing payoff (0.5) for surviving: its payoff shrinks with
    the distance it never travelled (docs/fidelity.md).
    """
    disp = np.asarray(max_displacement, dtype=np.float64)
    if not (task.needs_distance and config.distance_shaping) or config.min_distance <= 0:
        return np.ones_like(disp)
    return np.minimum(1.0, disp / config.min_distance)
