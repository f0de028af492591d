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

import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar, cast

import numpy as np
from numba import njit

from robotsim import _jit as sim
from robotsim import _pcg
from rulelang import _jit as rules

__all__ = ["DONE", "FIX_LOSS", "FIX_OBJECTS", "GROW", "fix_loss", "fix_objects", "run_loop"]

F = TypeVar("F", bound=Callable[..., Any])


def _drop_stale_cache() -> None:
    """numba's on-disk cache keys this module's functions by this file's stamp alone, not
    by the files of the kernels they inline (``robotsim._jit``, ``robotsim._pcg``,
    ``rulelang._jit``): when one of those changed since the cache was written, its
    entries for this module are removed, so the loop is compiled from the current code.
    The files' digest is kept next to the cache (``__pycache__/_jit.deps``)."""
    here = Path(__file__)
    digest = hashlib.sha256()
    for mod in (sim, _pcg, rules):
        digest.update(Path(mod.__file__ or "").read_bytes())
    cache = here.parent / "__pycache__"
    mark = cache / f"{here.stem}.deps"
    try:
        if mark.read_text() == digest.hexdigest():
            return
    except OSError:
        pass
    try:
        for f in cache.glob(f"{here.stem}.*.nb[ic]"):
            f.unlink(missing_ok=True)
        cache.mkdir(exist_ok=True)
        mark.write_text(digest.hexdigest())
    except OSError:  # a read-only install: numba keeps its cache elsewhere, if at all
        pass


_drop_stale_cache()


def _njit_no_nrt(fn: F) -> F:
    """``njit(cache=True)`` without numba's reference counting of arrays (``_nrt=False``):
    the loop allocates nothing, and its inlined helpers unpack dozens of arrays from
    their argument tuples per episode and step, each an atomic increment and decrement
    otherwise (about 0.3 µs a decision). Where numba refuses the option, plain njit."""
    options: dict[str, Any] = {"cache": True, "_nrt": False}
    try:
        return cast(F, njit(**options)(fn))
    except (KeyError, TypeError, ValueError):
        return cast(F, njit(cache=True)(fn))


#: :func:`run_loop`'s answers: all episodes ended; the episode reached needs numpy's
#: arctan2 for its object sensors (then resume at the decision) or for its loss test
#: (then resume at the step's end); the covering rules' arrays need room (resume at the
#: decision)
DONE, FIX_OBJECTS, FIX_LOSS, GROW = 0, 1, 2, 3
#: where :func:`run_loop` starts a step: sensing, deciding and moving, the step's end
AT_SENSE, AT_DECIDE, AT_END = 0, 1, 2


@njit(cache=True, inline="always")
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


