"""Seeded episode scenarios: obstacles, robot start, object path, sensor noise (design.md §4).

Everything random about an episode is drawn here from that episode's own seed, so an
episode gives the same result in any batch. The batched simulator and the plain
reference both start from a :class:`Scenarios` value; neither draws randomness itself.

Worlds depend only on their seed and the configuration, so :func:`scenarios_for` keeps
the recently drawn ones (:class:`WorldCache`): a learner that runs many rule sets on the
same problems draws each world once. The cache keeps an episode's map, start and object
path, and its noise stream's state, from which the noise is drawn again (the same
numbers, a tenth of the memory). :func:`worlds_for` gives the same episodes without
the noise arrays, as the states of their random streams (the noise stream where its
normals start and where its uniforms start, and the controller's stream): a compiled
episode loop draws the noise of the steps an episode lives, and only those.
"""

from __future__ import annotations

import math
import os
import threading
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from robotsim.config import SimConfig
from robotsim.observation import observation_layout
from robotsim.streams import STATE_WORDS, control_seed, pack_state
from robotsim.target import object_paths

__all__ = [
    "WORLD_CACHE",
    "Scenarios",
    "SeedLike",
    "WorldCache",
    "Worlds",
    "controller_rng",
    "generate_scenarios",
    "scenarios_for",
    "seed_sequences",
    "take",
    "worlds_for",
]

SeedLike = int | np.random.SeedSequence

_DEG = math.pi / 180.0


@dataclass(frozen=True, slots=True)
class Scenarios:
    """The random content of B episodes (arrays have the episode axis first).

    Attributes:
        occupancy: ``(B, rows, cols)`` bool, True where a grid cell is an obstacle.
        robot_start: ``(B, 2)`` start position.
        robot_heading: ``(B,)`` start heading, degrees.
        object_path: ``(B, max_step + 1, 2)`` object position at each step.
        object_heading: ``(B, max_step + 1)`` object heading, degrees.
        normals: ``(B, max_step + 1, n_normals)`` standard normal draws.
        uniforms: ``(B, max_step + 1, n_uniforms)`` U(0,1) draws; which sensor reads
            which draw is :class:`robotsim.observation.ObservationLayout`'s.
    """

    occupancy: np.ndarray
    robot_start: np.ndarray
    robot_heading: np.ndarray
    object_path: np.ndarray
    object_heading: np.ndarray
    normals: np.ndarray
    uniforms: np.ndarray

    @property
    def n_episodes(self) -> int:
        """Number of episodes B."""
        return int(self.occupancy.shape[0])

    def select(self, index: int) -> Scenarios:
        """The one-episode scenario at ``index`` (B = 1)."""
        sl = slice(index, index + 1)
        return Scenarios(
            self.occupancy[sl],
            self.robot_start[sl],
            self.robot_heading[sl],
            self.object_path[sl],
            self.object_heading[sl],
            self.normals[sl],
            self.uniforms[sl],
        )


#: the streams of :attr:`Worlds.streams`: the noise stream where its normals start, where
#: its uniforms start (after every normal of the episode), and the controller's stream
NOISE_NORMALS, NOISE_UNIFORMS, CONTROL = 0, 1, 2


@dataclass(frozen=True, slots=True)
class Worlds:
    """B episodes as :class:`Scenarios` holds them, but for the noise arrays: the states
    of their random streams instead.

    Attributes:
        occupancy, robot_start, robot_heading, object_path: as in :class:`Scenarios`.
        streams: ``(B, 3, STATE_WORDS)`` uint64 PCG64 states
            (:func:`robotsim.streams.pack_state`): the noise stream where its normals
            start (``normals[b, t, k]`` is its draw number ``t * n + k``), where its
            uniforms start (likewise), and the controller's stream (``EpisodeStreams``).
    """

    occupancy: np.ndarray
    robot_start: np.ndarray
    robot_heading: np.ndarray
    object_path: np.ndarray
    streams: np.ndarray

    @property
    def n_episodes(self) -> int:
        """Number of episodes B."""
        return int(self.occupancy.shape[0])


def take(sc: Scenarios, rows: np.ndarray) -> Scenarios:
    """The scenarios of episodes ``rows`` (indices into ``sc``, repeats allowed)."""
    return Scenarios(
        sc.occupancy[rows],
        sc.robot_start[rows],
        sc.robot_heading[rows],
        sc.object_path[rows],
        sc.object_heading[rows],
        sc.normals[rows],
        sc.uniforms[rows],
    )


