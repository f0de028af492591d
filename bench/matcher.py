"""Benchmark: the compiled bitset matcher against the plain Python reference.

Workload: the robot schema's shape (14 sensors), random rules of realistic
generality — each rule conditions on a random subset of the sensors (each with
probability ``--p``, at least one) with random intervals of the domain, strengths
in 0..1 — and random states (sonar readings "nothing seen" 30% of the time).
Measured in one run, per rule count:

- reference: ``ReferenceMatcher.winner`` (rules sorted by strength once, first match,
  conditions tested in order), one state at a time;
- batched: ``CompiledMatcher.match_batch`` over batches of ``--batch`` states;
- single: ``CompiledMatcher.winner`` on one state (a dict) at a time;
- the lowest-set-bit step alone, ``np.frexp`` (used) against a de Bruijn table.

The reference's speed depends on how far down the strength order its first
match lies: with ``--p 0.4`` (5.6 conditions a rule) it scans ~60 rules a state,
close to the ~60,000 decisions/s the issue quotes for its workload; with
``--p 0.3`` rules are more general and it stops sooner.

Issue 4 asks, on the 2-core machine: batched >= 1,500,000 decisions/s at 1024
rules, single >= 300,000/s, batched >= 20x the reference, and decisions/s at
16,384 rules no worse than 1/20 of the 1024-rule figure.

    .venv/bin/python bench/matcher.py [--rules 1024 16384] [--json]
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable

import numpy as np

from rulelang.ast import Action, Condition, Rule, Setting
from rulelang.matcher import CompiledMatcher, ReferenceMatcher, lowest_set_bit
from rulelang.schema import Schema
from zeigler.robot_schema import robot_schema


def make_rules(schema: Schema, n: int, p: float, rng: np.random.Generator) -> list[Rule]:
    """``n`` random rules: each sensor conditioned with probability ``p`` (at least one)."""
    rules = []
    for _ in range(n):
        pick = rng.random(len(schema.sensors)) < p
        if not pick.any():
            pick[rng.integers(len(schema.sensors))] = True
        conds = []
        for var, on in zip(schema.sensors, pick, strict=True):
            if on:
                vals = var.domain.values
                i, j = sorted(rng.integers(len(vals), size=2).tolist())
                conds.append(Condition(var.name, vals[i], vals[j]))
        sets = tuple(
            Setting(a.name, int(a.domain.values[rng.integers(len(a.domain.values))]))
            for a in schema.actions
        )
        rules.append(Rule(tuple(conds), (Action(sets),), round(float(rng.random()), 3)))
    return rules


def make_states(schema: Schema, b: int, rng: np.random.Generator) -> np.ndarray:
    cols = []
    for var in schema.sensors:
        vals = np.asarray(var.domain.values, dtype=np.int64)
        col = vals[rng.integers(len(vals), size=b)]
        if var.domain.extra:
            col = np.where(rng.random(b) < 0.3, var.domain.extra[0], col)
        cols.append(col)
    return np.stack(cols, axis=1)


def best_rate(fn: Callable[[], object], n_decisions: int, repeat: int) -> float:
    """Decisions per second of the fastest of ``repeat`` calls of ``fn``."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return n_decisions / best


def bench_lsb(rng: np.random.Generator, b: int, repeat: int) -> dict[str, float]:
    """Index of the isolated lowest bit (``x & -x``) of B words: np.frexp (used) vs de Bruijn."""
    x = rng.integers(1, 2**63, size=b, dtype=np.uint64)
    low = x & (~x + np.uint64(1))
    db = np.uint64(0x03F79D71B4CB0A89)
    table = np.zeros(64, dtype=np.int64)
    with np.errstate(over="ignore"):
        for i in range(64):
            table[int((np.uint64(1 << i) * db) >> np.uint64(58))] = i
    loops = 200

    def frexp() -> np.ndarray:
        return np.frexp(low.astype(np.float64))[1] - 1

    def debruijn() -> np.ndarray:
        with np.errstate(over="ignore"):
            return table[(low * db) >> np.uint64(58)]

    assert np.array_equal(frexp(), debruijn())
    assert np.array_equal(lowest_set_bit(x[:, None]), frexp())
    return {
        "lsb_frexp_words_per_s": round(
            best_rate(lambda: [frexp() for _ in range(loops)], b * loops, repeat)
        ),
        "lsb_debruijn_words_per_s": round(
            best_rate(lambda: [debruijn() for _ in range(loops)], b * loops, repeat)
        ),
    }


