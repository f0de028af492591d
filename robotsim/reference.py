"""A plain, single-episode reference simulator (no vectorisation) to check the batched one.

It shares only the configuration and the scenario generation (world, starts, object
path, noise draws) with :mod:`robotsim.batch`. Stepping and sensing are written
again here, scalar by scalar, and the ray caster is a different algorithm: a slab
test against every obstacle cell near the robot instead of a grid walk. Both should
give the same trajectories (to float rounding, about 1e-9) and the same quantised
readings and payoffs.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from robotsim.config import ACTION_NAMES, SimConfig, obs_names
from robotsim.controllers import BatchController, Controller, SingleFromBatch
from robotsim.streams import EpisodeStreams
from robotsim.tasks import Failure, Task, get_task, progress
from robotsim.world import SeedLike, generate_scenarios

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
            if dx != 0.0:
                t1 = (cx - x) / dx
                t2 = (cx + c - x) / dx
                lox, hix = (t1, t2) if t1 < t2 else (t2, t1)
            elif cx <= x < cx + c:
                lox, hix = -_INF, _INF
            else:
                continue
            if dy != 0.0:
                t1 = (cy - y) / dy
                t2 = (cy + c - y) / dy
                loy, hiy = (t1, t2) if t1 < t2 else (t2, t1)
            elif cy <= y < cy + c:
                loy, hiy = -_INF, _INF
            else:
                continue
            enter = max(lox, loy)
            leave = min(hix, hiy)
            if enter <= leave and leave > 0.0:
                best = min(best, max(enter, 0.0))
        return best if best <= length else _INF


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
    if isinstance(controller, BatchController):
        single: Controller = SingleFromBatch(controller, cfg)
        controller.reset(EpisodeStreams.from_seeds([seed]))
    else:
        single = controller
    world = _Map(sc.occupancy[0], cfg)
    names = obs_names(cfg)
    ns, no = cfg.no_of_sensors, cfg.no_of_object_sensors
    offsets = cfg.ray_offsets
    x0, y0 = float(sc.robot_start[0, 0]), float(sc.robot_start[0, 1])
    x, y = x0, y0
    heading = float(sc.robot_heading[0]) % 360.0
    speed = cfg.initial_speed
    last_turn = 0
    moved = 0
    distance = 0.0
    max_disp = 0.0
    bumps = 0
    failure = Failure.NONE
    survived = cfg.max_step
    robot = [(x, y)]
    headings = [heading]
    observations: list[tuple[int, ...]] = []
    actions: list[tuple[int, int]] = []

    for t in range(cfg.max_step):
        # Observe.
        normals = sc.normals[0, t]
        uni = sc.uniforms[0, t]
        near = world.near(x, y, float(cfg.range_of_sensor))
        reading: list[int] = [speed]
        r = cfg.rays_per_cell
        for k in range(ns):
            d = min(
                world.cast(x, y, heading + offsets[k * r + j], float(cfg.range_of_sensor), near)
                for j in range(r)
            )
            seen = d != _INF
            if seen and uni[k] >= cfg.sonar_miss_prob:
                reading.append(
                    _quantise(d + cfg.sonar_noise_sd * normals[k], True, cfg.range_of_sensor, cfg)
                )
            elif not seen and uni[ns + k] < cfg.sonar_ghost_prob:
                ghost = uni[2 * ns + k] * cfg.range_of_sensor
                reading.append(_quantise(ghost, True, cfg.range_of_sensor, cfg))
            else:
                reading.append(cfg.no_obstacle)
        ox, oy = float(sc.object_path[0, t, 0]), float(sc.object_path[0, t, 1])
        which, odist = _object_sensor(x, y, heading, ox, oy, cfg)
        for k in range(no):
            if k == which and uni[3 * ns + k] >= cfg.object_miss_prob:
                noisy = odist + cfg.object_noise_sd * normals[ns + k]
                reading.append(_quantise(noisy, True, cfg.object_sensor_range, cfg))
            else:
                reading.append(cfg.no_obstacle)
        reading += [last_turn, t, moved]
        obs = tuple(int(v) for v in reading)
        observations.append(obs)

        # Act.
        act: Mapping[str, int] = single(dict(zip(names, obs, strict=True)))
        ds = _snap(int(act.get(ACTION_NAMES[0], 0)), cfg.change_in_speed)
        da = _snap(int(act.get(ACTION_NAMES[1], 0)), cfg.max_angle_change)
        actions.append((ds, da))
        speed = min(max(speed + ds, 0), cfg.max_speed)
        heading = (heading + da) % 360.0
        last_turn = da

        # Move along the swept segment.
        if speed > 0:
            hit = world.cast(x, y, heading, float(speed), world.near(x, y, float(speed)))
            if hit <= speed:
                if tk.fail_on_collision:
                    failure, survived = Failure.COLLISION, t
                    break
                bumps += 1
                speed = 0
            else:
                rad = heading * _DEG
                x = x + speed * math.cos(rad)
                y = y + speed * math.sin(rad)
                moved += 1
                distance += speed
                max_disp = max(max_disp, math.sqrt((x - x0) * (x - x0) + (y - y0) * (y - y0)))

        # The object moves; is it still in view?
        if tk.fail_on_loss:
            ox, oy = float(sc.object_path[0, t + 1, 0]), float(sc.object_path[0, t + 1, 1])
            if _object_sensor(x, y, heading, ox, oy, cfg)[0] < 0:
                failure, survived = Failure.LOST, t
                break
        robot.append((x, y))
        headings.append(heading)

    if failure == Failure.NONE and tk.needs_distance and max_disp < cfg.min_distance:
        failure = Failure.TOO_CLOSE
    success = failure == Failure.NONE
    n = min(survived, cfg.max_step - 1)
    share = float(progress(max_disp, tk, cfg))
    pay = 1.0 if success else 0.5 * n / (cfg.max_step - 1) * share
    return EpisodeResult(
        payoff=pay,
        success=success,
        steps_survived=survived,
        failure=failure,
        distance=distance,
        max_displacement=max_disp,
        bumps=bumps,
        robot=robot,
        heading=headings,
        observations=observations,
        actions=actions,
    )
