"""Benchmark: the simulator's hot kernels against their references, in the same run.

Usage: ``.venv/bin/python bench/sim_kernels.py [--repeat 7] [--json]`` (about 10 s).

* ``cast_rays`` (``robotsim.sensors``: the fixed-call merge for small work, else the
  compacting walk) for the sonar (B episodes × 14 rays, length 200) and for the move
  check (one ray per episode, lengths 0..40), from robot states sampled on recorded
  reactive-controller trajectories, for B = 30, 60, 180, 1000; against the reference,
  the compacting walk alone (``robotsim.sensors._walk_rays``). The forced merge is timed
  too: with the walk it shows where cast_rays switches from one to the other.
* ``object_paths`` (``robotsim.target``) for B = 60, 180 at densities 0.1 and 0.3, against
  the plain formulation its test holds it to (``tests/robotsim/target_oracle.py``).

* the numba kernels (``robotsim._jit``, when numba is installed): ``jit_ms`` for the
  compiled ray walk and object path loop, and ``generate_scenarios`` as a whole with
  and without them; ``current_ms`` is then the numpy code (run with ``ROBOTSIM_JIT=0``).
* ``BatchSim`` episodes (observe + step until done, replaying a reactive run's actions,
  so neither the controller nor the worlds' generation is timed) for B = 60, 180, 300:
  numpy (``current_ms``), with the ray-walk kernel only (``rays_jit_ms``, the fused
  kernels turned off) and with the fused observe/step kernels (``jit_ms``).

Every figure is the best of ``--repeat`` rounds, the implementations taking turns within
a round; each case also checks that they give the very same floats. Ratios are
reference time / current time and current (numpy) time / jit time (above 1: faster).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from robotsim import BatchSim, ReactiveController, SimConfig, _jit, generate_scenarios, run_episodes
from robotsim.sensors import PaddedGrid, _jit_rays, _merge_rays, _walk_rays, cast_rays
from robotsim.target import _FreeTest, _jit_paths, object_paths

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # the tests' oracle
from tests.robotsim.target_oracle import oracle_paths

# The numpy code is the "current" figure; the kernels are called directly (JIT below).
os.environ["ROBOTSIM_JIT"] = "0"
JIT = _jit.AVAILABLE
JIT_PATHS = JIT and _jit.trig_matches_numpy()


def race(fns: list[Callable[[], Any]], repeat: int, number: int) -> list[float]:
    """Best wall-clock seconds per call of each function over ``repeat`` rounds of
    ``number`` calls, the functions taking turns so a busy spell hits them alike."""
    best = [math.inf] * len(fns)
    for _ in range(repeat):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            for _ in range(number):
                fn()
            best[i] = min(best[i], (time.perf_counter() - t0) / number)
    return best


def same_floats(a: Any, b: Any) -> bool:
    """True when the arrays (or tuples of arrays) are equal bit for bit."""
    if isinstance(a, tuple):
        return all(same_floats(u, v) for u, v in zip(a, b, strict=True))
    return bool(a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes())


def robot_states(b: int, cfg: SimConfig) -> tuple[PaddedGrid, np.ndarray, np.ndarray]:
    """The grids of B episodes and one robot state per episode ``(x, y, heading)``, taken
    at a random step of a recorded reactive-controller run (seeds 10_000..)."""
    seeds = list(range(10_000, 10_000 + b))
    res = run_episodes("combined", ReactiveController(cfg), seeds, cfg, record=True)
    tr = res.trajectories
    assert tr is not None
    rng = np.random.default_rng(b)
    step = (rng.random(b) * (tr.end_step + 1)).astype(np.int64)
    rows = np.arange(b)
    state = np.stack([tr.robot[rows, step, 0], tr.robot[rows, step, 1], tr.heading[rows, step]])
    return PaddedGrid(tr.occupancy, cfg.cell_size), rows, state


def bench_rays(sizes: list[int], repeat: int, cfg: SimConfig) -> list[dict[str, Any]]:
    out = []
    offsets = np.array(cfg.ray_offsets)
    for b in sizes:
        grid, rows, (x, y, h) = robot_states(b, cfg)
        nr = offsets.size
        sonar = (
            np.repeat(rows, nr),
            np.repeat(x, nr),
            np.repeat(y, nr),
            (h[:, None] + offsets).reshape(-1),
            float(cfg.range_of_sensor),
        )
        lengths = np.random.default_rng(1).integers(0, 41, b).astype(float)
        move = (rows, x, y, h, lengths)
        for kind, args in (("sonar", sonar), ("move", move)):
            number = max(1, 20_000 // (args[0].size + 200))

            def cur(grid: PaddedGrid = grid, args: tuple[Any, ...] = args) -> np.ndarray:
                return cast_rays(grid, *args)

            def merge(grid: PaddedGrid = grid, args: tuple[Any, ...] = args) -> np.ndarray:
                ep, x, y, ang, length = args
                k = math.ceil(float(np.max(length)) / grid.cell) + 1
                return _merge_rays(grid, ep, x, y, ang, length, k)

            def walk(grid: PaddedGrid = grid, args: tuple[Any, ...] = args) -> np.ndarray:
                # the reference: the compacting walk, unchanged since the session began
                return _walk_rays(grid, *args)

            def jit(grid: PaddedGrid = grid, args: tuple[Any, ...] = args) -> np.ndarray:
                return _jit_rays(_jit, grid, *args)

            fns: list[Callable[[], Any]] = [walk, cur, merge] + ([jit] if JIT else [])
            t_walk, t_cur, t_merge, *t_jit = race(fns, repeat, number)
            want = walk()
            out.append(
                {
                    "kernel": "cast_rays",
                    "case": kind,
                    "episodes": b,
                    "rays": int(args[0].size),
                    "current_ms": 1e3 * t_cur,
                    "reference_ms": 1e3 * t_walk,
                    "ratio_reference_over_current": t_walk / t_cur,
                    "forced_merge_ms": 1e3 * t_merge,
                    **jit_figures(t_cur, t_jit),
                    "identical": all(same_floats(f(), want) for f in fns),
                }
            )
    return out


def bench_object(sizes: list[int], repeat: int, cfg: SimConfig) -> list[dict[str, Any]]:
    out = []
    for b in sizes:
        sc = generate_scenarios(list(range(b)), cfg)
        rng = np.random.default_rng(b)
        turn = rng.standard_normal((b, cfg.max_step))
        side = rng.random((b, cfg.max_step))
        args = (sc.occupancy, sc.object_path[:, 0], sc.object_heading[:, 0], turn, side, cfg)

        def cur(args: tuple[Any, ...] = args) -> tuple[np.ndarray, np.ndarray]:
            return object_paths(*args)

        def ref(args: tuple[Any, ...] = args) -> tuple[np.ndarray, np.ndarray]:
            return oracle_paths(*args)

        def jit(args: tuple[Any, ...] = args) -> tuple[np.ndarray, np.ndarray]:
            occ, start, heading, turn, side, cfg = args
            return _jit_paths(_jit, _FreeTest(occ, cfg), start, heading, turn, side, cfg)

        fns: list[Callable[[], Any]] = [ref, cur] + ([jit] if JIT_PATHS else [])
        t_ref, t_cur, *t_jit = race(fns, repeat, 1)
        want = ref()
        out.append(
            {
                "kernel": "object_paths",
                "case": f"density {cfg.obstacle_density}",
                "episodes": b,
                "current_ms": 1e3 * t_cur,
                "reference_ms": 1e3 * t_ref,
                "ratio_reference_over_current": t_ref / t_cur,
                **jit_figures(t_cur, t_jit),
                "identical": all(same_floats(f(), want) for f in fns),
            }
        )
    return out


def bench_scenarios(sizes: list[int], repeat: int, cfg: SimConfig) -> list[dict[str, Any]]:
    """generate_scenarios with the numpy object paths (current) and with the kernel."""
    out = []
    for b in sizes:
        seeds = list(range(b))

        def cur(seeds: list[int] = seeds) -> Any:
            return generate_scenarios(seeds, cfg)

        def jit(seeds: list[int] = seeds) -> Any:
            os.environ["ROBOTSIM_JIT"] = "1"
            try:
                return generate_scenarios(seeds, cfg)
            finally:
                os.environ["ROBOTSIM_JIT"] = "0"

        t_cur, t_jit = race([cur, jit], repeat, 1)
        a, c = cur(), jit()
        out.append(
            {
                "kernel": "generate_scenarios",
                "case": f"density {cfg.obstacle_density}",
                "episodes": b,
                "current_ms": 1e3 * t_cur,
                **jit_figures(t_cur, [t_jit]),
                "identical": all(
                    same_floats(getattr(a, f), getattr(c, f))
                    for f in ("occupancy", "object_path", "object_heading", "normals")
                ),
            }
        )
    return out


def bench_batchsim(sizes: list[int], repeat: int, cfg: SimConfig) -> list[dict[str, Any]]:
    """Whole episodes of BatchSim.observe + step, the recorded actions of a reactive run
    replayed: numpy, the ray-walk kernel alone, the fused kernels (when they run here)."""
    out = []
    for b in sizes:
        seeds = list(range(20_000, 20_000 + b))
        sc = generate_scenarios(seeds, cfg)
        tasks = ["avoid", "track", "combined"] * (b // 3) + ["combined"] * (b % 3)
        res = run_episodes(tasks, ReactiveController(cfg), seeds, cfg, record=True)
        assert res.trajectories is not None
        acts = res.trajectories.actions

        def episode(sc: Any = sc, tasks: list[str] = tasks, acts: np.ndarray = acts) -> Any:
            sim = BatchSim(tasks, sc, cfg)
            while not sim.done:
                sim.observe()
                sim.step(acts[:, sim.t])
            return sim.results()

        def rays_jit() -> Any:
            os.environ["ROBOTSIM_JIT"] = "1"
            fused = _jit.fused_enabled
            _jit.fused_enabled = lambda: False
            try:
                return episode()
            finally:
                _jit.fused_enabled = fused
                os.environ["ROBOTSIM_JIT"] = "0"

        def fused() -> Any:
            os.environ["ROBOTSIM_JIT"] = "1"
            try:
                return episode()
            finally:
                os.environ["ROBOTSIM_JIT"] = "0"

        fns: list[Callable[[], Any]] = [episode] + (
            [rays_jit] + ([fused] if JIT_PATHS else []) if JIT else []
        )
        t_cur, *t_jit = race(fns, repeat, 1)
        want = episode()
        fields = ("payoff", "steps_survived", "failure", "distance", "max_displacement", "bumps")
        row: dict[str, Any] = {
            "kernel": "BatchSim",
            "case": "observe+step",
            "episodes": b,
            "current_ms": 1e3 * t_cur,
            "identical": all(
                same_floats(getattr(f(), n), getattr(want, n)) for f in fns for n in fields
            ),
        }
        if t_jit:
            row["rays_jit_ms"] = 1e3 * t_jit[0]
            row.update(jit_figures(t_cur, t_jit[1:]))
            if len(t_jit) > 1:
                row["ratio_rays_jit_over_jit"] = t_jit[0] / t_jit[1]
        out.append(row)
    return out


def jit_figures(t_cur: float, t_jit: list[float]) -> dict[str, float]:
    """The jit time and the numpy / jit ratio, when the kernel ran."""
    if not t_jit:
        return {}
    return {"jit_ms": 1e3 * t_jit[0], "ratio_current_over_jit": t_cur / t_jit[0]}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=7, help="timing rounds; the best is kept")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = p.parse_args(argv)
    cfg = SimConfig()
    rows = bench_rays([30, 60, 180, 1000], args.repeat, cfg)
    rows += bench_object([60, 180], args.repeat, cfg)
    rows += bench_object([60, 180], args.repeat, SimConfig(obstacle_density=0.3))
    if JIT_PATHS:
        rows += bench_scenarios([60, 180], args.repeat, cfg)
    rows += bench_batchsim([60, 180, 300], args.repeat, cfg)
    if args.json:
        json.dump(rows, sys.stdout, indent=2)
        print()
    else:
        for r in rows:
            n = f"{r['episodes']:>5} ep" + (f" {r['rays']:>6} rays" if "rays" in r else "")
            print(
                f"{r['kernel']:18s} {r['case']:12s} {n:18s} current {r['current_ms']:8.3f} ms"
                + (
                    f" | reference {r['reference_ms']:8.3f} ms"
                    f" | ratio {r['ratio_reference_over_current']:5.2f}x"
                    if "reference_ms" in r
                    else ""
                )
                + (
                    f" | jit {r['jit_ms']:7.3f} ms"
                    f" | current/jit {r['ratio_current_over_jit']:5.1f}x"
                    if "jit_ms" in r
                    else ""
                )
                + (
                    f" | rays-jit {r['rays_jit_ms']:7.3f} ms"
                    f" | rays-jit/jit {r['ratio_rays_jit_over_jit']:5.1f}x"
                    if "ratio_rays_jit_over_jit" in r
                    else ""
                )
                + f" | identical {r['identical']}"
                + (
                    f" | forced merge {r['forced_merge_ms']:.3f} ms"
                    if "forced_merge_ms" in r
                    else ""
                )
            )
    return 0 if all(r["identical"] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
