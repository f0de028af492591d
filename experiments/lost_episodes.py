"""Why the object was lost: the lost episodes of rule files acting jointly (or the reactive
baseline) on held-out combined-task maps, sorted by what the robot was doing.

Usage::

    .venv/bin/python experiments/lost_episodes.py rules/avoid.rule rules/track.rule \\
        [--maps 1000] [--seed 5]
    .venv/bin/python experiments/lost_episodes.py --baseline reactive

The controller is the one ``zeigler run`` builds (several files merged by fitness, one
file through the engine with R0 = itself), on ``zeigler run``'s held-out maps. A lost
episode, looked at on its last step, is:

- ``stopped against an obstacle``: the object farther than 150, the robot at speed 0
  with the middle sonar cell (``asonar_4``) at 30 or nearer;
- ``close, speeding up``: the object within 40 and the robot faster than 4 steps before;
- ``close, approaching``: the object within 40 and moving toward the robot (the cosine
  of its heading and the direction to the robot above 0.3), not speeding up;
- ``close, other`` and ``other``: the rest.

These are the figures of docs/fidelity.md, "Coevolution: a tracker that slows beside the object".
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from typing import Any

import numpy as np

from robotsim.batch import run_episodes
from robotsim.config import SimConfig
from robotsim.observation import observation_layout
from robotsim.tasks import Failure


def controller(files: list[str], baseline: str | None, sim: SimConfig) -> Any:
    """The controller ``zeigler run FILES --task combined`` (or ``--baseline``) uses
    (``zeigler.heldout.controller_for``, the files merged with merge seed 1)."""
    from zeigler.heldout import controller_for, load_rule_files
    from zeigler.robot_schema import robot_schema

    loaded = load_rule_files(files, robot_schema(sim)) if files else []
    return controller_for(loaded, baseline, "combined", sim, 1)[0]


#: The middle sonar cell's column.
_FRONT = observation_layout(SimConfig()).names.index("asonar_4")


def classify(tr: Any, i: int) -> str:
    """The class of lost episode ``i`` (see the module docstring)."""
    e = int(tr.end_step[i])
    robot, obj = tr.robot[i, e], tr.object[i, e]
    dist = float(np.hypot(*(obj - robot)))
    if dist > 150:
        front = int(tr.obs[i, e, _FRONT])
        return "stopped against an obstacle" if tr.speed[i, e] == 0 and front <= 30 else "other"
    if dist >= 40:
        return "other"
    if tr.speed[i, e] > tr.speed[i, max(0, e - 4)]:
        return "close, speeding up"
    heading = obj - tr.object[i, max(0, e - 1)]
    to_robot = robot - obj
    cos = float(heading @ to_robot) / (np.linalg.norm(heading) * np.linalg.norm(to_robot) + 1e-9)
    return "close, approaching" if cos > 0.3 else "close, other"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("rules", nargs="*", help="rule files, run jointly")
    p.add_argument("--baseline", choices=["reactive"])
    p.add_argument("--maps", type=int, default=200)
    p.add_argument("--seed", type=int, default=1, help="seed of the held-out maps")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    if bool(args.rules) == bool(args.baseline):
        p.error("give rule files or --baseline reactive")
    from zeigler.coevolve import held_out_seeds

    sim = SimConfig()
    ctl = controller(args.rules, args.baseline, sim)
    res = run_episodes("combined", ctl, held_out_seeds(args.seed, args.maps), sim, record=True)
    assert res.trajectories is not None
    lost = np.flatnonzero(res.failure == Failure.LOST)
    classes = Counter(classify(res.trajectories, int(i)) for i in lost)
    out = {
        "maps": args.maps,
        "seed": args.seed,
        "success_rate": res.success_rate,
        "failures": {
            f.name.lower(): int(np.sum(res.failure == f)) for f in Failure if f is not Failure.NONE
        },
        "lost_by_class": dict(classes.most_common()),
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(f"success {100 * res.success_rate:.1f}% on {args.maps} maps (seed {args.seed})")
        print("failures: " + ", ".join(f"{k} {v}" for k, v in out["failures"].items()))
        for name, n in classes.most_common():
            print(f"  lost, {name}: {n}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
