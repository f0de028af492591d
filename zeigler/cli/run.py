"""`zeigler run`: success and payoff of rule files (or a baseline) on held-out maps (design.md §7).

Maps are drawn from ``zeigler.coevolve.held_out_seeds(seed, maps)``, a
``SeedSequence`` spawn key no training problem ever uses, so a result is never
a training score. One rule file runs through the inference engine (R0 = the
file itself, covering as in training); several rule files run together as a
collaboration (``zeigler.coevolve.JointController``: at each step the merged
action of the rules they fire), merged as ``zeigler evolve`` merges its species
(docs/design.md §6): a contradiction goes to the fitter file, its fitness being its mean payoff
alone on :data:`MERGE_FITNESS_MAPS` combined-task maps apart from the held-out ones
(a tie: the file given first). So the order of the files does not matter.
A run directory stands for its ``collaboration.rule`` (or its only species file).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rulelang.errors import ZeiglerError
from zeigler.cli._args import add_held_out_arguments, output_console
from zeigler.heldout import (
    MERGE_FITNESS_MAPS,
    load_rule_files,
    merge_fitness,
    wilson_interval,
)

__all__ = ["load_rule_files", "merge_fitness", "wilson_interval"]

if TYPE_CHECKING:
    import numpy as np

HELP = "run rule files (or a baseline) on held-out maps: success rate with a 95% interval"

DEFAULT_MAPS = 200
DEFAULT_SEED = 1


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "rules", nargs="*", metavar="RULES", help="rule files (several: run as a collaboration)"
    )
    add_held_out_arguments(
        parser,
        task_help="the task (default: the file's `task` header; several files: combined)",
        default_maps=DEFAULT_MAPS,
        default_seed=DEFAULT_SEED,
    )
    parser.add_argument(
        "--density", type=float, help="obstacle density (default: the simulator's calibrated one)"
    )
    parser.add_argument(
        "--baseline", choices=["reactive", "random"], help="run a simulator baseline instead"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--per-map",
        action="store_true",
        help="with --json: each map's success (0/1) and payoff, in map order",
    )
    parser.add_argument("--render", metavar="PNG", help="draw the first episode to this file")
    parser.add_argument(
        "--trace", action="store_true", help="print the engine trace of the first map (one file)"
    )


class _TracedRules:
    """A one-episode rule controller that records the engine's trace."""

    def __init__(self, engine: Any) -> None:
        self.engine = engine
        self.run: Any = None

    def reset(self, streams: Any) -> None:
        from rulelang.inference import BatchInference

        self.run = BatchInference(self.engine, len(streams), streams, trace=True)

    def act(self, obs: Any, active: Any) -> Any:
        return self.run.step(obs, active)


#: Held-out maps run at once: ``zeigler run`` holds one chunk's episodes, whatever ``--maps``.
MAP_CHUNK = 500


def held_out_chunks(
    seed: int, n: int, chunk: int = MAP_CHUNK
) -> Iterator[list[np.random.SeedSequence]]:
    """``held_out_seeds(seed, n)`` in lists of at most ``chunk``, made as they are needed.

    Child ``i`` of a ``SeedSequence`` is ``SeedSequence(entropy, spawn_key=(*key, i))``
    (numpy's ``spawn``), so map ``i`` is the same whether ``n`` maps are made at once
    or chunk by chunk.
    """
    import numpy as np

    from zeigler.coevolve import held_out_seeds

    first = held_out_seeds(seed, 1)[0]
    key = tuple(first.spawn_key[:-1])
    for a in range(0, n, chunk):
        yield [
            np.random.SeedSequence(first.entropy, spawn_key=(*key, i), pool_size=first.pool_size)
            for i in range(a, min(n, a + chunk))
        ]


class _Tally:
    """Successes, payoff and failures of episodes, chunk by chunk."""

    def __init__(self, *, per_map: bool = False) -> None:
        self.n = 0
        self.wins = 0
        self.failures: dict[int, int] = {}
        self.per_map = per_map
        self.success_by_map: list[int] = []
        self.payoff_by_map: list[float] = []
        self._payoffs: list[float] = []  # one sum per chunk
        self._one = 0.0  # the mean of the last chunk

    def add(self, res: Any) -> None:
        import numpy as np

        self.n += int(res.success.size)
        self.wins += int(np.sum(res.success))
        codes, counts = np.unique(res.failure, return_counts=True)
        for c, m in zip(codes.tolist(), counts.tolist(), strict=True):
            self.failures[int(c)] = self.failures.get(int(c), 0) + int(m)
        self._payoffs.append(float(np.sum(res.payoff)))
        self._one = float(np.mean(res.payoff)) if res.payoff.size else 0.0
        if self.per_map:
            self.success_by_map.extend(int(v) for v in res.success)
            self.payoff_by_map.extend(round(float(v), 6) for v in res.payoff)

    def mean_payoff(self) -> float:
        """The mean payoff (one chunk: numpy's mean of it, as without chunks)."""
        if not self.n:
            return 0.0
        if len(self._payoffs) == 1:
            return self._one
        return math.fsum(self._payoffs) / self.n


class _Progress:
    """One line on a terminal, rewritten after each chunk: maps done, success so far, time."""

    def __init__(self, total: int) -> None:
        self.total = total
        self.start = time.monotonic()

    def show(self, tally: _Tally) -> None:
        if tally.n >= self.total and tally.n <= MAP_CHUNK:
            return  # one chunk: nothing to follow
        spent = time.monotonic() - self.start
        left = spent / tally.n * (self.total - tally.n)
        sys.stderr.write(
            f"\r\x1b[2Kmaps {tally.n}/{self.total} ({100 * tally.n / self.total:.1f}%), "
            f"success {100 * tally.wins / tally.n:.1f}% so far, {_clock(spent)} spent, "
            f"about {_clock(left)} left (Ctrl-C stops)"
        )
        sys.stderr.flush()

    def done(self) -> None:
        if self.total > MAP_CHUNK:
            sys.stderr.write("\r\x1b[2K")
            sys.stderr.flush()


