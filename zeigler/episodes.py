"""Rule-controlled robot episodes of many rule sets in one compiled loop: the fast path
of a :class:`~zeigler.robot_task.RobotTask` job.

:func:`run_groups` runs a job's groups — each a rule set with its R0 set, engine
configuration, task and seeds — as ``robotsim.run_episodes`` runs them with one
:class:`~zeigler.controller.RuleController` per group (the reference, which
``_run_job`` falls back to), and gives the same results bit for bit: the stacked rule
tables of every group (``rulelang.stacked``) and the episodes' worlds without their noise
arrays (``robotsim.world.worlds_for``) go into ``zeigler._jit.run_loop``, which senses,
decides (covering included) and moves every active episode step after step, drawing the
sensor noise and the covering rules' actions from the episodes' own streams.

The fast path needs numba, both kernel switches on (``ROBOTSIM_JIT`` and
``RULELANG_JIT`` not ``0``), numba's cos/sin and the PCG64 kernels giving numpy's
numbers here, and configurations the stacked tables implement (the strength
strategy without partial matching, dense value tables); :func:`run_groups` returns
None when one of these is missing.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from types import ModuleType
from typing import Any, Protocol

import numpy as np

from robotsim.batch import BatchSim, EpisodeResults
from robotsim.config import SimConfig
from robotsim.observation import ObservationLayout, observation_layout
from robotsim.sensors import fused_kernels
from robotsim.tasks import Failure
from robotsim.world import CONTROL, NOISE_NORMALS, NOISE_UNIFORMS, worlds_for
from rulelang.ast import Rule
from rulelang.engine import EngineConfig
from rulelang.schema import Schema
from rulelang.stacked import StackedRules

__all__ = ["GroupResult", "enabled", "run_groups"]


class Group(Protocol):
    """Some consecutive problems of one request (``zeigler.robot_task._Group``)."""

    @property
    def task(self) -> str: ...
    @property
    def engine_config(self) -> EngineConfig: ...
    @property
    def rules(self) -> tuple[Rule, ...]: ...
    @property
    def r0(self) -> tuple[Rule, ...]: ...
    @property
    def seeds(self) -> tuple[np.random.SeedSequence, ...]: ...
    @property
    def record(self) -> bool: ...


@dataclass(frozen=True, slots=True)
class GroupResult:
    """One group's outcome, as a job returns it."""

    payoff: np.ndarray
    success: np.ndarray
    set_firings: np.ndarray  # (b, n)
    covers: tuple[Rule, ...]  # in (episode, creation) order
    cover_episode: np.ndarray  # (k,) the episode (of the group) each fires in, only
    cover_count: np.ndarray  # (k,) its firings there
    total: np.ndarray
    r0_fired: tuple[int, ...]
    steps: np.ndarray
    states: tuple[np.ndarray, ...] | None


@cache
def _checked() -> bool:
    """numba's trig and the PCG64 kernels give numpy's numbers here (once a process)."""
    if fused_kernels() is None:
        return False
    from robotsim import _pcg

    return _pcg.matches_numpy()


def enabled() -> bool:
    """The compiled loop may run: numba, both kernel switches on, the checks hold."""
    if os.environ.get("RULELANG_JIT", "") == "0" or os.environ.get("ROBOTSIM_JIT", "") == "0":
        return False
    from robotsim import _jit

    return _jit.AVAILABLE and _checked()


def run_groups(
    sim: SimConfig,
    schema: Schema,
    groups: Sequence[Group],
    *,
    margin: float | None = None,
    cover_room: int | None = None,
) -> tuple[GroupResult, ...] | None:
    """Every group's episodes in one compiled loop; None when the fast path does not apply.

    For tests: ``margin`` widens how far libm's arctan2 may be from numpy's before a row
    is handed to numpy (``robotsim._jit.ATAN2_MARGIN``), ``cover_room`` is the covering
    rules the arrays first have room for (they grow when full).
    """
    if not groups or not enabled():
        return None
    stacked = StackedRules.build([(g.rules, g.r0, g.engine_config) for g in groups], schema)
    layout = observation_layout(sim)
    if stacked is None or len(schema.sensor_names) != layout.n_obs:
        return None
    from robotsim import _jit as sim_jit
    from zeigler import _jit

    if (int(Failure.COLLISION), int(Failure.LOST), int(Failure.TOO_CLOSE)) != (
        _jit.COLLISION,
        _jit.LOST,
        _jit.TOO_CLOSE,
    ):
        raise AssertionError("zeigler._jit's failure codes are robotsim.tasks.Failure's")
    sizes = np.array([len(g.seeds) for g in groups], dtype=np.int64)
    n_b = int(sizes.sum())
    worlds = worlds_for([s for g in groups for s in g.seeds], sim)
    bs = BatchSim([g.task for g in groups for _ in g.seeds], worlds, sim)
    n_s, n_a = len(schema.sensor_names), len(schema.action_names)
    eps = _inference_state(stacked, sizes)
    covers = _cover_arrays(max(64, 4 * n_b) if cover_room is None else cover_room, n_s, n_a)
    record = _recording(_jit, groups, sizes, sim.max_step, n_s)
    streams = worlds.streams
    world = _jit.LoopWorld(
        worlds.robot_start,
        worlds.object_path,
        np.ascontiguousarray(streams[:, NOISE_NORMALS]),
        np.ascontiguousarray(streams[:, NOISE_UNIFORMS]),
        np.ascontiguousarray(streams[:, CONTROL]),
    )
    state = _jit.LoopState(
        bs.robot, bs.ends, bs.obs, bs.fail_on_collision, bs.fail_on_loss, bs.needs_distance
    )
    par = _jit.LoopParams(
        bs._ray_offsets,
        sim.rays_per_cell,
        bs.sonar_params,
        bs.object_params,
        bs.columns,
        bs.limits,
        sim.max_step,
        float(sim.min_distance),
        float(sim_jit.ATAN2_MARGIN if margin is None else margin),
    )
    scratch = _scratch(_jit, n_b, layout, stacked.max_cols, n_a, len(sim.ray_offsets))
    covers = _drive(_jit, bs, par, world, state, scratch, stacked, eps, covers, record)
    # Every episode ran to its end: success is the failure code NONE, as the batch's
    # clock at MAX_STEP makes it (a batch whose episodes all failed early has none).
    bs.t = sim.max_step
    res = bs.results()
    return _results(groups, sizes, stacked, schema, res, eps, covers, record)


