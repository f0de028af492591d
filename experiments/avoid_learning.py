"""Learning on the ``avoid`` task: best-so-far curve and held-out comparison.

Evolves the ``rules/avoid.rule`` species for G generations per run seed, then
runs the evolved set, its seed set, a random rule set of the same size and the
hand-written reactive controller on the same held-out maps (``--task`` and
``--seed-file`` measure another species the same way) (docs/design.md D10: never a
training score). Prints each figure also as a ratio to the reactive controller
measured in the same run.

    .venv/bin/python experiments/avoid_learning.py [--seeds 3 4 5] [--generations 50]
        [--config '{"problem_space_size": 16}'] [--payoff progress|spec] [--json]
        [--seed-file rules/track.rule --task track]

``--payoff progress`` (default) trains with the simulator's distance shaping
(``SimConfig.distance_shaping``: a failed episode's payoff is scaled by the share
of D9's minimum distance reached); ``spec`` trains on the docs/design.md §4 payoff. Held-out
figures always use the SPEC payoff.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from robotsim.batch import run_episodes
from robotsim.config import SimConfig
from robotsim.controllers import ReactiveController
from rulelang.ast import Rule
from rulelang.parser import parse_file
from zeigler.config import ZeiglerConfig
from zeigler.evolve import Zeigler
from zeigler.population import random_rule, seed_variables
from zeigler.robot_task import RobotTask

ROOT = Path(__file__).resolve().parents[1]
HELD_OUT_ENTROPY = 987654321


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed-file", default=str(ROOT / "rules" / "avoid.rule"))
    ap.add_argument("--seeds", type=int, nargs="+", default=[3, 4, 5, 6])
    ap.add_argument("--generations", type=int, default=50)
    ap.add_argument("--held-out", type=int, default=200)
    ap.add_argument("--config", default="{}", help="ZeiglerConfig fields as JSON")
    ap.add_argument("--payoff", default="progress", choices=["spec", "progress"])
    ap.add_argument(
        "--task", default="avoid", choices=["avoid", "track", "combined"], help="default: avoid"
    )
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()

    shaped = SimConfig(distance_shaping=a.payoff == "progress")
    train = RobotTask(a.task, sim_config=shaped)
    spec = RobotTask(a.task, sim_config=SimConfig(distance_shaping=False))
    seed = parse_file(a.seed_file, train.schema)
    # the dissertation's loop (this script drives `Zeigler`), unless --config names another
    cfg = ZeiglerConfig.from_json({"model": "modified", **json.loads(a.config)})
    held = np.random.SeedSequence(HELD_OUT_ENTROPY).spawn(a.held_out)

    def evaluate(rules: Sequence[Rule]) -> tuple[float, float]:
        ev = spec.evaluate(rules, seed.rules, held)
        assert ev.success is not None
        return float(ev.credit.mean()), float(ev.success.mean())

    react = run_episodes(a.task, ReactiveController(), held, spec.sim_config)
    reactive = (float(100 * react.payoff.mean()), float(react.success.mean()))
    seeded = evaluate(seed.rules)
    runs = []
    for s in a.seeds:
        t0 = time.perf_counter()
        z = Zeigler(seed.header.species or "avoider", seed, train, cfg, np.random.SeedSequence(s))
        curve = [z.step().best_cr for _ in range(a.generations)]
        secs = time.perf_counter() - t0
        rng = np.random.default_rng(s)
        sens, acts = seed_variables(seed.rules, spec.schema)
        randoms = [random_rule(spec.schema, rng, sensors=sens, actions=acts) for _ in z.best.rules]
        runs.append(
            {
                "seed": s,
                "first_best_cr": curve[0],
                "final_best_cr": curve[-1],
                "curve": curve,
                "size": len(z.best.rules),
                "evolved": evaluate(z.best.rules),
                "random": evaluate(randoms),
                "seconds": secs,
            }
        )
    out = {
        "config": cfg.to_json(),
        "payoff": a.payoff,
        "generations": a.generations,
        "held_out": a.held_out,
        "reactive": reactive,
        "seed_set": seeded,
        "runs": runs,
        "mean_evolved_cr": float(np.mean([r["evolved"][0] for r in runs])),
        "mean_evolved_success": float(np.mean([r["evolved"][1] for r in runs])),
    }
    if a.json:
        print(json.dumps(out))
        return
    rc, rs = reactive
    print(f"held-out maps: {a.held_out}; CR on the SPEC payoff scale, success rate; x = / reactive")
    print(f"reactive     CR {rc:6.1f} success {rs:5.3f}")
    print(f"seed set     CR {seeded[0]:6.1f} ({seeded[0] / rc:4.2f}x) success {seeded[1]:5.3f}")
    for r in runs:
        ec, es = r["evolved"]
        nc, _ = r["random"]
        print(
            f"run seed {r['seed']:3d}: best-so-far {r['first_best_cr']:5.1f} -> "
            f"{r['final_best_cr']:5.1f} (training, {a.payoff} payoff); held-out evolved CR "
            f"{ec:5.1f} ({ec / rc:4.2f}x) success {es:5.3f}; random set of {r['size']} CR "
            f"{nc:5.1f} ({nc / rc:4.2f}x); {r['seconds']:.0f} s"
        )
    print(
        f"mean evolved CR {out['mean_evolved_cr']:.1f} ({out['mean_evolved_cr'] / rc:.2f}x), "
        f"success {out['mean_evolved_success']:.3f}"
    )


if __name__ == "__main__":
    main()
