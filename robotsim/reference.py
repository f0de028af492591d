"""A plain, single-episode reference simulator (no vectorisation) to check the batched one.

It shares only the configuration, the observation layout (which column and which
noise draw is which sensor's, :mod:`robotsim.observation`) and the scenario generation
(world, starts, object path, noise draws) with :mod:`robotsim.batch`. Stepping and
sensing are written again here, scalar by scalar, and the ray caster is a different
algorithm: a slab test against every obstacle cell near the robot instead of a grid
walk. Both should give the same trajectories (to float rounding, about 1e-9) and the
same quantised readings and payoffs."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from robotsim.config import ACTION_NAMES, SimConfig
from robotsim.controllers import BatchController, Controller, SingleFromBatch
from robotsim.observation import ObservationLayout, observation_layout
from robotsim.streams import EpisodeStreams
from robotsim.tasks import Failure, Task, get_task, progress
from robotsim.world import Scenarios, SeedLike, generate_scenarios

__all__ = ["EpisodeResult", "run_episode"]

_DEG = math.pi / 180.0
_INF = math.inf


@dataclass(frozen=True, slots=True)
class EpisodeResult:
    """Outcome and full record of one reference episode."""

    payoff: float
    success: bool
    steps_survived: int
    failure: Failure
    distance: float
    max_displacement: float
    bumps: int
    robot: list[tuple[float, float]] = field(default_factory=list)
    heading: list[float] = field(default_factory=list)
    observations: list[tuple[int, ...]] = field(default_factory=list)
    actions: list[tuple[int, int]] = field(default_factory=list)


class _Map:
    """Obstacle cells of one episode as a list, for slab tests."""

    def __init__(self, occupancy: np.ndarray, config: SimConfig) -> None:
        c = float(config.cell_size)
        self.c = c
        self.cells = [
            (float(j) * c, float(i) * c) for i, j in zip(*np.nonzero(occupancy), strict=True)
        ]
        self.maxx = float(config.maxx)
        self.maxy = float(config.maxy)

    def near(self, x: float, y: float, reach: float) -> list[tuple[float, float]]:
        """Cells (lower-left corners) that could be hit within ``reach`` of ``(x, y)``."""
        r = reach + self.c * 1.5
        h = 0.5 * self.c
        return [(cx, cy) for cx, cy in self.cells if (cx + h - x) ** 2 + (cy + h - y) ** 2 <= r * r]

    def cast(
        self, x: float, y: float, angle: float, length: float, cells: list[tuple[float, float]]
    ) -> float:
        """Distance to the first obstacle or the area's edge along a ray, inf beyond length."""
        a = angle * _DEG
        dx = math.cos(a)
        dy = math.sin(a)
        best = _INF
        if dx > 0:
            best = (self.maxx - x) / dx
        elif dx < 0:
            best = (0.0 - x) / dx
        if dy > 0:
            best = min(best, (self.maxy - y) / dy)
        elif dy < 0:
            best = min(best, (0.0 - y) / dy)
        c = self.c
        for cx, cy in cells:
            on_x = _slab(x, dx, cx, c)
            if on_x is None:
                continue
            on_y = _slab(y, dy, cy, c)
            if on_y is None:
                continue
            enter = max(on_x[0], on_y[0])
            leave = min(on_x[1], on_y[1])
            if enter <= leave and leave > 0.0:
                best = min(best, max(enter, 0.0))
        return best if best <= length else _INF


def _slab(p: float, d: float, lo: float, width: float) -> tuple[float, float] | None:
    """When the ray ``p + t * d`` along one axis is within ``[lo, lo + width]``: the times
    it enters and leaves (±inf for a ray parallel to the axis inside), None for never."""
    if d != 0.0:
        t1 = (lo - p) / d
        t2 = (lo + width - p) / d
        return (t1, t2) if t1 < t2 else (t2, t1)
    if lo <= p < lo + width:
        return -_INF, _INF
    return None


def _quantise(d: float, seen: bool, limit: int, config: SimConfig) -> int:
    if not seen:
        return config.no_obstacle
    step = config.step_of_range
    q = math.floor(min(max(d, 0.0), float(limit)) / step + 0.5) * step
    return int(min(q, limit))