def _drive(
    jit: ModuleType,
    bs: BatchSim,
    par: tuple,
    world: tuple,
    state: tuple,
    scratch: Any,
    stacked: StackedRules,
    eps: tuple[np.ndarray, ...],
    covers: tuple[np.ndarray, ...],
    record: tuple,
) -> tuple[np.ndarray, ...]:
    """``zeigler._jit.run_loop`` until every episode ended, doing what it hands back: the
    object sensors or the loss test by numpy's arctan2, room for covering rules; the
    cover arrays at the end."""
    g = bs.grid
    grid = (g.flat, g.plane, g.stride, g.cell)
    b, t, at = 0, 0, jit.AT_SENSE
    while True:
        rule_args = (stacked.tables, stacked.acts, stacked.groups, eps, covers, stacked.domains)
        b, t, answer = jit.run_loop(b, t, at, grid, par, world, state, scratch, rule_args, record)
        if answer == jit.DONE:
            return covers
        rows = np.array([b], dtype=np.int64)
        offset = scratch.offset
        if answer == jit.FIX_OBJECTS:
            atan = np.arctan2(offset[0, rows], offset[1, rows])
            objs, cols = bs.object_params, bs.columns
            nrm, uni = scratch.nrm, scratch.uni
            jit.fix_objects(rows, atan, bs.heading, offset, nrm, uni, objs, cols, bs.obs)
            at = jit.AT_DECIDE
        elif answer == jit.FIX_LOSS:
            atan = np.arctan2(offset[0, rows], offset[1, rows])
            jit.fix_loss(rows, atan, t, bs.heading, offset, bs.object_params, bs.ends)
            at = jit.AT_END
        else:  # GROW
            covers = _grow(covers, max(2 * covers[0].shape[0], int(covers[5][0]) + bs.n))
            at = jit.AT_DECIDE


def _inference_state(stacked: StackedRules, sizes: np.ndarray) -> tuple[np.ndarray, ...]:
    """The inference state (``rulelang._jit.decide``): per episode its group, pending
    sequence and position, firings in all and per rule, the R0 rules fired, its covering
    rules' list."""
    i64 = np.int64
    n_b = int(sizes.sum())
    ep_group = np.repeat(np.arange(sizes.size, dtype=i64), sizes)
    n_of = stacked.n_rules[ep_group]
    ep_fire_base = np.zeros(n_b, dtype=i64)
    if n_b:
        ep_fire_base[1:] = np.cumsum(n_of)[:-1]
    return (
        ep_group,
        np.full(n_b, -1, dtype=i64),
        np.zeros(n_b, dtype=i64),
        np.zeros(n_b, dtype=i64),
        ep_fire_base,
        np.zeros(int(n_of.sum()), dtype=i64),
        np.zeros(int(stacked.n_r0.sum()), dtype=np.bool_),
        np.full(n_b, -1, dtype=i64),
        np.full(n_b, -1, dtype=i64),
    )


def _recording(
    jit: ModuleType, groups: Sequence[Group], sizes: np.ndarray, max_step: int, n_s: int
) -> Any:
    """Room for the recorded states: ``max_step`` rows for each recorded episode."""
    i64 = np.int64
    recorded = np.repeat(np.array([g.record for g in groups], dtype=bool), sizes)
    base = np.full(recorded.size, -1, dtype=i64)
    base[recorded] = np.arange(int(recorded.sum()), dtype=i64) * max_step
    rows = np.zeros((int(recorded.sum()) * max_step, n_s), dtype=np.int32)
    return jit.Recorded(base, rows, np.zeros(recorded.size, dtype=i64))