def _clock(seconds: float) -> str:
    s = int(seconds)
    days, s = divmod(s, 86400)
    text = f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"
    return f"{days} d {text}" if days else text


def run(args: argparse.Namespace) -> int:

    from robotsim.batch import run_episodes
    from robotsim.config import SimConfig, SimConfigError, obs_names
    from robotsim.controllers import RandomController, ReactiveController
    from robotsim.tasks import Failure
    from zeigler.cli._kernels import prepare_kernels
    from zeigler.coevolve import JointController, held_out_seeds
    from zeigler.merge import Representative
    from zeigler.robot_schema import robot_schema
    from zeigler.robot_task import default_engine_config

    if args.baseline and args.rules:
        raise ZeiglerError("give rule files or --baseline, not both")
    if not args.baseline and not args.rules:
        raise ZeiglerError(
            "zeigler run: give one or more rule files, or --baseline reactive|random"
        )
    try:
        sim = (
            SimConfig()
            if args.density is None
            else SimConfig().replace(obstacle_density=args.density)
        )
    except SimConfigError as e:
        raise ZeiglerError(str(e)) from None
    schema = robot_schema(sim)
    files = load_rule_files(args.rules, schema) if args.rules else []
    task = args.task
    if task is None:
        if len(files) > 1:
            task = "combined"
        elif files and files[0][1].header.task in ("avoid", "track", "combined"):
            task = files[0][1].header.task
        else:
            raise ZeiglerError("say which task to run with --task avoid|track|combined")
    if args.trace and len(files) != 1:
        raise ZeiglerError("--trace shows the inference engine of one rule file")
    prepare_kernels()  # a first compilation is said before any map runs
    controller: Any
    merge: dict[str, float] | None = None  # several files: each one's fitness in the merge
    if args.baseline == "reactive":
        controller, label = ReactiveController(sim), "reactive baseline"
    elif args.baseline == "random":
        controller, label = RandomController(sim), "random baseline"
    elif len(files) == 1:
        from zeigler.controller import RuleController

        rs = files[0][1]
        controller = RuleController(rs.rules, rs.rules, schema, default_engine_config(task, sim))
        label = files[0][0]
    else:
        fitness = merge_fitness([rs for _, rs in files], sim, args.seed)
        reps = [
            Representative.from_rule_set(rs.header.species or Path(name).stem, rs, fit)
            for (name, rs), fit in zip(files, fitness, strict=True)
        ]
        controller = JointController(reps, obs_names(sim))
        label = " + ".join(name for name, _ in files)
        merge = {name: round(fit, 6) for (name, _), fit in zip(files, fitness, strict=True)}
    tally = _Tally(per_map=args.per_map)
    progress = _Progress(args.maps) if sys.stderr.isatty() else None
    for k, seeds in enumerate(held_out_chunks(args.seed, args.maps)):
        res = run_episodes(task, controller, seeds, sim, record=args.render is not None and k == 0)
        tally.add(res)
        if k == 0 and args.render:
            from robotsim.render import render_episode

            try:
                render_episode(res, args.render, episode=0, config=sim, task=task)
            except OSError as e:
                raise ZeiglerError(f"{args.render}: cannot write the picture: {e}") from None
        if progress is not None:
            progress.show(tally)
    if progress is not None:
        progress.done()
    n, wins = tally.n, tally.wins
    lo, hi = wilson_interval(wins, n)
    rate = wins / n if n else 0.0
    mean_payoff = tally.mean_payoff()
    failures = {
        f.name.lower(): tally.failures.get(int(f), 0) for f in Failure if f is not Failure.NONE
    }
    out: dict[str, Any] = {
        "task": task,
        "maps": n,
        "seed": args.seed,
        "density": sim.obstacle_density,
        "controller": label,
        "success_rate": rate,
        "ci_low": lo,
        "ci_high": hi,
        "mean_payoff": mean_payoff,
        "failures": failures,
    }
    if merge is not None:
        out["merge_fitness"] = merge
    if args.per_map:
        out["success_by_map"] = tally.success_by_map
        out["payoff_by_map"] = tally.payoff_by_map
    if args.json:
        print(json.dumps(out, sort_keys=True))
    else:
        maps = f"{n} held-out map{'s' if n != 1 else ''}"
        print(
            f"{label}: task {task}, {maps} (seed {args.seed}, density "
            f"{sim.obstacle_density:g}): success {100 * rate:.1f}% "
            f"(95% CI {100 * lo:.1f}-{100 * hi:.1f}%), mean payoff {mean_payoff:.3f}"
        )
        if merge is not None:
            fitter = max(merge, key=lambda k: merge[k])  # the first of equals
            figures = ", ".join(f"{k} {v:.3f}" for k, v in merge.items())
            print(
                f"  merged: contradictions go to {fitter} (mean payoff alone on "
                f"{MERGE_FITNESS_MAPS} other combined maps: {figures})"
            )
        if n > wins:
            why = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in failures.items() if v)
            print(f"  failed: {why} (of {n})")
    if args.trace:
        from rulelang.engine import Engine
        from rulelang.trace import render_trace

        rs = files[0][1]
        traced = _TracedRules(
            Engine(rs.rules, schema, r0=rs.rules, config=default_engine_config(task, sim))
        )
        run_episodes(task, traced, held_out_seeds(args.seed, 1), sim)
        output_console().print(render_trace(traced.run.trace, traced.run.stats.rules))
    return 0
