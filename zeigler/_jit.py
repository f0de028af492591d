"""The compiled loop of rule-controlled robot episodes (``zeigler.episodes``): sensing,
deciding, covering and acting for every active episode of a batch, step after step.

Each step does, episode by episode (ascending), what ``robotsim.run_episodes`` does with
a ``RuleController`` per rule set: the observation (``robotsim._jit.observe_row``, its
noise drawn from the episode's noise streams as it goes, ``robotsim._pcg``), the
decision (``rulelang._jit.decide`` on the stacked tables; a new covering rule's action
drawn from the episode's controller stream and made by ``rulelang._jit.add_cover``), the
recorded state, the move (``robotsim._jit.step_row``) and the loss test. Episodes share
nothing, so doing one episode's whole step before the next gives every episode the
results of the batched reference.

The object sensors need numpy's ``arctan2`` (not libm's: they differ in the last bit);
the loop uses libm's and hands back to Python the rows where the difference could
matter (``robotsim._jit.object_which_sure``: never seen in practice), and when the
covering rules' arrays are full. :func:`run_loop` says where to resume.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple, TypeVar, cast

import numpy as np
from numba import njit

from robotsim import _jit as sim
from robotsim import _numba_cache, _pcg
from robotsim.observation import Columns
from robotsim.robot import ActionLimits, RobotArrays
from robotsim.sensors import ObjectParams, SonarParams
from rulelang import _jit as rules

__all__ = [
    "DONE",
    "FIX_LOSS",
    "FIX_OBJECTS",
    "GROW",
    "LoopParams",
    "LoopScratch",
    "LoopState",
    "LoopWorld",
    "Recorded",
    "fix_loss",
    "fix_objects",
    "run_loop",
]

F = TypeVar("F", bound=Callable[..., Any])

# The loop inlines the kernels of robotsim._jit, robotsim._pcg and rulelang._jit and takes
# robotsim's named tuples: its cache must follow those files too.
_numba_cache.drop_stale(
    __file__,
    [sim.__file__ or "", _pcg.__file__ or "", rules.__file__ or "", *sim.KERNEL_TYPES],
)


def _njit_no_nrt(fn: F) -> F:
    """``njit(cache=True, nogil=True)`` without numba's reference counting of arrays
    (``_nrt=False``): the loop allocates nothing, and its inlined helpers unpack dozens
    of arrays from their argument tuples per episode and step, each an atomic increment
    and decrement otherwise (about 0.3 µs a decision). It touches no Python object, so it
    runs without the GIL: jobs on threads run it in parallel (``--workers``). Where numba
    refuses the options, plain njit."""
    options: dict[str, Any] = {"cache": True, "_nrt": False, "nogil": True}
    try:
        return cast(F, njit(**options)(fn))
    except (KeyError, TypeError, ValueError):
        return cast(F, njit(cache=True, nogil=True)(fn))


def _inline(fn: F) -> F:
    """``njit(cache=True, inline="always")``: a helper of :func:`run_loop`, inlined into it."""
    return cast(F, njit(cache=True, inline="always")(fn))


#: :func:`run_loop`'s answers: all episodes ended; the episode reached needs numpy's
#: arctan2 for its object sensors (then resume at the decision) or for its loss test
#: (then resume at the step's end); the covering rules' arrays need room (resume at the
#: decision)
DONE, FIX_OBJECTS, FIX_LOSS, GROW = 0, 1, 2, 3
#: where :func:`run_loop` starts a step: sensing, deciding and moving, the step's end
AT_SENSE, AT_DECIDE, AT_END = 0, 1, 2
#: ``robotsim.tasks.Failure`` codes (``zeigler.episodes`` checks them)
COLLISION, LOST, TOO_CLOSE = 1, 2, 3


class LoopParams(NamedTuple):
    """The simulator's parameters: the sonar rays, the sensors
    (``robotsim.sensors.SonarParams``, ``ObjectParams``), the observation layout's
    positions (``robotsim.observation.Columns``), the action limits
    (``robotsim.robot.ActionLimits``), MAX_STEP, the D9 distance, and how far libm's
    arctan2 may be from numpy's (``robotsim._jit.ATAN2_MARGIN``)."""

    ray_offsets: np.ndarray
    rays_per_cell: int
    sonar: SonarParams
    objects: ObjectParams
    cols: Columns
    limits: ActionLimits
    max_step: int
    min_distance: float
    margin: float


class LoopWorld(NamedTuple):
    """The episodes' worlds: starts, object paths, and the states of their noise streams
    (where the normals start, where the uniforms start) and controller streams."""

    robot_start: np.ndarray
    object_path: np.ndarray
    normals: np.ndarray
    uniforms: np.ndarray
    control: np.ndarray


