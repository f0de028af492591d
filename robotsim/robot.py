"""Robot kinematics: actions clipped onto the grid, one step of speed/heading (design.md §2);
the B robots' state arrays and the action limits as the kernels take them."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from robotsim.config import SimConfig

__all__ = [
    "ActionLimits",
    "RobotArrays",
    "action_limits",
    "apply_action",
    "clip_actions",
    "start_arrays",
]


class RobotArrays(NamedTuple):
    """The B robots' state, one ``(B,)`` array each (one argument of the kernels,
    ``robotsim._jit``; :class:`robotsim.observation.RobotState`).

    Attributes:
        x, y, heading: position and heading (degrees), float64.
        speed, last_turn, moved: speed, the last ``change_in_angle`` applied, and the
            steps that moved the robot, int64.
        distance, max_disp: path length and farthest distance from the start, float64.
        bumps: collisions that only stopped the robot, int64.
    """

    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    last_turn: np.ndarray
    moved: np.ndarray
    distance: np.ndarray
    max_disp: np.ndarray
    bumps: np.ndarray


def start_arrays(start: np.ndarray, heading: np.ndarray, config: SimConfig) -> RobotArrays:
    """The B robots at their start ``(B, 2)``, heading ``(B,)`` degrees (wrapped to [0, 360)),
    at the initial speed, before any step."""
    b = start.shape[0]
    zeros = np.zeros(b, dtype=np.int64)
    return RobotArrays(
        x=start[:, 0].astype(float).copy(),
        y=start[:, 1].astype(float).copy(),
        heading=np.mod(heading.astype(float), 360.0),
        speed=np.full(b, config.initial_speed, dtype=np.int64),
        last_turn=zeros,
        moved=zeros.copy(),
        distance=np.zeros(b),
        max_disp=np.zeros(b),
        bumps=zeros.copy(),
    )


class ActionLimits(NamedTuple):
    """The kinematic limits as the step kernel takes them (``robotsim._jit.step_row``)."""

    change_in_speed: float
    max_angle_change: float
    max_speed: int


def action_limits(config: SimConfig) -> ActionLimits:
    """``config``'s :class:`ActionLimits`."""
    return ActionLimits(
        float(config.change_in_speed), float(config.max_angle_change), int(config.max_speed)
    )


def clip_actions(actions: np.ndarray, config: SimConfig) -> np.ndarray:
    """Clip ``(B, 2)`` actions to the kinematic limits and snap them onto the action grid.

    ``change_in_speed`` is clipped to ±CHANGE_IN_SPEED and ``change_in_angle`` to
    ±MAX_ANGLE_CHANGE, then each is rounded (half away from zero) to a multiple of its
    limit, so the results are in {-5, 0, 5} × {-10, 0, 10} for the defaults.
    """
    a = np.asarray(actions)
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"actions must have shape (B, 2), got {a.shape}")
    lim = np.array([config.change_in_speed, config.max_angle_change], dtype=np.float64)
    q = np.clip(a.astype(np.float64), -lim, lim) / lim
    snapped = np.sign(q) * np.floor(np.abs(q) + 0.5)
    return (snapped * lim).astype(np.int64)


def apply_action(
    speed: np.ndarray,
    heading: np.ndarray,
    actions: np.ndarray,
    config: SimConfig,
    *,
    clipped: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """New ``(speed, heading, turn)`` after clipped ``actions`` (docs/design.md §2).

    Speed stays in 0..MAX_SPEED; heading is wrapped to [0, 360); ``turn`` is the
    change_in_angle actually applied (the ``last_turn`` sensor). ``clipped=True``
    says ``actions`` already went through :func:`clip_actions` (which is idempotent).
    """
    a = np.asarray(actions) if clipped else clip_actions(actions, config)
    new_speed = np.clip(speed + a[:, 0], 0, config.max_speed).astype(np.int64)
    new_heading = np.mod(heading + a[:, 1], 360.0)
    return new_speed, new_heading, a[:, 1].copy()
