"""B episodes stepped in lockstep as numpy arrays, and ``run_episodes`` (docs/design.md §4).

Per step t: observe (sensors at time t) → the controller acts → speed and heading
change within the limits → the robot moves along its heading unless the swept
segment meets an obstacle or the area's edge → the object moves to its position at
t + 1 → the task's failure tests. ``steps_survived`` counts the steps completed
before the failing one.

With the numba kernels on (:func:`robotsim.sensors.fused_kernels`: numba installed,
``ROBOTSIM_JIT`` not ``0``, numba's cos/sin equal to numpy's), ``observe`` and ``step``
each run their rows through two compiled loops (:mod:`robotsim._jit`) doing the numpy
code's float operations in its order, so every result is the same; the numpy code
stays the reference and the fallback. Recording stays in numpy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from types import ModuleType

import numpy as np

from robotsim.config import SimConfig
from robotsim.controllers import BatchController
from robotsim.observation import observation_layout
from robotsim.robot import action_limits, apply_action, clip_actions, start_arrays
from robotsim.sensors import (
    PaddedGrid,
    apply_object_noise,
    apply_sonar_noise,
    cast_rays,
    fused_kernels,
    object_params,
    object_view,
    quantise,
    sonar_params,
)
from robotsim.streams import EpisodeStreams
from robotsim.tasks import Failure, Task, get_task, payoff, progress
from robotsim.world import Scenarios, SeedLike, Worlds, scenarios_for

__all__ = ["BatchSim", "EpisodeResults", "Trajectories", "run_episodes"]

_DEG = math.pi / 180.0


@dataclass(frozen=True, slots=True)
class Trajectories:
    """What happened at every step (``record=True``); rows past an episode's end are NaN / -1.

    Attributes:
        robot: ``(B, T+1, 2)`` robot position after each step (index 0 = start).
        heading: ``(B, T+1)`` robot heading, degrees.
        speed: ``(B, T+1)`` robot speed.
        obs: ``(B, T+1, n_obs)`` the observation at each step (-1 after the end).
        actions: ``(B, T, 2)`` the clipped actions applied (0 after the end).
        object: ``(B, T+1, 2)`` object path.
        occupancy: ``(B, rows, cols)`` obstacle grids.
        end_step: ``(B,)`` index of the last valid row of ``robot``.
        collision_point: ``(B, 2)`` where the swept segment first met an obstacle (NaN if none).
    """

    robot: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    obs: np.ndarray
    actions: np.ndarray
    object: np.ndarray
    occupancy: np.ndarray
    end_step: np.ndarray
    collision_point: np.ndarray


@dataclass(frozen=True, slots=True)
class EpisodeResults:
    """Outcome of B episodes.

    Attributes:
        payoff: ``(B,)`` docs/design.md §4 payoff.
        success: ``(B,)`` the task was done for MAX_STEP steps.
        steps_survived: ``(B,)`` steps completed before failing (MAX_STEP on success).
        failure: ``(B,)`` int8 :class:`~robotsim.tasks.Failure` codes.
        distance: ``(B,)`` path length travelled.
        max_displacement: ``(B,)`` farthest straight-line distance from the start (D9).
        bumps: ``(B,)`` collisions that only stopped the robot (``track``).
        trajectories: per-step record when run with ``record=True``.
    """

    payoff: np.ndarray
    success: np.ndarray
    steps_survived: np.ndarray
    failure: np.ndarray
    distance: np.ndarray
    max_displacement: np.ndarray
    bumps: np.ndarray
    trajectories: Trajectories | None = None

    @property
    def success_rate(self) -> float:
        """Fraction of episodes that succeeded."""
        return float(self.success.mean()) if self.success.size else 0.0


class BatchSim:
    """The state of B episodes stepped together.

    Built from :class:`~robotsim.world.Scenarios` it steps itself (:meth:`observe`,
    :meth:`step`); built from :class:`~robotsim.world.Worlds` (no noise arrays) it
    holds the state and the results of a loop that draws the noise itself (the
    compiled episode loop of ``zeigler.episodes``), and :meth:`observe` refuses.

    The robots' state arrays (``x`` … ``bumps``) are also :attr:`robot`, a
    :class:`~robotsim.robot.RobotArrays` of the very same arrays, as the kernels take it.
    """

    def __init__(
        self,
        task: str | Task | Sequence[str | Task],
        scenarios: Scenarios | Worlds,
        config: SimConfig,
        *,
        record: bool = False,
    ) -> None:
        self.config = config
        self.layout = observation_layout(config)
        self.sc = scenarios
        b = scenarios.n_episodes
        self.n = b
        self._set_tasks(task)
        self.grid = PaddedGrid(scenarios.occupancy, config.cell_size)
        self.robot = start_arrays(scenarios.robot_start, scenarios.robot_heading, config)
        (
            self.x,
            self.y,
            self.heading,
            self.speed,
            self.last_turn,
            self.moved,
            self.distance,
            self.max_disp,
            self.bumps,
        ) = self.robot
        self.t = 0
        self.active = np.ones(b, dtype=bool)
        self.failure = np.zeros(b, dtype=np.int8)
        self.survived = np.zeros(b, dtype=np.int64)
        self.obs = np.zeros((b, self.layout.n_obs), dtype=np.int64)
        self.collision_point = np.full((b, 2), np.nan)
        self.end_step = np.full(b, config.max_step, dtype=np.int64)
        #: the episodes' ends as the kernels take them (robotsim._jit.step_row)
        self.ends = (self.active, self.failure, self.survived, self.end_step, self.collision_point)
        self._ray_offsets = np.array(config.ray_offsets)
        #: parameters of the fused kernels (robotsim._jit.observe_kernel, step_kernel)
        self.sonar_params = sonar_params(config)
        self.object_params = object_params(config)
        self.limits = action_limits(config)
        self.columns = self.layout.columns
        # ... passed as plain tuples, cheaper for numba to type on every call (robotsim._jit)
        self._plain = tuple(
            tuple(t)
            for t in (self.robot, self.sonar_params, self.object_params, self.columns, self.limits)
        )
        # The kernels read the scenario arrays as float64 (as the numpy code computes).
        self._fusable = isinstance(scenarios, Scenarios) and all(
            a.dtype == np.float64
            for a in (
                scenarios.robot_start,
                scenarios.object_path,
                scenarios.normals,
                scenarios.uniforms,
            )
        )
        self.record = record
        if record:
            self._start_recording()

    def _set_tasks(self, task: str | Task | Sequence[str | Task]) -> None:
        """Each episode's task and the per-episode task flags (episodes of different
        tasks can share a batch)."""
        b = self.n
        if isinstance(task, str | Task):
            self.tasks: tuple[Task, ...] = (get_task(task),) * b
        else:
            self.tasks = tuple(get_task(t) for t in task)
            if len(self.tasks) != b:
                raise ValueError(f"{len(self.tasks)} tasks for {b} episodes")
        self.fail_on_collision = np.array([t.fail_on_collision for t in self.tasks], dtype=bool)
        self.fail_on_loss = np.array([t.fail_on_loss for t in self.tasks], dtype=bool)
        self.needs_distance = np.array([t.needs_distance for t in self.tasks], dtype=bool)
        self._any_loss = bool(self.fail_on_loss.any())

    def _start_recording(self) -> None:
        """The record arrays (:class:`Trajectories`), their first row the start."""
        b, c = self.n, self.config
        t1 = c.max_step + 1
        self.rec_robot = np.full((b, t1, 2), np.nan)
        self.rec_heading = np.full((b, t1), np.nan)
        self.rec_speed = np.full((b, t1), -1, dtype=np.int64)
        self.rec_obs = np.full((b, t1, self.layout.n_obs), -1, dtype=np.int64)
        self.rec_actions = np.zeros((b, c.max_step, 2), dtype=np.int64)
        self.rec_robot[:, 0, 0], self.rec_robot[:, 0, 1] = self.x, self.y
        self.rec_heading[:, 0] = self.heading
        self.rec_speed[:, 0] = self.speed

    @property
    def done(self) -> bool:
        """True when every episode has ended."""
        return not bool(self.active.any())

    def observe(self, rows: np.ndarray | None = None) -> np.ndarray:
        """Update and return the ``(B, n_obs)`` observations at time ``t`` of ``rows``
        (default: the active episodes; other rows keep their last values)."""
        idx = np.flatnonzero(self.active) if rows is None else np.asarray(rows, dtype=np.int64)
        if idx.size == 0:
            return self.obs
        if not isinstance(self.sc, Scenarios):
            raise TypeError("a BatchSim built from Worlds has no noise arrays to observe with")
        t = min(self.t, self.config.max_step)
        jit = fused_kernels() if self._fusable else None
        if jit is not None and (rows is None or (idx.min() >= 0 and idx.max() < self.n)):
            self._observe_fused(jit, idx, t)
        else:
            self._observe_numpy(idx, t)
        if self.record:
            self.rec_obs[idx, t] = self.obs[idx]
        return self.obs

    def _observe_numpy(self, idx: np.ndarray, t: int) -> None:
        """:meth:`observe` of rows ``idx`` at time ``t`` (the numpy reference)."""
        sc = self.sc
        assert isinstance(sc, Scenarios)  # observe() checked it
        c, lay = self.config, self.layout
        x, y, h = self.x[idx], self.y[idx], self.heading[idx]
        nr = self._ray_offsets.size
        ang = (h[:, None] + self._ray_offsets[None, :]).reshape(-1)
        dist = cast_rays(
            self.grid,
            np.repeat(idx, nr),
            np.repeat(x, nr),
            np.repeat(y, nr),
            ang,
            float(c.range_of_sensor),
        )
        cell = dist.reshape(idx.size, c.no_of_sensors, c.rays_per_cell).min(axis=2)
        nrm = sc.normals[idx, t]
        uni = sc.uniforms[idx, t]
        noisy, seen = apply_sonar_noise(
            cell,
            nrm[:, lay.sonar_normals],
            uni[:, lay.sonar_miss],
            uni[:, lay.sonar_ghost],
            uni[:, lay.ghost_distance],
            c,
        )
        o = self.obs
        o[idx, lay.sonar] = quantise(noisy, seen, c, c.range_of_sensor)
        which, odist = object_view(x, y, h, sc.object_path[idx, t, 0], sc.object_path[idx, t, 1], c)
        no = c.no_of_object_sensors
        oseen = which[:, None] == np.arange(no)[None, :]
        od = np.broadcast_to(odist[:, None], (idx.size, no))
        onoisy, oseen = apply_object_noise(
            od, oseen, nrm[:, lay.object_normals], uni[:, lay.object_miss], c
        )
        o[idx, lay.objects] = quantise(onoisy, oseen, c, c.object_sensor_range)
        lay.write_state(o, idx, t, self.robot)

    def step(self, actions: np.ndarray) -> None:
        """Advance every active episode by one step with ``(B, 2)`` actions."""
        c = self.config
        if self.done or self.t >= c.max_step:
            return
        idx = np.flatnonzero(self.active)
        t = self.t
        acts = np.asarray(actions)
        jit = fused_kernels() if self._fusable else None
        if (
            jit is not None
            and acts.ndim == 2
            and acts.shape[0] >= self.n
            and acts.shape[1] == 2
            and acts.dtype.kind in "biuf"
        ):
            self._step_fused(jit, idx, t, acts)
        else:
            self._step_numpy(idx, t, acts)
        if self.record:
            live = idx[self.active[idx]]
            self.rec_robot[live, t + 1, 0] = self.x[live]
            self.rec_robot[live, t + 1, 1] = self.y[live]
            self.rec_heading[live, t + 1] = self.heading[live]
            self.rec_speed[live, t + 1] = self.speed[live]
        if self.t == c.max_step:
            live = np.flatnonzero(self.active)
            short = live[(self.max_disp[live] < c.min_distance) & self.needs_distance[live]]
            if short.size:
                self._end(short, Failure.TOO_CLOSE, c.max_step)
                self.end_step[short] = c.max_step
            live = np.flatnonzero(self.active)
            self.survived[live] = c.max_step
            self.active[live] = False

    def _observe_fused(self, jit: ModuleType, idx: np.ndarray, t: int) -> None:
        """:meth:`_observe_numpy` by :func:`robotsim._jit.observe_kernel` and
        :func:`~robotsim._jit.object_obs_kernel`, with numpy's arctan2 between them."""
        c = self.config
        g = self.grid
        sc = self.sc
        assert isinstance(sc, Scenarios)  # observe() checked it
        robot, sonar, objs, cols, _ = self._plain
        offset = np.empty((3, idx.size))
        jit.observe_kernel(
            g.flat,
            g.plane,
            g.stride,
            g.cell,
            idx,
            t,
            robot,
            self._ray_offsets,
            c.rays_per_cell,
            sc.normals,
            sc.uniforms,
            sc.object_path,
            sonar,
            cols,
            self.obs,
            offset,
        )
        atan = np.arctan2(offset[0], offset[1])
        jit.object_obs_kernel(
            idx,
            t,
            self.heading,
            atan,
            offset,
            sc.normals,
            sc.uniforms,
            objs,
            cols,
            self.obs,
        )

    def _step_fused(self, jit: ModuleType, idx: np.ndarray, t: int, acts: np.ndarray) -> None:
        """:meth:`_step_numpy` by :func:`robotsim._jit.step_kernel` and
        :func:`~robotsim._jit.loss_kernel`, with numpy's arctan2 between them."""
        g = self.grid
        robot, _, objs, _, limits = self._plain
        clipped = np.empty((idx.size, 2), dtype=np.int64)
        offset = np.empty((3, idx.size))
        jit.step_kernel(
            g.flat,
            g.plane,
            g.stride,
            g.cell,
            idx,
            t,
            np.ascontiguousarray(acts, dtype=np.float64),
            limits,
            robot,
            self.sc.robot_start,
            self.fail_on_collision,
            self.ends,
            self.sc.object_path,
            int(Failure.COLLISION),
            clipped,
            offset,
        )
        if self.record:
            self.rec_actions[idx, t] = clipped
        self.t = t + 1
        if self._any_loss:
            atan = np.arctan2(offset[0], offset[1])
            jit.loss_kernel(
                idx,
                t,
                self.heading,
                atan,
                offset,
                objs,
                self.fail_on_loss,
                self.ends,
                int(Failure.LOST),
            )

    def _step_numpy(self, idx: np.ndarray, t: int, actions: np.ndarray) -> None:
        """One step of the active rows ``idx`` (the numpy reference; recording and the
        end-of-episode tests at MAX_STEP are :meth:`step`'s)."""
        c = self.config
        a = clip_actions(actions[idx], c)
        sp, hd, turn = apply_action(self.speed[idx], self.heading[idx], a, c, clipped=True)
        self.heading[idx] = hd
        self.last_turn[idx] = turn
        if self.record:
            self.rec_actions[idx, t] = a
        moving = sp > 0
        hit_t = np.full(idx.size, np.inf)
        if moving.any():
            m = np.flatnonzero(moving)
            hit_t[m] = cast_rays(
                self.grid, idx[m], self.x[idx[m]], self.y[idx[m]], hd[m], sp[m].astype(float)
            )
        hit = moving & (hit_t <= sp)
        rad = hd * _DEG
        dx, dy = np.cos(rad), np.sin(rad)
        if hit.any():
            hr = idx[hit]
            self.collision_point[hr, 0] = self.x[hr] + hit_t[hit] * dx[hit]
            self.collision_point[hr, 1] = self.y[hr] + hit_t[hit] * dy[hit]
            fails = self.fail_on_collision[hr]
            self._end(hr[fails], Failure.COLLISION, t)
            self.bumps[hr[~fails]] += 1
            sp = np.where(hit, 0, sp)
        go = moving & ~hit
        g = idx[go]
        self.x[g] = self.x[g] + sp[go] * dx[go]
        self.y[g] = self.y[g] + sp[go] * dy[go]
        self.moved[g] += 1
        self.distance[g] += sp[go]
        ddx = self.x[g] - self.sc.robot_start[g, 0]
        ddy = self.y[g] - self.sc.robot_start[g, 1]
        self.max_disp[g] = np.maximum(self.max_disp[g], np.sqrt(ddx * ddx + ddy * ddy))
        self.speed[idx] = sp
        self.t = t + 1
        if self._any_loss:
            live = idx[self.active[idx] & self.fail_on_loss[idx]]
            which, _ = object_view(
                self.x[live],
                self.y[live],
                self.heading[live],
                self.sc.object_path[live, t + 1, 0],
                self.sc.object_path[live, t + 1, 1],
                c,
            )
            self._end(live[which < 0], Failure.LOST, t)

    def _progress(self) -> np.ndarray:
        """Each episode's D9 progress under its own task (:func:`robotsim.tasks.progress`)."""
        out = np.ones(self.n)
        for task in set(self.tasks):
            rows = np.array([t == task for t in self.tasks], dtype=bool)
            out[rows] = progress(self.max_disp[rows], task, self.config)
        return out

    def _end(self, rows: np.ndarray, reason: Failure, n: int) -> None:
        self.active[rows] = False
        self.failure[rows] = int(reason)
        self.survived[rows] = n
        self.end_step[rows] = n

    def results(self) -> EpisodeResults:
        """The outcome so far (call when :attr:`done`)."""
        success = (self.failure == Failure.NONE) & ~self.active & (self.t >= self.config.max_step)
        traj = None
        if self.record:
            traj = Trajectories(
                robot=self.rec_robot,
                heading=self.rec_heading,
                speed=self.rec_speed,
                obs=self.rec_obs,
                actions=self.rec_actions,
                object=self.sc.object_path,
                occupancy=self.sc.occupancy,
                end_step=self.end_step.copy(),
                collision_point=np.where(
                    (self.failure == Failure.COLLISION)[:, None], self.collision_point, np.nan
                ),
            )
        return EpisodeResults(
            payoff=payoff(
                self.survived,
                success,
                self.config,
                progress=self._progress(),
            ),
            success=success,
            steps_survived=self.survived.copy(),
            failure=self.failure.copy(),
            distance=self.distance.copy(),
            max_displacement=self.max_disp.copy(),
            bumps=self.bumps.copy(),
            trajectories=traj,
        )


def run_episodes(
    task: str | Task | Sequence[str | Task],
    controller: BatchController,
    seeds: Sequence[SeedLike],
    config: SimConfig | None = None,
    *,
    record: bool = False,
) -> EpisodeResults:
    """Run one episode per seed, all in lockstep, with ``controller`` (docs/design.md §4).

    ``task`` is one task for every episode or one per episode. Episode i's world,
    object path, robot start, sensor noise and controller stream
    (:class:`~robotsim.streams.EpisodeStreams`) come from ``seeds[i]`` alone, so an
    episode's result does not depend on the batch it runs in.
    """
    cfg = config or SimConfig()
    sim = BatchSim(task, scenarios_for(seeds, cfg), cfg, record=record)
    controller.reset(EpisodeStreams.from_seeds(seeds))
    while not sim.done:
        obs = sim.observe()
        sim.step(np.asarray(controller.act(obs, sim.active.copy())))
    return sim.results()