def _snap(value: int, limit: int) -> int:
    q = min(max(float(value), -limit), float(limit)) / limit
    return int(math.copysign(math.floor(abs(q) + 0.5), q)) * limit


def _object_sensor(
    x: float, y: float, heading: float, ox: float, oy: float, config: SimConfig
) -> tuple[int, float]:
    dx = ox - x
    dy = oy - y
    dist = math.sqrt(dx * dx + dy * dy)
    rel = (math.atan2(dy, dx) / _DEG - heading + 180.0) % 360.0 - 180.0
    w = config.object_sensor_width
    n = config.no_of_object_sensors
    pos = math.floor((0.5 * n * w - rel) / w)
    if 0 <= pos < n and dist <= config.object_sensor_range:
        return pos, dist
    return -1, dist


@dataclass(slots=True)
class _Robot:
    """The robot's state in the reference simulator."""

    x: float
    y: float
    heading: float
    speed: int
    last_turn: int = 0
    moved: int = 0
    distance: float = 0.0
    max_disp: float = 0.0
    bumps: int = 0


def _sonar(
    world: _Map,
    bot: _Robot,
    normals: list[float],
    uni: list[float],
    lay: ObservationLayout,
    config: SimConfig,
) -> list[int]:
    """The sonar cells' readings: the least of each cell's rays, then a miss, noise or a
    ghost (``normals``: the sonar's; ``uni``: the step's, the layout's miss, ghost and
    ghost distance draws read)."""
    miss, ghost, ghost_d = uni[lay.sonar_miss], uni[lay.sonar_ghost], uni[lay.ghost_distance]
    reach = float(config.range_of_sensor)
    x, y, h = bot.x, bot.y, bot.heading
    near = world.near(x, y, reach)
    offsets, r = config.ray_offsets, config.rays_per_cell
    out = []
    for k in range(config.no_of_sensors):
        d = min(world.cast(x, y, h + offsets[k * r + j], reach, near) for j in range(r))
        seen = d != _INF
        if seen and miss[k] >= config.sonar_miss_prob:
            noisy = d + config.sonar_noise_sd * normals[k]
            out.append(_quantise(noisy, True, config.range_of_sensor, config))
        elif not seen and ghost[k] < config.sonar_ghost_prob:
            out.append(_quantise(ghost_d[k] * reach, True, config.range_of_sensor, config))
        else:
            out.append(config.no_obstacle)
    return out


def _objects(
    bot: _Robot, obj: np.ndarray, normals: list[float], miss: list[float], config: SimConfig
) -> list[int]:
    """The object sensors' readings of the object at ``obj``: the one that sees it, unless
    it misses, reads the noisy distance."""
    which, dist = _object_sensor(bot.x, bot.y, bot.heading, float(obj[0]), float(obj[1]), config)
    out = []
    for k in range(config.no_of_object_sensors):
        if k == which and miss[k] >= config.object_miss_prob:
            noisy = dist + config.object_noise_sd * normals[k]
            out.append(_quantise(noisy, True, config.object_sensor_range, config))
        else:
            out.append(config.no_obstacle)
    return out


def _observe(
    world: _Map, sc: Scenarios, t: int, bot: _Robot, lay: ObservationLayout, config: SimConfig
) -> tuple[int, ...]:
    """The observation at step ``t``, in the layout's columns (the noise draws as Python
    floats: the same doubles, cheaper to read one by one)."""
    nrm, uni = sc.normals[0, t].tolist(), sc.uniforms[0, t].tolist()
    reading = [0] * lay.n_obs
    reading[lay.sonar] = _sonar(world, bot, nrm[lay.sonar_normals], uni, lay, config)
    obj = sc.object_path[0, t]
    reading[lay.objects] = _objects(bot, obj, nrm[lay.object_normals], uni[lay.object_miss], config)
    reading[lay.speed] = bot.speed
    reading[lay.last_turn] = bot.last_turn
    reading[lay.time] = t
    reading[lay.steps] = bot.moved
    return tuple(int(v) for v in reading)


