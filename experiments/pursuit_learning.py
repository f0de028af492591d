"""Learning on the pursuit task from an empty seed: held-out CR per run seed.

The setting of ``tests/zeigler/test_evolve.py::test_pursuit_learns_quickly`` (a small
Zeigler configuration, 20 problems a generation, 40-problem re-tests, 41 generations)
for many run seeds, scored on 200 held-out problems against the task's optimal rule
set measured in the same run (the reference). Used for the firing-order decision in
docs/fidelity.md ("First population"): the figures of the alternative orders came
from editing ``zeigler.evolve._firing_key`` and running this again.

    .venv/bin/python experiments/pursuit_learning.py [--seeds 10 .. 61] [--generations 41] [--json]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from rulelang.ast import RuleSet
from zeigler.config import ZeiglerConfig
from zeigler.evolve import Zeigler
from zeigler.task import PursuitTask

#: the unit test's configuration (tests/zeigler/test_evolve.py: SMALL, problems 20)
CONFIG = ZeiglerConfig(
    model="modified",
    max_population=120,
    problem_space_size=12,
    p_best=12,
    p_random=12,
    problems=20,
    retest_problems=40,
)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=list(range(10, 62)))
    p.add_argument("--generations", type=int, default=41)
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    task = PursuitTask()
    held = np.random.SeedSequence(99).spawn(200)
    reference = float(task.evaluate(task.optimal_rules(), (), held).credit.mean())
    runs = []
    for s in a.seeds:
        z = Zeigler("p", RuleSet(()), task, CONFIG, np.random.SeedSequence(s))
        for _ in range(a.generations):
            z.step()
        runs.append({"seed": s, "cr": float(task.evaluate(z.best.rules, (), held).credit.mean())})
    mean = float(np.mean([r["cr"] for r in runs]))
    if a.json:
        print(json.dumps({"runs": runs, "mean_cr": mean, "optimal_cr": reference}, indent=2))
    else:
        for r in runs:
            print(f"run seed {r['seed']}: held-out CR {r['cr']:.1f}")
        print(
            f"mean held-out CR {mean:.1f} over {len(runs)} runs; optimal rule set "
            f"{reference:.1f} ({mean / max(reference, 1e-9):.2f}x)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