class LoopState(NamedTuple):
    """The episodes' simulator state (``robotsim.batch.BatchSim``'s arrays): the robots
    (``robotsim.robot.RobotArrays``), their ends (``BatchSim.ends``), the observations
    and the task flags."""

    robot: RobotArrays
    ends: tuple
    obs: np.ndarray
    fail_on_collision: np.ndarray
    fail_on_loss: np.ndarray
    needs_distance: np.ndarray


class LoopScratch(NamedTuple):
    """Per-episode scratch rows: a step's normals and uniforms, the object's offsets, the
    clipped actions, the decided actions, the matcher's scratch, the covering rule's
    action picks, the last step's rays (``robotsim._jit.observe_row``)."""

    nrm: np.ndarray
    uni: np.ndarray
    offset: np.ndarray
    clipped: np.ndarray
    out: np.ndarray
    g: np.ndarray
    picks: np.ndarray
    rays: tuple


class Recorded(NamedTuple):
    """The recorded states: each recorded episode's first row (-1: not recorded), the
    rows, and each episode's steps so far."""

    base: np.ndarray
    rows: np.ndarray
    steps: np.ndarray


@_inline
def _draw_noise(
    i: int,
    nstream: np.ndarray,
    ustream: np.ndarray,
    nrm: np.ndarray,
    uni: np.ndarray,
) -> None:
    """Episode ``i``'s normals and uniforms of its next step, into ``nrm[i, 0]``, ``uni[i, 0]``."""
    ki, wi, fi, r, inv_r = _pcg.ZIGGURAT
    for k in range(nrm.shape[2]):
        nrm[i, 0, k] = _pcg.standard_normal(nstream, i, ki, wi, fi, r, inv_r)
    for k in range(uni.shape[2]):
        uni[i, 0, k] = _pcg.next_double(ustream, i)


@_inline
def _which(i: int, par: LoopParams, heading: np.ndarray, offset: np.ndarray) -> int:
    """The object sensor that sees episode ``i``'s object (``offset[:, i]``), -1 for none,
    -2 when numpy's arctan2 must decide (``robotsim._jit.object_which_sure``)."""
    o = par.objects
    return sim.object_which_sure(
        offset[0, i],
        offset[1, i],
        heading[i],
        offset[2, i],
        o.n,
        o.width,
        o.half,
        o.max_range,
        par.margin,
    )


@_inline
def _end(ends: tuple, i: int, code: int, t: int) -> None:
    """Episode ``i`` ends at step ``t`` with failure ``code``."""
    active, failure, survived, end_step, _ = ends
    active[i] = False
    failure[i] = code
    survived[i] = t
    end_step[i] = t


@_inline
def _sense(
    i: int,
    t: int,
    grid: tuple,
    par: LoopParams,
    world: LoopWorld,
    st: LoopState,
    scratch: LoopScratch,
) -> bool:
    """Episode ``i``'s observation at step ``t``, its noise drawn as it goes; False when
    its object sensors need numpy's arctan2 (the sonar and state columns are written)."""
    flat, plane, stride, cell = grid
    nrm, uni, offset = scratch.nrm, scratch.uni, scratch.offset
    _draw_noise(i, world.normals, world.uniforms, nrm, uni)
    sim.observe_row(
        flat,
        plane,
        stride,
        cell,
        i,
        i,
        t,
        st.robot,
        par.ray_offsets,
        par.rays_per_cell,
        nrm,
        uni,
        i,
        0,
        world.object_path,
        par.sonar,
        par.cols,
        st.obs,
        offset,
        scratch.rays,
        True,
    )
    which = _which(i, par, st.robot.heading, offset)
    if which == -2:
        return False
    sim.object_obs_row(i, which, offset[2, i], nrm, uni, i, 0, par.objects, par.cols, st.obs)
    return True


@_inline
def _decide(
    i: int,
    st: LoopState,
    scratch: LoopScratch,
    control: np.ndarray,
    rule_args: tuple,
    record: Recorded,
) -> None:
    """Episode ``i``'s decision (a new covering rule when none matches, its action drawn
    from the episode's controller stream ``control``) and its recorded state;
    ``rule_args`` is ``(tables, acts, groups, eps, covers, domains)`` (``rulelang.stacked``)."""
    tables, acts, groups, eps, covers, domains = rule_args
    obs, out, picks = st.obs, scratch.out, scratch.picks
    if rules.decide(obs, i, out, i, tables, acts, groups, eps, covers, scratch.g) != 0:
        adom_off = domains[2]
        for a in range(picks.shape[0]):
            picks[a] = _pcg.integers(control, i, adom_off[a + 1] - adom_off[a])
        rules.add_cover(obs, i, out, i, picks, domains, groups, eps, covers)
    if record.base[i] >= 0:
        row = record.base[i] + record.steps[i]
        for k in range(obs.shape[1]):
            record.rows[row, k] = obs[i, k]
    record.steps[i] += 1


