"""Benchmark: rule-controlled episodes as evolution runs them, fast path against the reference.

Usage: ``.venv/bin/python bench/episodes.py [--episodes 1000] [--repeats 3] [--ref-episodes 100]
[--json]``

Workloads (all through ``RobotTask.evaluate_batch``, the call every learner makes):

- ``100`` and ``1000``: one rule set of 100 and of 1000 rules on ``--episodes``
  combined-task episodes in one batch. The sets are the shipped seeds
  (``rules/avoid.rule`` and ``rules/track.rule``) followed by random rules of a first
  population (``zeigler.population.initial_population``, fixed seed);
- ``racing``: what the default learner (``zeigler.racing``) runs in one round of its
  race: 100 candidates, each the 100-rule set with one rule replaced, on 1–50
  combined-task problems each drawn from a 600-problem pool, recorded;
- ``species``: the same for the species of the default run: 400 candidates, each a
  seed file (10 rules) plus one random rule, on 1–16 avoid or track problems each,
  recorded (small sets that often meet frozen states: covering on most episodes).

Every figure is robot-steps (the ``steps`` of the evaluations) per CPU-second of this
process, the best of ``--repeats``, for the fast path (numba kernels) and for the plain
numpy/Python reference (``ROBOTSIM_JIT=0 RULELANG_JIT=0``), in the same run, with
their ratio. The worlds are drawn before the clock starts (the world cache is warm, as
in evolution, where the pools' problems are run again and again); ``cold_*`` is the
100-rule batch on fresh seeds, world generation included. The reference runs on a
subset of each workload (the first ``--ref-episodes`` episodes, or the first tenth of
the racing candidates); the fast path's evaluations of that same subset must equal the
reference's exactly (payoffs, firings, covering rules, R0 rules, steps, states), or the
benchmark fails.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parent.parent
_clock = time.process_time


@contextmanager
def kernels(on: bool) -> Iterator[None]:
    """The numba kernels on (the fast path) or off (the plain reference)."""
    names = ("ROBOTSIM_JIT", "RULELANG_JIT")
    old = {n: os.environ.get(n) for n in names}
    for n in names:
        if on:
            os.environ.pop(n, None)
        else:
            os.environ[n] = "0"
    try:
        yield
    finally:
        for n, v in old.items():
            if v is None:
                os.environ.pop(n, None)
            else:
                os.environ[n] = v


def rule_sets() -> tuple[tuple[Any, ...], tuple[Any, ...], tuple[Any, ...], tuple[Any, ...]]:
    """The combined 100- and 1000-rule sets, and the avoid and track seed sets."""
    from rulelang.loading import load_rule_file
    from zeigler.population import initial_population
    from zeigler.robot_schema import robot_schema

    schema = robot_schema()
    avoid = tuple(load_rule_file(REPO / "rules" / "avoid.rule", schema).rules)
    track = tuple(load_rule_file(REPO / "rules" / "track.rule", schema).rules)
    pop = initial_population(avoid + track, schema, 1000, np.random.default_rng(20_261_221))
    return tuple(pop[:100]), tuple(pop), avoid, track


def candidates(
    base: Sequence[Any],
    n: int,
    most: int,
    pool: Sequence[np.random.SeedSequence],
    rng: np.random.Generator,
    *,
    replace: bool,
) -> list[tuple[tuple[Any, ...], tuple[np.random.SeedSequence, ...]]]:
    """``n`` one-rule edits of ``base`` (a rule replaced, or one added), each with 1..most
    problems of ``pool``."""
    from zeigler.population import random_rule, seed_variables
    from zeigler.robot_schema import robot_schema

    schema = robot_schema()
    sensors, actions = seed_variables(base, schema)
    out = []
    for _ in range(n):
        new = random_rule(schema, rng, sensors=sensors, actions=actions)
        new = new.with_strength(round(float(rng.random()), 2))
        rules = list(base)
        if replace:
            rules[int(rng.integers(len(rules)))] = new
        else:
            rules.insert(int(rng.integers(len(rules) + 1)), new)
        k = int(rng.integers(1, most + 1))
        pos = rng.choice(len(pool), size=k, replace=False)
        out.append((tuple(rules), tuple(pool[int(p)] for p in sorted(pos))))
    return out


def same_evaluation(a: Any, b: Any) -> bool:
    """Two evaluations equal in every field (arrays bit for bit)."""

    def eq(x: Any, y: Any) -> bool:
        if x is None or y is None:
            return x is None and y is None
        x, y = np.asarray(x), np.asarray(y)
        return x.shape == y.shape and x.dtype == y.dtype and x.tobytes() == y.tobytes()

    states_eq = (a.states is None and b.states is None) or (
        a.states is not None
        and b.states is not None
        and len(a.states) == len(b.states)
        and all(eq(u, v) for u, v in zip(a.states, b.states, strict=True))
    )
    return bool(
        eq(a.payoff, b.payoff)
        and eq(a.firings, b.firings)
        and eq(a.total, b.total)
        and a.new_rules == b.new_rules
        and a.reintroduced == b.reintroduced
        and eq(a.success, b.success)
        and eq(a.steps, b.steps)
        and states_eq
    )


def timed(fn: Callable[[], list[Any]], repeats: int) -> tuple[float, list[Any]]:
    """Best CPU seconds of ``repeats`` calls and the last call's result."""
    best, out = float("inf"), []
    for _ in range(repeats):
        t0 = _clock()
        out = fn()
        best = min(best, _clock() - t0)
    return best, out


