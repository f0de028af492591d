"""`zeigler compare`: two controllers on the same held-out maps, with McNemar's exact test.

Each side is a rule file or run directory, several rule files joined by ``+`` (run as a
collaboration, as ``zeigler run FILE FILE`` runs them), or ``baseline:reactive`` /
``baseline:random``. Both run on the same ``--maps`` maps of ``--seed``
(``zeigler.coevolve.held_out_seeds``); the report gives both success rates with 95%
intervals, the maps only one of them solves, the exact McNemar p-value, and the
difference of the rates with a 95% interval.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from rulelang.errors import ZeiglerError
from zeigler.cli._args import add_held_out_arguments, task_of

HELP = "run two rule sets (or one and a baseline) on the same held-out maps and test the difference"

DEFAULT_MAPS = 1000
DEFAULT_SEED = 1
_BASELINE = "baseline:"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("a", metavar="A", help="rule file, run directory, F1+F2, or baseline:NAME")
    parser.add_argument("b", metavar="B", help="the same, for the other side")
    add_held_out_arguments(
        parser,
        task_help="the task (default: A's `task` header; a collaboration: combined)",
        default_maps=DEFAULT_MAPS,
        default_seed=DEFAULT_SEED,
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def _side(spec: str, schema: Any) -> tuple[list[tuple[str, Any]], str | None]:
    from zeigler.heldout import BASELINES, load_rule_files

    if spec.startswith(_BASELINE):
        name = spec[len(_BASELINE) :]
        if name not in BASELINES:
            raise ZeiglerError(
                f"unknown baseline {name!r}; expected "
                + " or ".join(f"{_BASELINE}{b}" for b in BASELINES)
            )
        return [], name
    return load_rule_files([p for p in spec.split("+") if p], schema), None


def run(args: argparse.Namespace) -> int:
    from robotsim.config import SimConfig
    from zeigler.heldout import compare, run_held_out
    from zeigler.robot_schema import robot_schema

    sim = SimConfig()
    schema = robot_schema(sim)
    (fa, ba), (fb, bb) = _side(args.a, schema), _side(args.b, schema)
    task = task_of(args.task, [fa, fb], "compare on")
    a = run_held_out(fa, ba, task, args.maps, args.seed, sim)
    b = run_held_out(fb, bb, task, args.maps, args.seed, sim)
    c = compare(a, b)
    if args.json:
        print(json.dumps(c.to_json(), sort_keys=True))
        return 0
    maps = f"{c.a.maps} held-out map{'s' if c.a.maps != 1 else ''}"
    print(f"task {task}, {maps} (seed {args.seed}):")
    for tag, h in (("A", a), ("B", b)):
        lo, hi = h.interval()
        ci = f"95% CI {100 * lo:.1f}-{100 * hi:.1f}%"
        print(f"  {tag} {h.label}: success {100 * h.rate:.1f}% ({ci})")
    print(
        f"  maps only A solves: {c.only_a}; only B solves: {c.only_b}; "
        f"exact McNemar p = {c.p_value:.3g}"
    )
    print(
        f"  A - B: {100 * c.diff:+.1f} points (95% CI {100 * c.diff_low:+.1f} to "
        f"{100 * c.diff_high:+.1f})"
    )
    return 0
