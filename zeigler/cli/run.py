"""`zeigler run`: success and payoff of rule files (or a baseline) on held-out maps (design.md §7).

Maps are drawn from ``zeigler.coevolve.seeds.held_out_seeds(seed, maps)``, a
``SeedSequence`` spawn key no training problem ever uses, so a result is never
a training score. One rule file runs through the inference engine (R0 = the
file itself, covering as in training); several rule files run together as a
collaboration (``zeigler.coevolve.joint.JointController``: at each step the merged
action of the rules they fire), merged as ``zeigler evolve`` merges its species
(docs/design.md §6): a contradiction goes to the fitter file, its fitness being its mean payoff
alone on :data:`MERGE_FITNESS_MAPS` combined-task maps apart from the held-out ones
(a tie: the file given first). So the order of the files does not matter.
A run directory stands for its ``collaboration.rule`` (or its only species file).
The evaluation and its statistics are :mod:`zeigler.heldout`'s.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from rulelang.errors import ZeiglerError
from zeigler.cli._args import add_held_out_arguments, output_console, task_of
from zeigler.heldout import (
    MAP_CHUNK,
    MERGE_FITNESS_MAPS,
    Tally,
    controller_for,
    load_rule_files,
    run_maps,
)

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


class _Progress:
    """One line on a terminal, rewritten after each chunk: maps done, success so far, time."""

    def __init__(self, total: int) -> None:
        self.total = total
        self.start = time.monotonic()

    def show(self, tally: Tally) -> None:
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
    from zeigler.cli._kernels import prepare_kernels
    from zeigler.robot_schema import robot_schema

    if args.baseline and args.rules:
        raise ZeiglerError("give rule files or --baseline, not both")
    if not args.baseline and not args.rules:
        raise ZeiglerError(
            "zeigler run: give one or more rule files, or --baseline reactive|random"
        )
    sim = _sim(args.density)
    files = load_rule_files(args.rules, robot_schema(sim)) if args.rules else []
    task = task_of(args.task, [files], "run")
    if args.trace and len(files) != 1:
        raise ZeiglerError("--trace shows the inference engine of one rule file")
    prepare_kernels()  # a first compilation is said before any map runs
    controller, label, merge = controller_for(files, args.baseline, task, sim, args.seed)
    tally = _run_maps(args, task, controller, sim)
    if args.json:
        print(json.dumps(_result(args, task, sim, label, tally, merge), sort_keys=True))
    else:
        _print_result(args.seed, task, sim, label, tally, merge)
    if args.trace:
        _print_trace(files[0][1], task, sim, args.seed)
    return 0


def _sim(density: float | None) -> Any:
    from robotsim.config import SimConfig, SimConfigError

    try:
        return SimConfig() if density is None else SimConfig().replace(obstacle_density=density)
    except SimConfigError as e:
        raise ZeiglerError(str(e)) from None


def _run_maps(args: argparse.Namespace, task: str, controller: Any, sim: Any) -> Tally:
    """The held-out maps in chunks of :data:`MAP_CHUNK`, the first drawn with ``--render``,
    the progress shown on a terminal."""
    progress = _Progress(args.maps) if sys.stderr.isatty() else None

    def on_chunk(k: int, res: Any, tally: Tally) -> None:
        if k == 0 and args.render:
            from robotsim.render import render_episode

            try:
                render_episode(res, args.render, episode=0, config=sim, task=task)
            except OSError as e:
                raise ZeiglerError(f"{args.render}: cannot write the picture: {e}") from None
        if progress is not None:
            progress.show(tally)

    tally = run_maps(
        task,
        controller,
        args.seed,
        args.maps,
        sim,
        chunk=MAP_CHUNK,
        per_map=args.per_map,
        record_first=args.render is not None,
        on_chunk=on_chunk,
    )
    if progress is not None:
        progress.done()
    return tally


def _result(
    args: argparse.Namespace,
    task: str,
    sim: Any,
    label: str,
    tally: Tally,
    merge: dict[str, float] | None,
) -> dict[str, Any]:
    """The ``--json`` object."""
    lo, hi = tally.interval()
    out: dict[str, Any] = {
        "task": task,
        "maps": tally.n,
        "seed": args.seed,
        "density": sim.obstacle_density,
        "controller": label,
        "success_rate": tally.rate,
        "ci_low": lo,
        "ci_high": hi,
        "mean_payoff": tally.mean_payoff(),
        "failures": tally.failure_counts(),
    }
    if merge is not None:
        out["merge_fitness"] = merge
    if args.per_map:
        out["success_by_map"] = [int(v) for v in tally.success_by_map]
        out["payoff_by_map"] = [round(float(v), 6) for v in tally.payoff_by_map]
    return out


def _print_result(
    seed: int, task: str, sim: Any, label: str, tally: Tally, merge: dict[str, float] | None
) -> None:
    n, lo, hi = tally.n, *tally.interval()
    maps = f"{n} held-out map{'s' if n != 1 else ''}"
    print(
        f"{label}: task {task}, {maps} (seed {seed}, density "
        f"{sim.obstacle_density:g}): success {100 * tally.rate:.1f}% "
        f"(95% CI {100 * lo:.1f}-{100 * hi:.1f}%), mean payoff {tally.mean_payoff():.3f}"
    )
    if merge is not None:
        fitter = max(merge, key=lambda k: merge[k])  # the first of equals
        figures = ", ".join(f"{k} {v:.3f}" for k, v in merge.items())
        print(
            f"  merged: contradictions go to {fitter} (mean payoff alone on "
            f"{MERGE_FITNESS_MAPS} other combined maps: {figures})"
        )
    if n > tally.wins:
        failures = tally.failure_counts()
        why = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in failures.items() if v)
        print(f"  failed: {why} (of {n})")


def _print_trace(rs: Any, task: str, sim: Any, seed: int) -> None:
    """The engine trace of the rule file on the first held-out map."""
    from robotsim.batch import run_episodes
    from rulelang.engine import Engine
    from rulelang.trace import render_trace
    from zeigler.coevolve.seeds import held_out_seeds
    from zeigler.robot_schema import robot_schema
    from zeigler.robot_task import default_engine_config

    engine = Engine(
        rs.rules, robot_schema(sim), r0=rs.rules, config=default_engine_config(task, sim)
    )
    traced = _TracedRules(engine)
    run_episodes(task, traced, held_out_seeds(seed, 1), sim)
    output_console().print(render_trace(traced.run.trace, traced.run.stats.rules))
