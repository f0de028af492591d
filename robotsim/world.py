"""Seeded episode scenarios: obstacle grid, robot start, object path and sensor noise (SPEC §4).

Everything random about an episode is drawn here from that episode's own seed, so an
episode gives the same result in any batch. The batched simulator and the plain
reference both start from a :class:`Scenarios` value; neither draws randomness itself.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from robotsim.config import SimConfig
from robotsim.target import object_paths

__all__ = [
    "Scenarios",
    "SeedLike",
    "controller_rng",
    "generate_scenarios",
    "scenarios_for",
    "seed_sequences",
    "take",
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
        normals: ``(B, max_step + 1, n_sonar + n_object)`` standard normal draws.
        uniforms: ``(B, max_step + 1, 3 * n_sonar + n_object)`` U(0,1) draws: sonar miss,
            sonar ghost, ghost distance, object miss.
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


def scenarios_for(seeds: Sequence[SeedLike], config: SimConfig) -> Scenarios:
    """:func:`generate_scenarios`, drawing each distinct seed once: a seed given twice
    (the same ``SeedSequence`` object, or the same int) gets the same episode, so
    e.g. a paired re-test of two rule sets on the same problems builds them once."""
    first: dict[object, int] = {}
    rows = np.empty(len(seeds), dtype=np.intp)
    unique: list[SeedLike] = []
    for i, s in enumerate(seeds):
        key: object = ("int", int(s)) if isinstance(s, int | np.integer) else id(s)
        k = first.get(key)
        if k is None:
            k = first[key] = len(unique)
            unique.append(s)
        rows[i] = k
    sc = generate_scenarios(unique, config)
    return sc if len(unique) == len(seeds) else take(sc, rows)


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
    seqs = seed_sequences(seeds)
    b = len(seqs)
    rows, cols = config.grid_shape
    t1 = config.max_step + 1
    n_s, n_o = config.no_of_sensors, config.no_of_object_sensors
    grid_u = np.empty((b, rows, cols))
    start_u = np.empty((b, 5))
    turn_n = np.empty((b, config.max_step))
    side_u = np.empty((b, config.max_step))
    normals = np.empty((b, t1, n_s + n_o))
    uniforms = np.empty((b, t1, 3 * n_s + n_o))
    for i, ss in enumerate(seqs):
        world, start, obj, noise = (np.random.default_rng(s) for s in _children(ss, 4))
        # Drawn straight into the rows (the same stream as drawing and copying).
        world.random(out=grid_u[i])
        start.random(out=start_u[i])
        obj.standard_normal(out=turn_n[i])
        obj.random(out=side_u[i])
        noise.standard_normal(out=normals[i])
        noise.random(out=uniforms[i])

    lo, hi = config.start_x_range
    rx = (lo + (hi - lo) * start_u[:, 0]) * config.maxx
    ry = np.full(b, config.start_y)
    rh = config.initial_angle + config.start_heading_jitter * (2.0 * start_u[:, 1] - 1.0)
    dmin, dmax = config.object_start_distance
    od = dmin + (dmax - dmin) * start_u[:, 2]
    # Start the object inside the middle half of the central object-sensor view (SPEC D11).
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
    return Scenarios(
        occupancy=occupancy,
        robot_start=np.stack([rx, ry], axis=1),
        robot_heading=rh,
        object_path=path,
        object_heading=heading,
        normals=normals,
        uniforms=uniforms,
    )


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