#: a small number for each configuration seen: cache keys hold it instead of the
#: configuration, whose hash (of every field) would be computed at each lookup
_CONFIG_TOKENS: dict[SimConfig, int] = {}
_TOKENS_LOCK = threading.Lock()


def _config_token(config: SimConfig) -> int:
    with _TOKENS_LOCK:
        return _CONFIG_TOKENS.setdefault(config, len(_CONFIG_TOKENS))


@dataclass(frozen=True, slots=True)
class _World:
    """One cached episode: its static arrays (each with a leading axis of one, so that a
    batch is one ``np.concatenate``), its noise stream before the draws, and the states
    of :attr:`Worlds.streams`."""

    occupancy: np.ndarray
    robot_start: np.ndarray
    robot_heading: float
    object_path: np.ndarray
    object_heading: np.ndarray
    noise_state: dict[str, Any]
    streams: np.ndarray


class WorldCache:
    """The worlds of recently seen seeds, per configuration, least recently used out.
    Safe to share between threads (one lock around the table and its counts).

    Args:
        capacity: episodes kept (about 3 KB each); 0 keeps none.
    """

    def __init__(self, capacity: int) -> None:
        if capacity < 0:
            raise ValueError("capacity must be >= 0")
        self.capacity = capacity
        self._worlds: OrderedDict[tuple[object, ...], _World] = OrderedDict()
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def __len__(self) -> int:
        return len(self._worlds)

    def clear(self) -> None:
        with self._lock:
            self._worlds.clear()

    def get(self, key: tuple[object, ...]) -> _World | None:
        with self._lock:
            w = self._worlds.get(key)
            if w is not None:
                self._worlds.move_to_end(key)
            return w

    def put(self, key: tuple[object, ...], world: _World) -> None:
        if self.capacity == 0:
            return
        with self._lock:
            self._worlds[key] = world
            self._worlds.move_to_end(key)
            while len(self._worlds) > self.capacity:
                self._worlds.popitem(last=False)

    def count(self, hits: int, misses: int) -> None:
        """Add a lookup's hits and misses to the counts."""
        with self._lock:
            self.hits += hits
            self.misses += misses


def _cache_capacity() -> int:
    raw = os.environ.get("ROBOTSIM_WORLD_CACHE", "")
    try:
        return max(0, int(raw)) if raw else 16384
    except ValueError:
        return 16384


#: The process's world cache (``ROBOTSIM_WORLD_CACHE`` episodes, default 16384 ≈ 50 MB).
WORLD_CACHE = WorldCache(_cache_capacity())


def scenarios_for(
    seeds: Sequence[SeedLike], config: SimConfig, cache: WorldCache | None = None
) -> Scenarios:
    """:func:`generate_scenarios`, each distinct seed drawn once and recently drawn seeds
    taken from ``cache`` (default :data:`WORLD_CACHE`): the same arrays, bit for bit."""
    return _assemble(_cached_worlds(seeds, config, cache), config)


def worlds_for(
    seeds: Sequence[SeedLike], config: SimConfig, cache: WorldCache | None = None
) -> Worlds:
    """The :class:`Worlds` of :func:`scenarios_for`'s episodes (same cache): the same maps,
    starts and paths, and the states the noise and controller streams start from."""
    ws = _cached_worlds(seeds, config, cache)
    b = len(ws)
    rows, cols = config.grid_shape
    t1 = config.max_step + 1
    if not b:
        return Worlds(
            np.zeros((0, rows, cols), bool),
            np.zeros((0, 2)),
            np.zeros(0),
            np.zeros((0, t1, 2)),
            np.zeros((0, 3, STATE_WORDS), np.uint64),
        )
    return Worlds(
        occupancy=np.concatenate([w.occupancy for w in ws]),
        robot_start=np.concatenate([w.robot_start for w in ws]),
        robot_heading=np.array([w.robot_heading for w in ws], dtype=np.float64),
        object_path=np.concatenate([w.object_path for w in ws]),
        streams=np.concatenate([w.streams for w in ws]),
    )