def measure(
    label: str,
    requests: list[Any],
    subset: list[Any],
    repeats: int,
    ref_repeats: int,
) -> dict[str, Any]:
    """Fast and reference robot-steps per CPU-second of one workload; equality checked."""
    from zeigler.task import evaluate_requests

    with kernels(True):
        evaluate_requests(requests)  # worlds drawn, kernels loaded: untimed
        fast_s, evs = timed(lambda: evaluate_requests(requests), repeats)
        fast_sub = evaluate_requests(subset)
    with kernels(False):
        evaluate_requests(subset[:1])
        ref_s, ref_sub = timed(lambda: evaluate_requests(subset), ref_repeats)
    steps = sum(int(e.steps.sum()) for e in evs)
    ref_steps = sum(int(e.steps.sum()) for e in ref_sub)
    equal = all(same_evaluation(a, b) for a, b in zip(fast_sub, ref_sub, strict=True))
    fast = steps / fast_s
    ref = ref_steps / ref_s
    return {
        "workload": label,
        "rule_sets": len(requests),
        "episodes": sum(len(r.seeds) for r in requests),
        "robot_steps": steps,
        "fast_cpu_s": fast_s,
        "fast_per_cpu_s": fast,
        "reference_episodes": sum(len(r.seeds) for r in subset),
        "reference_robot_steps": ref_steps,
        "reference_cpu_s": ref_s,
        "reference_per_cpu_s": ref,
        "ratio_to_reference": fast / ref,
        "equal": equal,
        "covering_rules": sum(len(e.new_rules) for e in evs),
    }


