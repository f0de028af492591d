"""Benchmark: batched robot-steps per second vs the plain single-episode reference.

Usage: ``.venv/bin/python bench/sim.py [--episodes 1000] [--ref-episodes 10] [--task combined]
[--json]``. Counts a robot-step for every (episode, step) the controller is asked to act on;
the batched figure includes generating the episodes' worlds. Rates are given per wall-clock
second and per CPU-second of this process (the latter is steadier on a shared machine).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass

import numpy as np

from robotsim import EpisodeStreams, ReactiveController, SimConfig, run_episode, run_episodes


@dataclass(slots=True)
class CountingController:
    """The reactive baseline, counting the robot-steps it drives."""

    inner: ReactiveController
    steps: int = 0

    def reset(self, streams: EpisodeStreams) -> None:
        self.inner.reset(streams)

    def act(self, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        self.steps += int(active.sum())
        return self.inner.act(obs, active)


def measure(task: str, episodes: int, ref_episodes: int, config: SimConfig) -> dict[str, float]:
    """Robot-steps/s of run_episodes (one batch) and of reference.run_episode, same seeds."""
    seeds = list(range(10_000, 10_000 + episodes))
    batch = CountingController(ReactiveController(config))
    t0, c0 = time.perf_counter(), time.process_time()
    res = run_episodes(task, batch, seeds, config)
    t_batch, c_batch = time.perf_counter() - t0, time.process_time() - c0
    ref = CountingController(ReactiveController(config))
    t0, c0 = time.perf_counter(), time.process_time()
    for s in seeds[:ref_episodes]:
        run_episode(task, ref, s, config)
    t_ref, c_ref = time.perf_counter() - t0, time.process_time() - c0
    batch_rate = batch.steps / t_batch
    ref_rate = ref.steps / t_ref
    return {
        "episodes": episodes,
        "robot_steps": batch.steps,
        "batch_seconds": t_batch,
        "batch_steps_per_s": batch_rate,
        "success_rate": float(res.success.mean()),
        "ref_episodes": ref_episodes,
        "ref_steps": ref.steps,
        "ref_seconds": t_ref,
        "ref_steps_per_s": ref_rate,
        "ratio_batch_over_ref": batch_rate / ref_rate,
        "batch_steps_per_cpu_s": batch.steps / c_batch,
        "ref_steps_per_cpu_s": ref.steps / c_ref,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--ref-episodes", type=int, default=10)
    p.add_argument("--task", default="all", choices=["all", "avoid", "track", "combined"])
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = p.parse_args(argv)
    cfg = SimConfig()
    tasks = ["avoid", "track", "combined"] if args.task == "all" else [args.task]
    out = {t: measure(t, args.episodes, args.ref_episodes, cfg) for t in tasks}
    if args.json:
        json.dump(out, sys.stdout, indent=2)
        print()
        return 0
    print(
        f"{cfg.no_of_sensors} sonar ({cfg.rays_per_cell} rays each) + "
        f"{cfg.no_of_object_sensors} object sensors, reactive controller"
    )
    for t, m in out.items():
        print(
            f"{t:9s} batched {m['episodes']} episodes:"
            f" {m['batch_steps_per_s']:>10,.0f} robot-steps/s"
            f" ({m['robot_steps']} steps in {m['batch_seconds']:.2f} s) | reference:"
            f" {m['ref_steps_per_s']:>8,.0f} robot-steps/s | ratio {m['ratio_batch_over_ref']:.1f}x"
            f" | per CPU-s: {m['batch_steps_per_cpu_s']:,.0f} vs {m['ref_steps_per_cpu_s']:,.0f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