def _cached_worlds(
    seeds: Sequence[SeedLike], config: SimConfig, cache: WorldCache | None
) -> list[_World]:
    """The episodes' worlds in order: from ``cache`` or drawn (once per distinct seed)."""
    cache = WORLD_CACHE if cache is None else cache
    token = _config_token(config)
    # what an episode depends on: the configuration, its seed's entropy, spawn key, pool size
    keys: list[tuple[object, ...]] = [
        (token, ss.entropy, tuple(ss.spawn_key), ss.pool_size) for ss in seed_sequences(seeds)
    ]
    worlds: dict[tuple[object, ...], _World] = {}
    missing: dict[tuple[object, ...], SeedLike] = {}
    for k, s in zip(keys, seeds, strict=True):
        if k in worlds or k in missing:
            continue
        w = cache.get(k)
        if w is None:
            missing[k] = s
        else:
            worlds[k] = w
    cache.count(len(worlds), len(missing))
    if missing:
        sc, states, streams = _generate(list(missing.values()), config)
        for i, k in enumerate(missing):
            one = slice(i, i + 1)
            w = _World(
                sc.occupancy[one],
                sc.robot_start[one],
                float(sc.robot_heading[i]),
                sc.object_path[one],
                sc.object_heading[one],
                states[i],
                streams[one],
            )
            worlds[k] = w
            cache.put(k, w)
    return [worlds[k] for k in keys]


def _assemble(ws: Sequence[_World], config: SimConfig) -> Scenarios:
    b = len(ws)
    t1 = config.max_step + 1
    layout = observation_layout(config)
    normals = np.empty((b, t1, layout.n_normals))
    uniforms = np.empty((b, t1, layout.n_uniforms))
    bg = np.random.PCG64()
    gen = np.random.Generator(bg)
    for i, w in enumerate(ws):
        bg.state = w.noise_state  # type: ignore[assignment]
        gen.standard_normal(out=normals[i])
        gen.random(out=uniforms[i])
    rows, cols = config.grid_shape
    return Scenarios(
        occupancy=np.concatenate([w.occupancy for w in ws])
        if b
        else np.zeros((0, rows, cols), bool),
        robot_start=np.concatenate([w.robot_start for w in ws]) if b else np.zeros((0, 2)),
        robot_heading=np.array([w.robot_heading for w in ws], dtype=np.float64),
        object_path=np.concatenate([w.object_path for w in ws]) if b else np.zeros((0, t1, 2)),
        object_heading=(np.concatenate([w.object_heading for w in ws]) if b else np.zeros((0, t1))),
        normals=normals,
        uniforms=uniforms,
    )


def seed_sequences(seeds: Sequence[SeedLike]) -> list[np.random.SeedSequence]:
    """One SeedSequence per episode (ints become ``SeedSequence(int)``)."""
    out: list[np.random.SeedSequence] = []
    for s in seeds:
        if isinstance(s, np.random.SeedSequence):
            out.append(s)
        elif isinstance(s, int | np.integer) and not isinstance(s, bool) and s >= 0:
            out.append(np.random.SeedSequence(int(s)))
        else:
            raise TypeError(f"episode seed must be a non-negative int or SeedSequence, got {s!r}")
    return out


def generate_scenarios(seeds: Sequence[SeedLike], config: SimConfig) -> Scenarios:
    """Draw B episodes' worlds, starts, object paths and noise, each from its own seed.

    Each episode's SeedSequence spawns four independent streams (world, start, object,
    noise), so e.g. changing the noise settings does not change the map.
    """
    return _generate(seeds, config)[0]


