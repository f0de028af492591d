"""Run one species in a run directory, checkpointing after every generation.

``run_species`` creates the run directory or resumes it from its checkpoint;
the outputs after N generations are byte-identical whether the run was
interrupted (even by SIGKILL) or not. ``python -m zeigler.driver`` is a small
command line over it (used by the kill-and-resume test; ``zeigler evolve`` is
the user-facing command).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rulelang.ast import RuleSet
from rulelang.errors import ZeiglerError
from zeigler import jsonload
from zeigler.config import ZeiglerConfig
from zeigler.evolve import Zeigler
from zeigler.rundir import RunDirectory
from zeigler.task import PursuitTask, Task

__all__ = ["best_rule_text", "main", "run_species"]

DRIVER_FORMAT = "zeigler-driver/1"
_COMMAND = "python -m zeigler.driver"


def best_rule_text(z: Zeigler) -> str:
    """The best-so-far set as a rule file, each rule with its master statistics as comments."""
    from rulelang.printer import format_rule_set

    comments: dict[int, list[str]] = {}
    for k, rid in enumerate(z.history.best.rule_ids if z.history.best else ()):
        if rid in z.master:
            e = z.master.get(rid)
            rating = "none" if e.rating is None else f"{e.rating:.3f}"
            comments[k] = [
                f"id {rid} created {e.created} ({e.origin}) rating {rating} "
                f"selected {e.selected} fired {e.fired}"
            ]
        else:
            comments[k] = [f"id {rid} (weeded since)"]
    return format_rule_set(z.best, comments=comments)


def _load_seed(seed: str | Path | RuleSet, task: Task) -> RuleSet:
    if isinstance(seed, RuleSet):
        return seed
    from rulelang.parser import parse_file

    return parse_file(seed, task.schema)


def run_species(
    run_dir: str | Path,
    seed_file_or_ruleset: str | Path | RuleSet,
    task: Task,
    config: ZeiglerConfig,
    seed: int,
    generations: int,
) -> Zeigler:
    """Create or resume ``run_dir`` and evolve one species up to ``generations`` generations.

    After each generation the state (species, report lines) is checkpointed
    atomically and ``best.rule`` rewritten. On resume the saved configuration
    and seed must equal the ones given.
    """
    meta = {
        "driver": DRIVER_FORMAT,
        "task": task.name,
        "seed": int(seed),
        "zeigler": config.to_json(),
    }
    rd = RunDirectory(run_dir)
    if rd.exists():
        rd = RunDirectory.open(run_dir, writer=_COMMAND)
    else:
        rd = RunDirectory.create(run_dir, meta, command=_COMMAND)
    try:
        if rd.config != meta:
            raise ZeiglerError(f"{rd.run_file}: the run was started with another configuration")
        lines: list[dict[str, Any]]
        if rd.has_checkpoint():
            state = rd.load_checkpoint()
            z = Zeigler.from_state_dict(state["species"], task)
            lines = list(state["history_lines"])
        else:
            rs = _load_seed(seed_file_or_ruleset, task)
            z = Zeigler(task.name, rs, task, config, np.random.SeedSequence(int(seed)))
            lines = []
        while z.generation < generations:
            report = z.step()
            lines.append(report.to_json())
            rd.save_checkpoint({"species": z.state_dict(), "history_lines": lines})
            rd.write_rule_file("best.rule", best_rule_text(z))
    finally:
        rd.close()
    return z


def _task(name: str) -> Task:
    if name == "pursuit":
        return PursuitTask()
    from zeigler.robot_task import RobotTask

    return RobotTask(name)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m zeigler.driver RUN_DIR --task T --seed N --generations G [--config JSON]``."""
    ap = argparse.ArgumentParser(prog="python -m zeigler.driver", description=__doc__)
    ap.add_argument("run_dir")
    ap.add_argument("--task", default="pursuit", help="pursuit | avoid | track | combined")
    ap.add_argument("--seed-file", default=None, help="rule file seeding the species")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--generations", type=int, default=10)
    ap.add_argument("--config", default="{}", help="ZeiglerConfig fields as a JSON object")
    args = ap.parse_args(argv)
    try:
        task = _task(args.task)
        config = ZeiglerConfig.from_json(jsonload.loads(args.config, source="--config"))
        seed: str | RuleSet = args.seed_file if args.seed_file else RuleSet(())
        run_species(args.run_dir, seed, task, config, args.seed, args.generations)
    except ZeiglerError as e:
        print(e.format(), file=sys.stderr)
        return e.exit_code
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
