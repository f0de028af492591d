"""Controller protocols, adapters, and the baseline controllers (docs/design.md §7).

A :class:`BatchController` drives B episodes at once from ``(B, n_obs)`` int64
observations; a single-episode :class:`Controller` maps one observation (sensor name →
value) to one action (action name → value). Adapters turn one into the other.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from robotsim.config import ACTION_NAMES, SimConfig, obs_names
from robotsim.observation import ObservationLayout, observation_layout
from robotsim.streams import EpisodeStreams

__all__ = [
    "BatchController",
    "BatchFromSingle",
    "CircleController",
    "Controller",
    "GroupedController",
    "RandomController",
    "ReactiveController",
    "SingleFromBatch",
    "StopController",
]


@runtime_checkable
class BatchController(Protocol):
    """Drives B episodes in lockstep."""

    def reset(self, streams: EpisodeStreams) -> None:
        """Start ``len(streams)`` fresh episodes; ``streams[i]`` is episode i's own random
        stream (draw from it only while episode i is active, so that no result depends
        on the batch)."""

    def act(self, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        """``(B, 2)`` actions for ``(B, n_obs)`` observations; rows with ``~active`` are ignored."""
        ...


@runtime_checkable
class Controller(Protocol):
    """A single-episode controller: observation mapping → action mapping."""

    def __call__(self, obs: Mapping[str, int]) -> Mapping[str, int]:
        """The action for one observation."""
        ...


@dataclass(slots=True)
class BatchFromSingle:
    """A :class:`BatchController` that calls a single-episode controller row by row."""

    controller: Controller
    config: SimConfig = field(default_factory=SimConfig)

    def reset(self, streams: EpisodeStreams) -> None:
        """Nothing to reset: a plain callable keeps no per-episode state here."""

    def act(self, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        """Call the controller on every active row."""
        names = obs_names(self.config)
        out = np.zeros((obs.shape[0], 2), dtype=np.int64)
        for i in np.flatnonzero(active):
            a = self.controller(dict(zip(names, (int(v) for v in obs[i]), strict=True)))
            out[i] = [int(a.get(n, 0)) for n in ACTION_NAMES]
        return out


@dataclass(slots=True)
class SingleFromBatch:
    """A single-episode :class:`Controller` wrapping a :class:`BatchController` with B = 1.

    Call :meth:`reset` at the start of every episode.
    """

    controller: BatchController
    config: SimConfig = field(default_factory=SimConfig)

    def reset(self, rng: np.random.Generator | EpisodeStreams) -> None:
        """Start one fresh episode of the wrapped controller (``rng`` is its stream)."""
        streams = rng if isinstance(rng, EpisodeStreams) else EpisodeStreams.of([rng])
        self.controller.reset(streams)

    def __call__(self, obs: Mapping[str, int]) -> Mapping[str, int]:
        """The wrapped controller's action for one observation."""
        row = np.array([[obs[n] for n in obs_names(self.config)]], dtype=np.int64)
        a = np.asarray(self.controller.act(row, np.ones(1, dtype=bool)))
        return {n: int(a[0, k]) for k, n in enumerate(ACTION_NAMES)}