@_inline
def _move(
    i: int,
    t: int,
    grid: tuple,
    par: LoopParams,
    world: LoopWorld,
    st: LoopState,
    scratch: LoopScratch,
) -> bool:
    """Episode ``i``'s move with its decided action, then the loss test; False when the
    loss test needs numpy's arctan2."""
    flat, plane, stride, cell = grid
    out, offset = scratch.out, scratch.offset
    sim.step_row(
        flat,
        plane,
        stride,
        cell,
        i,
        i,
        t,
        np.float64(out[i, 0]),
        np.float64(out[i, 1]),
        par.limits,
        st.robot,
        world.robot_start,
        st.fail_on_collision,
        st.ends,
        world.object_path,
        COLLISION,
        scratch.clipped,
        offset,
    )
    if st.ends[0][i] and st.fail_on_loss[i]:
        which = _which(i, par, st.robot.heading, offset)
        if which == -2:
            return False
        if which < 0:
            _end(st.ends, i, LOST, t)
    return True


@_inline
def _at_max_step(i: int, t: int, par: LoopParams, st: LoopState) -> None:
    """An episode still active after its last step ends: a success, or too close to its
    start when the task needs distance (docs/design.md D9)."""
    active, failure, survived, end_step, _ = st.ends
    if active[i] and t == par.max_step:
        if st.robot.max_disp[i] < par.min_distance and st.needs_distance[i]:
            failure[i] = TOO_CLOSE
            end_step[i] = par.max_step
        survived[i] = par.max_step
        active[i] = False


@_njit_no_nrt
def run_loop(
    b0: int,
    t0: int,
    at0: int,
    grid: tuple,
    par: LoopParams,
    world: LoopWorld,
    st: LoopState,
    scratch: LoopScratch,
    rule_args: tuple,
    record: Recorded,
) -> tuple[int, int, int]:
    """Run the episodes from episode ``b0`` at step ``t0``, phase ``at0`` (a resumption;
    ``0, 0, AT_SENSE`` to start) until all ended or Python is needed; returns
    ``(b, t, answer)``: the episode and step reached and :data:`DONE`,
    :data:`FIX_OBJECTS`, :data:`FIX_LOSS` or :data:`GROW`.

    Each episode runs from its first step to its last before the next one starts: its
    state, map and rules stay in the cache (stepping all episodes together would touch
    every episode's few bytes in thirty arrays a step). ``grid`` is the padded grid
    ``(flat, plane, stride, cell)``; ``rule_args`` the stacked rules and the inference
    state ``(tables, acts, groups, eps, covers, domains)`` (``rulelang.stacked``); the
    others are built by ``zeigler.episodes``.
    """
    active = st.ends[0]
    cv_count = rule_args[4][5]
    cap = rule_args[4][0].shape[0]
    for i in range(b0, active.shape[0]):
        t = t0 if i == b0 else 0
        at = at0 if i == b0 else AT_SENSE
        while active[i] and t < par.max_step:
            if at == AT_SENSE:
                if not _sense(i, t, grid, par, world, st, scratch):
                    return i, t, FIX_OBJECTS
                at = AT_DECIDE
            if at == AT_DECIDE:
                if cv_count[0] >= cap:
                    return i, t, GROW
                _decide(i, st, scratch, world.control, rule_args, record)
                if not _move(i, t, grid, par, world, st, scratch):
                    return i, t, FIX_LOSS
            # AT_END: the step is over
            t += 1
            at = AT_SENSE
            _at_max_step(i, t, par, st)
    return active.shape[0], 0, DONE


@njit(cache=True)
def fix_objects(
    rows: np.ndarray,
    atan: np.ndarray,
    heading: np.ndarray,
    offset: np.ndarray,
    nrm: np.ndarray,
    uni: np.ndarray,
    objs: ObjectParams,
    cols: Columns,
    obs: np.ndarray,
) -> None:
    """The object sensors of ``rows`` from numpy's ``atan = np.arctan2(dy, dx)``
    (``objs``: ``robotsim.sensors.ObjectParams``, ``cols``: ``robotsim.observation.Columns``)."""
    for r in range(rows.shape[0]):
        i = rows[r]
        which = sim._object_which(
            atan[r], heading[i], offset[2, i], objs.n, objs.width, objs.half, objs.max_range
        )
        sim.object_obs_row(i, which, offset[2, i], nrm, uni, i, 0, objs, cols, obs)


@njit(cache=True)
def fix_loss(
    rows: np.ndarray,
    atan: np.ndarray,
    t: int,
    heading: np.ndarray,
    offset: np.ndarray,
    objs: ObjectParams,
    ends: tuple,
) -> None:
    """The loss test of ``rows`` (active, failing on loss) from numpy's arctan2."""
    for r in range(rows.shape[0]):
        i = rows[r]
        w = sim._object_which(
            atan[r], heading[i], offset[2, i], objs.n, objs.width, objs.half, objs.max_range
        )
        if w < 0:
            _end(ends, i, LOST, t)