@_njit_no_nrt
def run_loop(
    b0: int,
    t0: int,
    at0: int,
    grid: tuple,
    par: tuple,
    world: tuple,
    state: tuple,
    scratch: tuple,
    tables: tuple,
    acts: tuple,
    groups: tuple,
    eps: tuple,
    covers: tuple,
    domains: tuple,
    record: tuple,
) -> tuple[int, int, int]:
    """Run the episodes from episode ``b0`` at step ``t0``, phase ``at0`` (a resumption;
    ``0, 0, AT_SENSE`` to start) until all ended or Python is needed; returns
    ``(b, t, answer)``: the episode and step reached and :data:`DONE`,
    :data:`FIX_OBJECTS`, :data:`FIX_LOSS` or :data:`GROW`.

    Each episode runs from its first step to its last before the next one starts: its
    state, map and rules stay in the cache (stepping all episodes together would touch
    every episode's few bytes in thirty arrays a step). The tuples are built by
    ``zeigler.episodes``: the padded grid; the simulator's parameters; the worlds
    (starts, object paths, the episodes' streams); the episodes' simulator state
    (positions ... observations, task flags); scratch rows; the stacked rules and the
    inference state (``rulelang.stacked``); the recorded states.
    """
    flat, plane, stride, cell = grid
    (
        ray_offsets,
        rays_per_cell,
        sonar_par,
        object_par,
        step_of_range,
        no_obstacle,
        limits,
        max_speed,
        max_step,
        min_distance,
        margin,
    ) = par
    robot_start, object_path, nstream, ustream, cstream = world
    (
        x,
        y,
        heading,
        speed,
        last_turn,
        moved,
        distance,
        max_disp,
        bumps,
        active,
        failure,
        survived,
        end_step,
        collision_point,
        obs,
        fail_on_collision,
        fail_on_loss,
        needs_distance,
    ) = state
    kin = (x, y, heading, speed, last_turn, moved, distance, max_disp, bumps)
    ends = (active, failure, survived, end_step, collision_point)
    nrm, uni, offset, clipped, out, g, picks, rays = scratch
    rec_base, rec, steps = record
    cv_count = covers[5]
    cap = covers[0].shape[0]
    adom_off = domains[2]
    n_s = ray_offsets.shape[0] // rays_per_cell
    n_o = int(object_par[0])
    w_o = object_par[1]
    half_o = object_par[2]
    rng_o = object_par[3]
    collision = 1  # robotsim.tasks.Failure
    lost = 2
    too_close = 3
    for i in range(b0, x.shape[0]):
        t = t0 if i == b0 else 0
        at = at0 if i == b0 else AT_SENSE
        while active[i] and t < max_step:
            if at == AT_SENSE:
                _draw_noise(i, nstream, ustream, nrm, uni)
                sim.observe_row(
                    flat,
                    plane,
                    stride,
                    cell,
                    i,
                    i,
                    t,
                    x,
                    y,
                    heading,
                    speed,
                    last_turn,
                    moved,
                    ray_offsets,
                    rays_per_cell,
                    nrm,
                    uni,
                    i,
                    0,
                    object_path,
                    sonar_par,
                    step_of_range,
                    no_obstacle,
                    n_o,
                    obs,
                    offset,
                    rays,
                    True,
                )
                which = sim.object_which_sure(
                    offset[0, i],
                    offset[1, i],
                    heading[i],
                    offset[2, i],
                    n_o,
                    w_o,
                    half_o,
                    rng_o,
                    margin,
                )
                if which == -2:
                    return i, t, FIX_OBJECTS
                sim.object_obs_row(
                    i,
                    which,
                    offset[2, i],
                    nrm,
                    uni,
                    i,
                    0,
                    object_par,
                    n_s,
                    step_of_range,
                    no_obstacle,
                    obs,
                )
                at = AT_DECIDE
            if at == AT_DECIDE:
                if cv_count[0] >= cap:
                    return i, t, GROW
                if rules.decide(obs, i, out, i, tables, acts, groups, eps, covers, g) != 0:
                    for a in range(picks.shape[0]):
                        picks[a] = _pcg.integers(cstream, i, adom_off[a + 1] - adom_off[a])
                    rules.add_cover(obs, i, out, i, picks, domains, groups, eps, covers)
                if rec_base[i] >= 0:
                    row = rec_base[i] + steps[i]
                    for k in range(obs.shape[1]):
                        rec[row, k] = obs[i, k]
                steps[i] += 1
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
                    limits,
                    max_speed,
                    kin,
                    robot_start,
                    fail_on_collision,
                    ends,
                    object_path,
                    collision,
                    clipped,
                    offset,
                )
                if active[i] and fail_on_loss[i]:
                    which = sim.object_which_sure(
                        offset[0, i],
                        offset[1, i],
                        heading[i],
                        offset[2, i],
                        n_o,
                        w_o,
                        half_o,
                        rng_o,
                        margin,
                    )
                    if which == -2:
                        return i, t, FIX_LOSS
                    if which < 0:
                        active[i] = False
                        failure[i] = lost
                        survived[i] = t
                        end_step[i] = t
            # AT_END: the step is over
            t += 1
            at = AT_SENSE
            if active[i] and t == max_step:
                if max_disp[i] < min_distance and needs_distance[i]:
                    failure[i] = too_close
                    end_step[i] = max_step
                survived[i] = max_step
                active[i] = False
    return x.shape[0], 0, DONE


@njit(cache=True)
def fix_objects(
    rows: np.ndarray,
    atan: np.ndarray,
    heading: np.ndarray,
    offset: np.ndarray,
    nrm: np.ndarray,
    uni: np.ndarray,
    object_par: np.ndarray,
    n_s: int,
    step_of_range: float,
    no_obstacle: int,
    obs: np.ndarray,
) -> None:
    """The object sensors of ``rows`` from numpy's ``atan = np.arctan2(dy, dx)``."""
    n_o = int(object_par[0])
    for r in range(rows.shape[0]):
        i = rows[r]
        which = sim._object_which(
            atan[r], heading[i], offset[2, i], n_o, object_par[1], object_par[2], object_par[3]
        )
        sim.object_obs_row(
            i,
            which,
            offset[2, i],
            nrm,
            uni,
            i,
            0,
            object_par,
            n_s,
            step_of_range,
            no_obstacle,
            obs,
        )


@njit(cache=True)
def fix_loss(
    rows: np.ndarray,
    atan: np.ndarray,
    t: int,
    heading: np.ndarray,
    offset: np.ndarray,
    object_par: np.ndarray,
    active: np.ndarray,
    failure: np.ndarray,
    survived: np.ndarray,
    end_step: np.ndarray,
) -> None:
    """The loss test of ``rows`` (active, failing on loss) from numpy's arctan2."""
    n_o = int(object_par[0])
    for r in range(rows.shape[0]):
        i = rows[r]
        if (
            sim._object_which(
                atan[r],
                heading[i],
                offset[2, i],
                n_o,
                object_par[1],
                object_par[2],
                object_par[3],
            )
            < 0
        ):
            active[i] = False
            failure[i] = 2
            survived[i] = t
            end_step[i] = t