def cold(requests_of: Callable[[int], list[Any]], repeats: int) -> dict[str, Any]:
    """The 100-rule batch on fresh seeds each time: world generation included."""
    from zeigler.task import evaluate_requests

    best, steps = float("inf"), 0
    with kernels(True):
        for k in range(repeats):
            reqs = requests_of(k)
            t0 = _clock()
            evs = evaluate_requests(reqs)
            best = min(best, _clock() - t0)
            steps = sum(int(e.steps.sum()) for e in evs)
    return {"robot_steps": steps, "cpu_s": best, "per_cpu_s": steps / best}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=1000, help="episodes of the 100/1000 batches")
    p.add_argument("--repeats", type=int, default=3, help="timed repeats of the fast path (3)")
    p.add_argument("--ref-repeats", type=int, default=1, help="timed repeats of the reference")
    p.add_argument("--ref-episodes", type=int, default=100, help="reference subset (100)")
    p.add_argument(
        "--only", nargs="*", default=None, help="workloads to run (100 1000 racing species cold)"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)

    from zeigler.robot_task import RobotTask
    from zeigler.task import EvalRequest

    only = set(args.only) if args.only else {"100", "1000", "racing", "species", "cold"}
    r100, r1000, avoid, track = rule_sets()
    tasks = {n: RobotTask(n) for n in ("combined", "avoid", "track")}
    comb = tasks["combined"]
    root = np.random.SeedSequence(20_261_222)
    seeds = tuple(root.spawn(args.episodes))
    sub = seeds[: args.ref_episodes]
    res: dict[str, Any] = {"episodes": args.episodes, "workloads": {}}
    w = res["workloads"]
    for n, rules in (("100", r100), ("1000", r1000)):
        if n in only:
            w[n] = measure(
                n,
                [EvalRequest(comb, rules, rules, seeds)],
                [EvalRequest(comb, rules, rules, sub)],
                args.repeats,
                args.ref_repeats,
            )
    pool = tuple(np.random.SeedSequence(20_261_223).spawn(600))
    if "racing" in only:
        rng = np.random.default_rng(7)
        cands = candidates(r100, 100, 50, pool, rng, replace=True)
        reqs = [EvalRequest(comb, rs, rs, ss, record=True) for rs, ss in cands]
        w["racing"] = measure("racing", reqs, reqs[:10], args.repeats, args.ref_repeats)
    if "species" in only:
        rng = np.random.default_rng(8)
        reqs = []
        for name, base in (("avoid", avoid), ("track", track)):
            for rs, ss in candidates(base, 200, 16, pool, rng, replace=False):
                reqs.append(EvalRequest(tasks[name], rs, rs, ss, record=True))
        sub_reqs = reqs[:20] + reqs[200:220]
        w["species"] = measure("species", reqs, sub_reqs, args.repeats, args.ref_repeats)
    if "cold" in only:

        def fresh(k: int) -> list[Any]:
            s = tuple(np.random.SeedSequence(30_000 + k).spawn(args.episodes))
            return [EvalRequest(comb, r100, r100, s)]

        res["cold_100"] = cold(fresh, args.repeats)

    def fig(name: str, key: str) -> float | None:
        return w[name][key] if name in w else None

    res.update(
        {
            "fast_100_per_cpu_s": fig("100", "fast_per_cpu_s"),
            "fast_1000_per_cpu_s": fig("1000", "fast_per_cpu_s"),
            "reference_100_per_cpu_s": fig("100", "reference_per_cpu_s"),
            "reference_1000_per_cpu_s": fig("1000", "reference_per_cpu_s"),
            "ratio_to_reference": fig("100", "ratio_to_reference"),
            "ratio_to_reference_1000": fig("1000", "ratio_to_reference"),
            "fast_racing_per_cpu_s": fig("racing", "fast_per_cpu_s"),
            "reference_racing_per_cpu_s": fig("racing", "reference_per_cpu_s"),
            "ratio_to_reference_racing": fig("racing", "ratio_to_reference"),
            "fast_species_per_cpu_s": fig("species", "fast_per_cpu_s"),
            "reference_species_per_cpu_s": fig("species", "reference_per_cpu_s"),
            "ratio_to_reference_species": fig("species", "ratio_to_reference"),
            "cold_100_per_cpu_s": res["cold_100"]["per_cpu_s"] if "cold_100" in res else None,
            "equal": all(v["equal"] for v in w.values()),
        }
    )
    if args.json:
        json.dump(res, sys.stdout, indent=2)
        print()
    else:
        for v in w.values():
            print(
                f"{v['workload']:>8}: {v['rule_sets']:4d} rule sets, {v['episodes']:5d} episodes,"
                f" {v['robot_steps']:8d} robot-steps | fast {v['fast_per_cpu_s']:>11,.0f}"
                f" /CPU-s | reference {v['reference_per_cpu_s']:>9,.0f} /CPU-s"
                f" | ratio {v['ratio_to_reference']:5.1f} | equal {v['equal']}"
            )
        if "cold_100" in res:
            print(f"cold 100: {res['cold_100']['per_cpu_s']:,.0f} robot-steps /CPU-s")
    return 0 if res["equal"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