class GroupedController:
    """Several controllers in one batch: controller k drives ``sizes[k]`` consecutive rows.

    Lets episodes of different rule sets (and tasks) be stepped together in one
    lock-step batch; each part sees only its own rows and streams.
    """

    def __init__(self, parts: Sequence[BatchController], sizes: Sequence[int]) -> None:
        if len(parts) != len(sizes) or any(n < 0 for n in sizes):
            raise ValueError("one non-negative size per part")
        self.parts = tuple(parts)
        bounds = [0]
        for n in sizes:
            bounds.append(bounds[-1] + int(n))
        self.bounds = tuple(bounds)

    def reset(self, streams: EpisodeStreams) -> None:
        """Reset every part with its rows' streams."""
        if len(streams) != self.bounds[-1]:
            raise ValueError(f"expected {self.bounds[-1]} episodes, got {len(streams)}")
        for k, part in enumerate(self.parts):
            part.reset(streams.slice(self.bounds[k], self.bounds[k + 1]))

    def act(self, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        """Each part's actions on its rows; a part whose episodes all ended is not called."""
        out = np.zeros((obs.shape[0], 2), dtype=np.int64)
        for k, part in enumerate(self.parts):
            lo, hi = self.bounds[k], self.bounds[k + 1]
            if hi > lo and active[lo:hi].any():
                out[lo:hi] = part.act(obs[lo:hi], active[lo:hi])
        return out


@dataclass(slots=True)
class RandomController:
    """Uniformly random actions on the action grid ({-5,0,5} × {-10,0,10})."""

    config: SimConfig = field(default_factory=SimConfig)
    _streams: EpisodeStreams | None = None

    def reset(self, streams: EpisodeStreams) -> None:
        """Keep the episodes' streams for their draws."""
        self._streams = streams

    def act(self, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        """One random action per active row, from that episode's own stream (0 elsewhere)."""
        if self._streams is None:
            raise RuntimeError("RandomController.act called before reset")
        steps = np.array([self.config.change_in_speed, self.config.max_angle_change])
        out = np.zeros((obs.shape[0], 2), dtype=np.int64)
        for i in np.flatnonzero(active).tolist():
            out[i] = self._streams[i].integers(-1, 2, size=2)
        return out * steps


@dataclass(slots=True)
class StopController:
    """D9 loophole: brake to a standstill and stay there."""

    config: SimConfig = field(default_factory=SimConfig)

    def reset(self, streams: EpisodeStreams) -> None:
        """Stateless."""

    def act(self, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        """Always slow down, never turn."""
        out = np.zeros((obs.shape[0], 2), dtype=np.int64)
        out[:, 0] = -self.config.change_in_speed
        return out


@dataclass(slots=True)
class CircleController:
    """D9 loophole: circle in place at a low speed, turning as hard as allowed."""

    config: SimConfig = field(default_factory=SimConfig)
    speed: int = 5

    def reset(self, streams: EpisodeStreams) -> None:
        """Stateless."""

    def act(self, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        """Hold ``speed`` and turn counter-clockwise every step."""
        out = np.empty((obs.shape[0], 2), dtype=np.int64)
        speed = obs[:, observation_layout(self.config).speed]
        out[:, 0] = np.sign(self.speed - speed) * self.config.change_in_speed
        out[:, 1] = self.config.max_angle_change
        return out


@dataclass(slots=True)
class ReactiveController:
    """Hand-written reactive baseline: steer away from near sonar returns, toward the
    seen object, slow down near obstacles; stateless and vectorised.

    Object not in view: turn away from the nearest return when the central cells
    (±15°) see something within ``avoid_distance`` or any cell within
    ``side_distance`` (a return dead ahead: keep turning the way ``last_turn`` says),
    else turn toward the more open side while the central cells see anything; speed is
    capped by the front distance. Object in view: turn toward the object sensor that
    sees it unless the cell turned into is blocked within ``track_avoid_distance``
    (then hold course, or turn away if the way ahead is blocked too); keep the object
    between ``follow_near`` and ``follow_far``, at a speed from which it can still
    brake short of the nearest central return.

    Attributes:
        avoid_distance: a return in the central cells nearer than this makes the robot
            turn away from the nearest return.
        side_distance: a return in any cell nearer than this does too.
        track_avoid_distance: while the object is in view, only a central-cell return
            nearer than this (or a side return nearer than ``side_distance``) does.
        track_stop_distance: while the object is in view, a central return nearer than
            this stops the robot.
        track_margin: while tracking, speed is capped so that braking stops the robot
            this far short of the nearest return in the central cells.
        stop_distance, slow_distance, caution_distance: front distances below which
            the speed is capped at 0, 5 and 10.
        cruise_speed: speed with a clear front and no object in view.
        follow_near, follow_far: object distances below which the robot slows down
            and above which it speeds up.
        chase_speed: speed cap while catching up with a distant object.
        match_speed: speed while the object is between ``follow_near`` and ``follow_far``.
    """

    config: SimConfig = field(default_factory=SimConfig)
    avoid_distance: int = 60
    side_distance: int = 20
    track_avoid_distance: int = 30
    track_stop_distance: int = 20
    track_margin: int = 5
    stop_distance: int = 30
    slow_distance: int = 60
    caution_distance: int = 100
    cruise_speed: int = 15
    follow_near: int = 40
    follow_far: int = 70
    chase_speed: int = 20
    match_speed: int = 10
    #: the columns it reads (``config``'s layout, looked up once: a lookup hashes the config)
    layout: ObservationLayout = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.layout = observation_layout(self.config)

    def reset(self, streams: EpisodeStreams) -> None:
        """Stateless."""

    def act(self, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        """Vectorised reactive rule: avoidance first, then tracking, then cruising."""
        c = self.config
        lay = self.layout
        speed = obs[:, lay.speed]
        far = c.no_obstacle + 100
        sonar = np.where(obs[:, lay.sonar] >= c.no_obstacle, far, obs[:, lay.sonar])
        objs = obs[:, lay.objects]
        offs = np.array(c.sonar_offsets)
        left = offs > 0
        right = offs < 0
        central = np.abs(offs) <= c.viewing_angle + 1e-9
        front = sonar[:, central].min(axis=1)
        nearest = sonar.argmin(axis=1)
        dmin = sonar.min(axis=1)
        left_room = sonar[:, left].sum(axis=1) if left.any() else np.zeros(len(obs))
        right_room = sonar[:, right].sum(axis=1) if right.any() else np.zeros(len(obs))
        toward_room = np.where(left_room >= right_room, 1, -1)
        # Hysteresis through the last_turn sensor: with the nearest return dead ahead,
        # keep turning the way the robot already turns.
        last = np.sign(obs[:, lay.last_turn])
        ahead_turn = np.where(last != 0, last, toward_room)
        away = np.where(offs[nearest] > 0, -1, np.where(offs[nearest] < 0, 1, ahead_turn))

        seen = (objs < c.no_obstacle).any(axis=1)
        which = objs.argmin(axis=1)
        d_obj = objs.min(axis=1)
        ooffs = np.array(c.object_offsets)
        to_obj = np.sign(ooffs[which]).astype(np.int64)

        centre = sonar[:, np.abs(offs) <= 0.5 * c.viewing_angle + 1e-9].min(axis=1)
        # A central cell that sees nothing while both neighbours see something close is
        # more likely a missed echo than a gap: trust the neighbours then.
        centre = np.where(centre >= far, front, centre)
        # Without the object in view: keep clear of anything in the central cells.
        danger = (front < self.avoid_distance) | (dmin < self.side_distance)
        # Tracking: the object's own path is free space, so only what lies on the
        # heading the robot is about to take makes it hold its course or turn away.
        cell_of = np.abs(offs[None, :] - c.max_angle_change * np.array([[-1], [0], [1]])).argmin(
            axis=1
        )
        ahead_of_turn = sonar[np.arange(len(obs)), cell_of[to_obj + 1]]
        track_turn = np.where(
            ahead_of_turn >= self.track_avoid_distance,
            to_obj,
            np.where(centre >= self.track_avoid_distance, 0, away),
        )
        turn = np.where(
            seen,
            track_turn,
            np.where(danger, away, np.where(front < c.range_of_sensor, toward_room, 0)),
        )
        cap = np.select(
            [front < self.stop_distance, front < self.slow_distance, front < self.caution_distance],
            [0, 5, 10],
            default=c.max_speed,
        )
        # While tracking: the fastest speed from which the robot can still stop short
        # of the nearest central return, braking CHANGE_IN_SPEED a step.
        step = c.change_in_speed
        grid = np.arange(0, c.max_speed + step, step)
        brake = grid * (grid + step) / (2.0 * step) + self.track_margin
        track_cap = grid[np.maximum((brake[None, :] <= front[:, None]).sum(axis=1) - 1, 0)]
        track_cap = np.where(centre < self.track_stop_distance, 0, track_cap)
        cap = np.where(seen, track_cap, cap)
        follow = np.select(
            [d_obj < self.follow_near, d_obj <= self.follow_far],
            [speed - c.change_in_speed, self.match_speed],
            default=self.chase_speed,
        )
        want = np.minimum(cap, np.where(seen, follow, self.cruise_speed))
        out = np.empty((obs.shape[0], 2), dtype=np.int64)
        out[:, 0] = np.sign(want - speed) * c.change_in_speed
        out[:, 1] = turn * c.max_angle_change
        return out