def _act(bot: _Robot, act: Mapping[str, int], config: SimConfig) -> tuple[int, int]:
    """Apply the action (snapped to the grid) to speed and heading; the action applied."""
    ds = _snap(int(act.get(ACTION_NAMES[0], 0)), config.change_in_speed)
    da = _snap(int(act.get(ACTION_NAMES[1], 0)), config.max_angle_change)
    bot.speed = min(max(bot.speed + ds, 0), config.max_speed)
    bot.heading = (bot.heading + da) % 360.0
    bot.last_turn = da
    return ds, da


def _move(world: _Map, bot: _Robot, task: Task, start: tuple[float, float]) -> Failure:
    """Move along the swept segment: a collision fails the task or stops the robot."""
    speed = bot.speed
    if speed <= 0:
        return Failure.NONE
    reach = float(speed)
    hit = world.cast(bot.x, bot.y, bot.heading, reach, world.near(bot.x, bot.y, reach))
    if hit <= speed:
        if task.fail_on_collision:
            return Failure.COLLISION
        bot.bumps += 1
        bot.speed = 0
        return Failure.NONE
    rad = bot.heading * _DEG
    bot.x = bot.x + speed * math.cos(rad)
    bot.y = bot.y + speed * math.sin(rad)
    bot.moved += 1
    bot.distance += speed
    dx, dy = bot.x - start[0], bot.y - start[1]
    bot.max_disp = max(bot.max_disp, math.sqrt(dx * dx + dy * dy))
    return Failure.NONE


def _single(controller: Controller | BatchController, seed: SeedLike, cfg: SimConfig) -> Controller:
    """A single-episode controller: a :class:`BatchController` wrapped with B = 1 and
    reset with the episode's own stream."""
    if not isinstance(controller, BatchController):
        return controller
    controller.reset(EpisodeStreams.from_seeds([seed]))
    return SingleFromBatch(controller, cfg)


def run_episode(
    task: str | Task,
    controller: Controller | BatchController,
    seed: SeedLike,
    config: SimConfig | None = None,
) -> EpisodeResult:
    """Run one episode with plain Python stepping (design.md §4); same rules as ``run_episodes``.

    A :class:`BatchController` is wrapped with B = 1 and reset with the episode's own
    stream, the one ``run_episodes`` gives this seed in any batch.
    """
    cfg = config or SimConfig()
    tk = get_task(task)
    sc = generate_scenarios([seed], cfg)
    single = _single(controller, seed, cfg)
    world = _Map(sc.occupancy[0], cfg)
    lay = observation_layout(cfg)
    names = lay.names
    start = (float(sc.robot_start[0, 0]), float(sc.robot_start[0, 1]))
    bot = _Robot(*start, float(sc.robot_heading[0]) % 360.0, cfg.initial_speed)
    failure, survived = Failure.NONE, cfg.max_step
    robot, headings = [start], [bot.heading]
    observations: list[tuple[int, ...]] = []
    actions: list[tuple[int, int]] = []
    for t in range(cfg.max_step):
        obs = _observe(world, sc, t, bot, lay, cfg)
        observations.append(obs)
        actions.append(_act(bot, single(dict(zip(names, obs, strict=True))), cfg))
        failure = _move(world, bot, tk, start)
        if failure == Failure.NONE and tk.fail_on_loss:
            ox, oy = float(sc.object_path[0, t + 1, 0]), float(sc.object_path[0, t + 1, 1])
            if _object_sensor(bot.x, bot.y, bot.heading, ox, oy, cfg)[0] < 0:
                failure = Failure.LOST
        if failure != Failure.NONE:
            survived = t
            break
        robot.append((bot.x, bot.y))
        headings.append(bot.heading)
    if failure == Failure.NONE and tk.needs_distance and bot.max_disp < cfg.min_distance:
        failure = Failure.TOO_CLOSE
    success = failure == Failure.NONE
    n = min(survived, cfg.max_step - 1)
    share = float(progress(bot.max_disp, tk, cfg))
    return EpisodeResult(
        payoff=1.0 if success else 0.5 * n / (cfg.max_step - 1) * share,
        success=success,
        steps_survived=survived,
        failure=failure,
        distance=bot.distance,
        max_displacement=bot.max_disp,
        bumps=bot.bumps,
        robot=robot,
        heading=headings,
        observations=observations,
        actions=actions,
    )