def _scratch(
    jit: ModuleType, n_b: int, layout: ObservationLayout, max_cols: int, n_a: int, n_rays: int
) -> Any:
    """The loop's scratch rows (``zeigler._jit.LoopScratch``)."""
    i64 = np.int64
    return jit.LoopScratch(
        np.zeros((n_b, 1, layout.n_normals)),
        np.zeros((n_b, 1, layout.n_uniforms)),
        np.zeros((3, n_b)),
        np.zeros((n_b, 2), dtype=i64),
        np.zeros((n_b, n_a), dtype=i64),
        np.zeros(max(max_cols, 1), dtype=i64),
        np.zeros(n_a, dtype=i64),
        _ray_cache(n_b, n_rays),
    )


def _ray_cache(n_b: int, n_rays: int) -> tuple[np.ndarray, ...]:
    """Each episode's last rays (``robotsim._jit.observe_row``): angles (NaN: none yet, so
    nothing matches), distances, cosines, sines, and the position they were cast from."""
    return (
        np.full((n_b, n_rays), np.nan),
        np.zeros((n_b, n_rays)),
        np.zeros((n_b, n_rays)),
        np.zeros((n_b, n_rays)),
        np.full((n_b, 2), np.nan),
    )


def _cover_arrays(cap: int, n_s: int, n_a: int) -> tuple[np.ndarray, ...]:
    """Room for ``cap`` covering rules: bounds, next-in-episode links, actions, firings,
    their count, and each one's episode."""
    i64 = np.int64
    # a rule's lower and upper bounds side by side: checking one sensor touches one line
    bounds = np.zeros((cap, n_s, 2), dtype=i64)
    return (
        bounds[:, :, 0],
        bounds[:, :, 1],
        np.full(cap, -1, dtype=i64),
        np.zeros((cap, n_a), dtype=i64),
        np.zeros(cap, dtype=i64),
        np.zeros(1, dtype=i64),
        np.zeros(cap, dtype=i64),
    )


def _grow(covers: tuple[np.ndarray, ...], cap: int) -> tuple[np.ndarray, ...]:
    """The cover arrays with room for ``cap`` rules, the rules so far kept."""
    new = _cover_arrays(cap, covers[0].shape[1], covers[3].shape[1])
    n = int(covers[5][0])
    for k in (0, 1, 2, 3, 4, 6):
        new[k][:n] = covers[k][:n]
    new[5][0] = n
    return new


def _results(
    groups: Sequence[Group],
    sizes: np.ndarray,
    stacked: StackedRules,
    schema: Schema,
    res: EpisodeResults,
    eps: tuple[np.ndarray, ...],
    covers: tuple[np.ndarray, ...],
    record: Any,
) -> tuple[GroupResult, ...]:
    """Each group's :class:`GroupResult` from the loop's arrays (``record``: the
    ``zeigler._jit.Recorded`` states)."""
    from rulelang.stacked import CoverBuilder

    rec_base, rec, steps = record

    payoff = np.asarray(res.payoff, dtype=np.float64)
    success = np.asarray(res.success, dtype=bool)
    total, ep_fire_base, set_fire, r0_fired = eps[3], eps[4], eps[5], eps[6]
    cv_lo, cv_hi, _, cv_act, cv_fire = covers[:5]
    n_cov = int(covers[5][0])
    # every covering rule in (episode, creation) order: creation order is their number
    by_ep = np.argsort(covers[6][:n_cov], kind="stable")
    owner = covers[6][by_ep]
    rules = CoverBuilder(schema).rules(cv_lo[by_ep], cv_hi[by_ep], cv_act[by_ep])
    fire = cv_fire[by_ep]
    bounds = np.searchsorted(owner, np.concatenate([[0], np.cumsum(sizes)]))
    out = []
    lo = 0
    for k, g in enumerate(groups):
        b = int(sizes[k])
        hi = lo + b
        n = int(stacked.n_rules[k])
        base = int(ep_fire_base[lo]) if b else 0
        firings = set_fire[base : base + b * n].reshape(b, n).copy()
        c0, c1 = int(bounds[k]), int(bounds[k + 1])
        cover_episode = (owner[c0:c1] - lo).astype(np.int64)
        cover_count = fire[c0:c1].astype(np.int64)
        group_covers = tuple(rules[c0:c1])
        r0_base = int(stacked.r0_base[k])
        fired = np.flatnonzero(r0_fired[r0_base : r0_base + int(stacked.n_r0[k])])
        states = None
        if g.record:
            states = tuple(rec[rec_base[e] : rec_base[e] + steps[e]].copy() for e in range(lo, hi))
        out.append(
            GroupResult(
                payoff[lo:hi].copy(),
                success[lo:hi].copy(),
                firings,
                group_covers,
                cover_episode,
                cover_count,
                total[lo:hi].copy(),
                tuple(int(i) for i in fired),
                steps[lo:hi].copy(),
                states,
            )
        )
        lo = hi
    return tuple(out)
