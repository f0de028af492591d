"""Benchmark: parsing rule text into a validated AST, against bare Lark on the same text.

Prints rules/s for ``rulelang.parse(text, schema=robot_schema())`` (syntax,
AST building and validation) and for ``Lark.parse`` of the same grammar with
Lark's basic lexer building a bare parse tree, and the ratio of their times
(the target: at least 4,000 rules/s and a ratio of at most 1.5). The same
bare parse with our lexer is shown too. Times are CPU time of this process
(``time.process_time``), best of ``--repeat``: the machine is shared.

    .venv/bin/python bench/parse.py [--rules N] [--repeat R] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from rulelang.ast import Action, Condition, Rule, RuleSet, Setting
from rulelang.parser import bare_lark, parse
from rulelang.printer import format_rule_set
from zeigler.robot_schema import robot_schema


def make_text(n_rules: int, seed: int) -> str:
    """A rule file like an evolved one: every rule gives all 11 sensors a value (section 4.4.1)."""
    rng = np.random.default_rng(seed)
    schema = robot_schema()
    sensors = [v for v in schema.sensors if v.name not in ("last_turn", "time", "steps")]
    rules = []
    for _ in range(n_rules):
        conds = []
        for var in sensors:
            vals = var.domain.values
            lo = int(vals[rng.integers(len(vals))])
            hi = lo if rng.random() < 0.7 else int(max(lo, vals[rng.integers(len(vals))]))
            conds.append(Condition(var.name, lo, hi))
        sets = tuple(
            Setting(v.name, int(v.domain.values[rng.integers(len(v.domain.values))]))
            for v in schema.actions
        )
        rules.append(Rule(tuple(conds), (Action(sets),), float(rng.random())))
    return format_rule_set(RuleSet(tuple(rules)))


def best_of(fn: object, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        fn()  # type: ignore[operator]
        best = min(best, time.process_time() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rules", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    a = ap.parse_args()
    text = make_text(a.rules, a.seed)
    schema = robot_schema()
    bare = bare_lark()
    bare_fast = bare_lark(fast_lexer=True)
    parse(text, schema=schema)  # build the parser once, outside the timing
    t_bare = best_of(lambda: bare.parse(text, start="start"), a.repeat)
    t_bare_fast = best_of(lambda: bare_fast.parse(text, start="start"), a.repeat)
    t_ours = best_of(lambda: parse(text, schema=schema), a.repeat)
    t_syntax = best_of(lambda: parse(text), a.repeat)
    out = {
        "rules": a.rules,
        "chars": len(text),
        "bare_lark_s": round(t_bare, 4),
        "parse_validate_s": round(t_ours, 4),
        "parse_no_schema_s": round(t_syntax, 4),
        "rules_per_s": round(a.rules / t_ours),
        "bare_lark_rules_per_s": round(a.rules / t_bare),
        "ratio_vs_bare_lark": round(t_ours / t_bare, 3),
        "ratio_no_schema_vs_bare_lark": round(t_syntax / t_bare, 3),
        "bare_lark_fast_lexer_s": round(t_bare_fast, 4),
        "ratio_vs_bare_lark_fast_lexer": round(t_ours / t_bare_fast, 3),
    }
    if a.json:
        print(json.dumps(out))
        return
    print(f"{a.rules} rules, {len(text)} characters, best of {a.repeat}")
    print(
        f"  bare Lark.parse (tree)     {t_bare:8.4f} s  {out['bare_lark_rules_per_s']:>8} rules/s"
    )
    print(f"  bare Lark, our lexer       {t_bare_fast:8.4f} s")
    print(f"  parse + validate           {t_ours:8.4f} s  {out['rules_per_s']:>8} rules/s")
    print(f"  parse (no schema)          {t_syntax:8.4f} s")
    print(f"  ratio parse+validate / bare Lark: {out['ratio_vs_bare_lark']:.3f} (target <= 1.5)")
    print(f"  ratio parse+validate / bare Lark with our lexer: {t_ours / t_bare_fast:.3f}")


if __name__ == "__main__":
    main()