def bench_one(
    schema: Schema, n_rules: int, p: float, batch: int, repeat: int, rng: np.random.Generator
) -> dict[str, float]:
    rules = make_rules(schema, n_rules, p, rng)
    t0 = time.perf_counter()
    m = CompiledMatcher(rules, schema)
    build_s = time.perf_counter() - t0
    ref = ReferenceMatcher(rules)
    x = make_states(schema, batch, rng)
    names = schema.sensor_names
    dicts = [dict(zip(names, r, strict=True)) for r in x.tolist()]
    n_ref = min(batch, max(200, 2_000_000 // n_rules))
    ref_dicts = dicts[:n_ref]

    want = [ref.winner(s) for s in ref_dicts]
    got_batch = m.match_batch(x).tolist()
    got_single = [m.winner(s) for s in dicts]
    if got_batch[:n_ref] != want or got_single[:n_ref] != want or got_batch != got_single:
        raise SystemExit("compiled matcher disagrees with the reference")

    ref_rate = best_rate(lambda: [ref.winner(s) for s in ref_dicts], n_ref, repeat)
    batch_rate = best_rate(lambda: m.match_batch(x), batch, repeat * 3)
    single_rate = best_rate(lambda: [m.winner(s) for s in dicts], batch, repeat)
    return {
        "rules": n_rules,
        "mean_conditions": round(float(np.mean([len(r.conditions) for r in rules])), 2),
        "match_rate": round(float(np.mean(np.asarray(got_batch) >= 0)), 3),
        "build_s": round(build_s, 4),
        "reference_per_s": round(ref_rate),
        "batched_per_s": round(batch_rate),
        "single_per_s": round(single_rate),
        "batched_vs_reference": round(batch_rate / ref_rate, 1),
        "single_vs_reference": round(single_rate / ref_rate, 1),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rules", type=int, nargs="+", default=[1024, 16384])
    ap.add_argument("--p", type=float, default=0.4, help="chance a rule conditions on a sensor")
    ap.add_argument("--batch", type=int, default=1000, help="states per batched call")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)
    schema = robot_schema()
    results = [bench_one(schema, n, a.p, a.batch, a.repeat, rng) for n in a.rules]
    out: dict[str, object] = {"sensors": len(schema.sensors), "batch": a.batch, "runs": results}
    if len(results) > 1:
        base = results[0]
        for r in results[1:]:
            r["batched_vs_first"] = round(r["batched_per_s"] / base["batched_per_s"], 4)
            r["single_vs_first"] = round(r["single_per_s"] / base["single_per_s"], 4)
    out.update(bench_lsb(rng, a.batch, a.repeat))
    if a.json:
        print(json.dumps(out))
        return
    print(f"workload: {len(schema.sensors)} sensors, p={a.p}, batches of {a.batch} states")
    for r in results:
        print(
            f"{r['rules']:>6} rules ({r['mean_conditions']} conditions/rule, "
            f"{r['match_rate']:.0%} of states matched, build {r['build_s'] * 1e3:.0f} ms)"
        )
        print(f"    reference {r['reference_per_s']:>12,} decisions/s   1.0x")
        print(f"    batched   {r['batched_per_s']:>12,} decisions/s   {r['batched_vs_reference']}x")
        print(f"    single    {r['single_per_s']:>12,} decisions/s   {r['single_vs_reference']}x")
        if "batched_vs_first" in r:
            print(
                f"    vs {results[0]['rules']} rules: batched x{r['batched_vs_first']}, "
                f"single x{r['single_vs_first']}"
            )
    print(
        f"lowest set bit: frexp {out['lsb_frexp_words_per_s']:,} words/s, "
        f"de Bruijn {out['lsb_debruijn_words_per_s']:,} words/s"
    )


if __name__ == "__main__":
    main()