def _generate(
    seeds: Sequence[SeedLike], config: SimConfig
) -> tuple[Scenarios, list[dict[str, Any]], np.ndarray]:
    """:func:`generate_scenarios`, each episode's noise stream state before its draws, and
    the ``(B, 3, STATE_WORDS)`` states of :attr:`Worlds.streams`."""
    seqs = seed_sequences(seeds)
    b = len(seqs)
    rows, cols = config.grid_shape
    t1 = config.max_step + 1
    layout = observation_layout(config)
    grid_u = np.empty((b, rows, cols))
    start_u = np.empty((b, 5))
    turn_n = np.empty((b, config.max_step))
    side_u = np.empty((b, config.max_step))
    normals = np.empty((b, t1, layout.n_normals))
    uniforms = np.empty((b, t1, layout.n_uniforms))
    noise_states: list[dict[str, Any]] = []
    streams = np.empty((b, 3, STATE_WORDS), dtype=np.uint64)
    for i, ss in enumerate(seqs):
        world, start, obj, noise = (np.random.default_rng(s) for s in _children(ss, 4))
        noise_states.append(dict(noise.bit_generator.state))
        streams[i, NOISE_NORMALS] = pack_state(noise.bit_generator)
        # Drawn straight into the rows (the same stream as drawing and copying).
        world.random(out=grid_u[i])
        start.random(out=start_u[i])
        obj.standard_normal(out=turn_n[i])
        obj.random(out=side_u[i])
        noise.standard_normal(out=normals[i])
        streams[i, NOISE_UNIFORMS] = pack_state(noise.bit_generator)
        noise.random(out=uniforms[i])
        streams[i, CONTROL] = pack_state(np.random.PCG64(control_seed(ss)))

    lo, hi = config.start_x_range
    rx = (lo + (hi - lo) * start_u[:, 0]) * config.maxx
    ry = np.full(b, config.start_y)
    rh = config.initial_angle + config.start_heading_jitter * (2.0 * start_u[:, 1] - 1.0)
    dmin, dmax = config.object_start_distance
    od = dmin + (dmax - dmin) * start_u[:, 2]
    # Start the object inside the middle half of the central object-sensor view (design.md D11).
    spread = 0.25 * config.object_sensor_width
    orel = spread * (2.0 * start_u[:, 3] - 1.0)
    oang = (rh + orel) * _DEG
    ox = rx + od * np.cos(oang)
    oy = ry + od * np.sin(oang)
    oh = rh + config.object_start_heading_jitter * (2.0 * start_u[:, 4] - 1.0)

    occupancy = grid_u < config.obstacle_density
    cs = config.cell_size
    cy, cx = np.meshgrid((np.arange(rows) + 0.5) * cs, (np.arange(cols) + 0.5) * cs, indexing="ij")
    half_diag = cs * math.sqrt(0.5)
    clear = _near_point(cx, cy, rx, ry, config.start_clear_radius + half_diag)
    clear |= _near_point(cx, cy, ox, oy, config.object_clear_radius + half_diag)
    clear |= _near_segment(cx, cy, rx, ry, ox, oy, config.corridor_half_width + half_diag)
    occupancy &= ~clear

    path, heading = object_paths(occupancy, np.stack([ox, oy], axis=1), oh, turn_n, side_u, config)
    sc = Scenarios(
        occupancy=occupancy,
        robot_start=np.stack([rx, ry], axis=1),
        robot_heading=rh,
        object_path=path,
        object_heading=heading,
        normals=normals,
        uniforms=uniforms,
    )
    return sc, noise_states, streams


def _children(ss: np.random.SeedSequence, n: int) -> list[np.random.SeedSequence]:
    """The first ``n`` children of ``ss`` without mutating it (unlike ``ss.spawn``)."""
    return [
        np.random.SeedSequence(ss.entropy, spawn_key=(*ss.spawn_key, k), pool_size=ss.pool_size)
        for k in range(n)
    ]


def controller_rng(seeds: Sequence[SeedLike]) -> np.random.Generator:
    """The controller's random stream for a batch, derived from all its episode seeds."""
    seqs = seed_sequences(seeds)
    if not seqs:
        return np.random.default_rng(0)
    return np.random.default_rng(np.concatenate([ss.generate_state(2) for ss in seqs]))


def _near_point(
    cx: np.ndarray, cy: np.ndarray, px: np.ndarray, py: np.ndarray, radius: float
) -> np.ndarray:
    dx = cx[None] - px[:, None, None]
    dy = cy[None] - py[:, None, None]
    return np.asarray(dx * dx + dy * dy <= radius * radius)


def _near_segment(
    cx: np.ndarray,
    cy: np.ndarray,
    ax: np.ndarray,
    ay: np.ndarray,
    bx: np.ndarray,
    by: np.ndarray,
    radius: float,
) -> np.ndarray:
    vx = (bx - ax)[:, None, None]
    vy = (by - ay)[:, None, None]
    wx = cx[None] - ax[:, None, None]
    wy = cy[None] - ay[:, None, None]
    vv = np.maximum(vx * vx + vy * vy, 1e-12)
    u = np.clip((wx * vx + wy * vy) / vv, 0.0, 1.0)
    dx = wx - u * vx
    dy = wy - u * vy
    return np.asarray(dx * dx + dy * dy <= radius * radius)
