"""The main job's coevolution with a ZeiglerConfig change, scored on held-out combined maps.

Usage::

    .venv/bin/python experiments/coevolution_variant.py --seeds 1 2 3 4 5 6 7 8 \\
        [--config '{"initial_space": "seed"}'] [--coevolution '{"remerge": "every"}'] \\
        [--seed-files rules/avoid.rule rules/track.rule] [--generations 100] [--maps 200] \\
        [--maps-seed 1] [--json] [--trace] [--keep DIR]

For each run seed: ``Coevolution`` as ``zeigler evolve rules/avoid.rule rules/track.rule``
builds it (every instance with ``coevolution_zeigler_config()`` and the changed
configuration), ``--generations`` steps and the pending collaboration generation,
then its ``collaboration.rule`` text — as the run directory would hold it — scored
with ``zeigler run FILE --task combined --maps N --seed S`` (held-out maps, docs/design.md
D10; ``--maps-seed`` is S). With ``--config '{}'`` the figures are the main job's
(docs/results.md: ``--generations 30 --maps 1000 --maps-seed 5``). A ``"racing"`` entry of
``--config`` changes fields of ``RacingConfig`` (e.g. ``'{"racing": {"repairs": 0}}'``);
``--coevolution`` changes the coevolution's, e.g. the collaboration's confirmation z
(``'{"collaboration_confirm_z": 2.0}'``, docs/design.md §8.6); ``--collaboration-racing``
changes the collaboration's ``RacingConfig`` alone (``'{"entrants": 48}'``). Prints the
success per seed, their mean, and as references measured in the same run the
reactive baseline's success on the same maps and the seed files' acting jointly
(the fitter on the combined task first, as the merge orders them).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
SEED_FILES = (REPO / "rules" / "avoid.rule", REPO / "rules" / "track.rule")


def held_out(args: list[str], maps: int, seed: int = 1) -> dict[str, Any]:
    """``zeigler run ARGS --task combined --maps N --seed S --json`` as a dict."""
    cmd = [sys.executable, "-m", "zeigler", "run", *args, "--task", "combined"]
    out = subprocess.run(
        [*cmd, "--maps", str(maps), "--seed", str(seed), "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    result: dict[str, Any] = json.loads(out.stdout)
    return result


def collaboration_text(
    seed: int,
    generations: int,
    changes: dict[str, Any],
    coevolution: dict[str, Any] | None = None,
    seed_files: tuple[Path, ...] = SEED_FILES,
    trace: bool = False,
    collaboration_racing: dict[str, Any] | None = None,
) -> str:
    """The collaboration rule file of one run with the changed configuration
    (``collaboration_racing``: fields of the collaboration's ``RacingConfig`` alone);
    ``trace`` prints each generation's modes, CRs and acceptances to stderr."""
    from robotsim.config import SimConfig
    from zeigler.coevolve import (
        Coevolution,
        CoevolutionConfig,
        RobotStateCollector,
        coevolution_zeigler_config,
        rule_file_text,
    )
    from zeigler.robot_schema import robot_schema
    from zeigler.robot_task import RobotTask
    from zeigler.species import COLLABORATION, load_species

    sim = SimConfig()
    species = load_species([str(p) for p in seed_files], robot_schema(sim))
    tasks = {t: RobotTask(t, sim) for t in sorted({s.task for s in species} | {"combined"})}
    base = coevolution_zeigler_config()
    racing = changes.get("racing", {})
    other = {k: v for k, v in changes.items() if k != "racing"}
    zcfg = base.replace(racing=dataclasses.replace(base.racing, **racing), **other)
    ccfg = CoevolutionConfig(**(coevolution or {}))
    own = dict(collaboration_racing or {})

    class Variant(Coevolution):
        def collaboration_config(self) -> Any:
            c = super().collaboration_config()
            return c.replace(racing=dataclasses.replace(c.racing, **own)) if own else c

    co = Variant(species, tasks, zcfg, ccfg, seed, RobotStateCollector(sim))
    for _ in range(generations):
        rep = co.step()
        if trace:
            parts = [(n, r) for n, r in rep.species]
            if rep.collaboration is not None:
                parts.append((COLLABORATION, rep.collaboration))
            cells = (
                f"{n} {r.mode[0]} cr {r.cr:5.1f} best {r.best_cr:5.1f}{'*' if r.accepted else ' '}"
                for n, r in parts
            )
            merge = " | merge" if rep.merge is not None else ""
            line = f"seed {seed} gen {rep.generation:3d}: " + " | ".join(cells) + merge
            print(line, file=sys.stderr)
    co.finish()
    assert co.collaboration is not None
    return rule_file_text(COLLABORATION, co.collaboration, provenance=co.provenance)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    p.add_argument("--config", default="{}", help="ZeiglerConfig fields as JSON")
    p.add_argument("--coevolution", default="{}", help="CoevolutionConfig fields as JSON")
    p.add_argument(
        "--collaboration-racing",
        default="{}",
        help="fields of the collaboration's RacingConfig alone, as JSON",
    )
    p.add_argument("--seed-files", nargs="+", type=Path, default=list(SEED_FILES))
    p.add_argument("--generations", type=int, default=100)
    p.add_argument("--maps", type=int, default=200)
    p.add_argument("--maps-seed", type=int, default=1, help="seed of the held-out maps")
    p.add_argument("--json", action="store_true")
    p.add_argument("--keep", type=Path, help="also write each collaboration-SEED.rule here")
    p.add_argument(
        "--trace", action="store_true", help="per generation: mode, CR, best-so-far (* accepted)"
    )
    args = p.parse_args(argv)
    changes = json.loads(args.config)
    coevolution = json.loads(args.coevolution)
    seed_files = tuple(args.seed_files)
    runs = []
    with tempfile.TemporaryDirectory(prefix="coevolution-variant-") as tmp:
        for seed in args.seeds:
            path = Path(tmp) / f"collaboration-{seed}.rule"
            text = collaboration_text(
                seed,
                args.generations,
                changes,
                coevolution,
                seed_files,
                args.trace,
                json.loads(args.collaboration_racing),
            )
            path.write_text(text, encoding="utf-8")
            if args.keep:
                args.keep.mkdir(parents=True, exist_ok=True)
                (args.keep / path.name).write_text(text, encoding="utf-8")
            res = held_out([str(path)], args.maps, args.maps_seed)
            runs.append({"seed": seed, "success_rate": res["success_rate"]})
    reactive = held_out(["--baseline", "reactive"], args.maps, args.maps_seed)["success_rate"]
    # the seed files acting jointly, merged as a run merges them (the fitter decides)
    jointly = held_out([str(f) for f in seed_files], args.maps, args.maps_seed)["success_rate"]
    mean = sum(r["success_rate"] for r in runs) / len(runs)
    out = {
        "config": changes,
        "coevolution": coevolution,
        "seed_files": [str(f) for f in seed_files],
        "runs": runs,
        "mean_success": mean,
        "reactive_success": reactive,
        "seed_files_success": jointly,
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for r in runs:
            print(f"run seed {r['seed']}: collaboration {100 * r['success_rate']:.1f}%")
        print(
            f"mean {100 * mean:.1f}% over {len(runs)} runs; reactive baseline "
            f"{100 * reactive:.1f}% ({100 * mean / max(reactive, 1e-9):.0f}% of it); "
            f"seed files jointly {100 * jointly:.1f}%; better than them in "
            f"{sum(r['success_rate'] > jointly for r in runs)} of {len(runs)}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
