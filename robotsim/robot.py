"""Robot kinematics: actions clipped onto the grid, one step of speed/heading (design.md §2)."""

from __future__ import annotations

import numpy as np

from robotsim.config import SimConfig

__all__ = ["apply_action", "clip_actions"]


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
