"""Held-out evaluation: controllers from rule files or baselines on maps no run trains on,
with the statistics a comparison needs (docs/usage.md, "zeigler run", "zeigler compare").

Maps come from :func:`zeigler.coevolve.held_out_seeds`. One rule file runs through the
inference engine with R0 = the file itself; several run together as a collaboration
(merged as ``zeigler evolve`` merges its species, the fitter file deciding
contradictions, its fitness measured on :data:`MERGE_FITNESS_MAPS` other combined maps).
Two controllers on the same maps are compared by the maps only one of them solves: the
exact McNemar test (a two-sided binomial test on those discordant maps).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rulelang.ast import RuleSet
from rulelang.errors import ZeiglerError

__all__ = [
    "BASELINES",
    "MERGE_FITNESS_MAPS",
    "Comparison",
    "HeldOut",
    "compare",
    "controller_for",
    "load_rule_files",
    "mcnemar_exact",
    "merge_fitness",
    "resolve_rule_path",
    "run_held_out",
    "wilson_interval",
]

#: Maps each of several rule files runs alone on to measure its fitness in the merge.
MERGE_FITNESS_MAPS = 50
#: The simulator's baseline controllers, by name.
BASELINES = ("reactive", "random")


#: An interval end this close to 0 or 1 is rounding error of the formula, not information.
_SNAP = 1e-12


def _proportion(x: float) -> float:
    """``x`` clamped to [0, 1], snapped to 0 or 1 within ``_SNAP``, 12 significant digits."""
    if x <= _SNAP:
        return 0.0
    if x >= 1.0 - _SNAP:
        return 1.0
    return float(f"{x:.12g}")


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95% by default), within [0, 1].

    All successes give exactly 1.0 as the upper end, none exactly 0.0 as the lower.
    """
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return _proportion(centre - half), _proportion(centre + half)


def resolve_rule_path(path: Path) -> Path:
    """A rule file, or the rule file a run directory stands for (its
    ``collaboration.rule``, or its only rule file; never a symbolic link out of it:
    ``RunDirectory.member``)."""
    from zeigler.rundir import RunDirectory

    if not path.is_dir():
        return path
    rd = RunDirectory(path)
    collab = rd.member("collaboration.rule")
    if collab.is_file():
        return collab
    rules = sorted(p for p in path.glob("*.rule"))
    if len(rules) == 1:
        return rd.member(rules[0].name)
    raise ZeiglerError(
        f"{path}: a directory without collaboration.rule; name the rule file(s) to run"
    )


def load_rule_files(paths: Sequence[str], schema: Any) -> list[tuple[str, RuleSet]]:
    """Read and parse rule files (run directories resolved); errors say which file.

    The files drive the robot, so they are checked against ``schema`` itself: a
    declared sensor or action the robot does not have is an error at its line
    (``zeigler.species.parse_robot_source``).
    """
    from rulelang.parser import read_text
    from zeigler.species import parse_robot_source

    out = []
    for p in paths:
        path = resolve_rule_path(Path(p))
        out.append((str(path), parse_robot_source(read_text(path), str(path), schema)))
    return out


def mcnemar_exact(only_a: int, only_b: int) -> float:
    """Two-sided exact McNemar p-value: the probability, if both controllers were alike,
    of a split of the ``only_a + only_b`` discordant maps at least this uneven."""
    n = only_a + only_b
    if n == 0:
        return 1.0
    k = min(only_a, only_b)
    # P(X <= k) for X ~ Binomial(n, 1/2), doubled; exact with integers
    tail = sum(math.comb(n, i) for i in range(k + 1))
    return min(1.0, 2.0 * tail / 2**n)


def merge_fitness(rule_sets: Sequence[RuleSet], sim: Any, seed: int) -> list[float]:
    """Each rule set's fitness in a merge, as ``zeigler evolve`` measures its
    representatives (:func:`zeigler.coevolve.alone_fitness` on the combined task).

    The maps are ``SeedSequence(seed, spawn_key=(MERGE_KEY, 0))``'s children: merge
    problems no run uses (its merges are those of generations 1 and on) and apart from
    the held-out maps, so the choice of who decides is not made on the maps scored.
    """
    from zeigler.coevolve import MERGE_KEY, alone_fitness
    from zeigler.robot_task import RobotTask

    seeds = np.random.SeedSequence(seed, spawn_key=(MERGE_KEY, 0)).spawn(MERGE_FITNESS_MAPS)
    return alone_fitness(RobotTask("combined", sim), [rs.rules for rs in rule_sets], seeds)


@dataclass(frozen=True, slots=True)
class HeldOut:
    """One controller's outcome on each held-out map."""

    label: str
    task: str
    seed: int
    success: np.ndarray  # (maps,) bool
    payoff: np.ndarray  # (maps,)
    failure: np.ndarray  # (maps,) robotsim.tasks.Failure codes
    merge: dict[str, float] | None = None

    @property
    def maps(self) -> int:
        return int(self.success.size)

    @property
    def rate(self) -> float:
        return float(self.success.mean()) if self.maps else 0.0

    def interval(self) -> tuple[float, float]:
        return wilson_interval(int(self.success.sum()), self.maps)


def controller_for(
    files: Sequence[tuple[str, RuleSet]],
    baseline: str | None,
    task: str,
    sim: Any,
    seed: int,
) -> tuple[Any, str, dict[str, float] | None]:
    """The controller, its label and (several files) each file's merge fitness."""
    from robotsim.config import obs_names
    from robotsim.controllers import RandomController, ReactiveController
    from zeigler.coevolve import JointController
    from zeigler.merge import Representative
    from zeigler.robot_schema import robot_schema
    from zeigler.robot_task import default_engine_config

    if baseline == "reactive":
        return ReactiveController(sim), "reactive baseline", None
    if baseline == "random":
        return RandomController(sim), "random baseline", None
    if baseline is not None:
        raise ZeiglerError(f"unknown baseline {baseline!r}; expected one of {', '.join(BASELINES)}")
    if not files:
        raise ZeiglerError("no rule files and no baseline to run")
    schema = robot_schema(sim)
    if len(files) == 1:
        from zeigler.controller import RuleController

        rs = files[0][1]
        ctl = RuleController(rs.rules, rs.rules, schema, default_engine_config(task, sim))
        return ctl, files[0][0], None
    fitness = merge_fitness([rs for _, rs in files], sim, seed)
    reps = [
        Representative.from_rule_set(rs.header.species or Path(name).stem, rs, fit)
        for (name, rs), fit in zip(files, fitness, strict=True)
    ]
    label = " + ".join(name for name, _ in files)
    merge = {name: round(fit, 6) for (name, _), fit in zip(files, fitness, strict=True)}
    return JointController(reps, obs_names(sim)), label, merge


def run_held_out(
    files: Sequence[tuple[str, RuleSet]],
    baseline: str | None,
    task: str,
    maps: int,
    seed: int,
    sim: Any,
) -> HeldOut:
    """Run the rule files (or a baseline) on ``maps`` held-out maps of ``seed``."""
    from robotsim.batch import run_episodes
    from zeigler.coevolve import held_out_seeds

    controller, label, merge = controller_for(files, baseline, task, sim, seed)
    res = run_episodes(task, controller, held_out_seeds(seed, maps), sim)
    return HeldOut(
        label,
        task,
        seed,
        np.asarray(res.success, dtype=bool),
        np.asarray(res.payoff, dtype=np.float64),
        np.asarray(res.failure),
        merge,
    )


@dataclass(frozen=True, slots=True)
class Comparison:
    """Two controllers on the same maps: rates, the discordant maps, McNemar's p, and the
    difference of the rates with a 95% interval (paired, normal approximation)."""

    a: HeldOut
    b: HeldOut
    only_a: int
    only_b: int
    p_value: float
    diff: float
    diff_low: float
    diff_high: float

    def to_json(self) -> dict[str, Any]:
        def side(h: HeldOut) -> dict[str, Any]:
            lo, hi = h.interval()
            return {"controller": h.label, "success_rate": h.rate, "ci_low": lo, "ci_high": hi}

        return {
            "task": self.a.task,
            "maps": self.a.maps,
            "seed": self.a.seed,
            "a": side(self.a),
            "b": side(self.b),
            "only_a": self.only_a,
            "only_b": self.only_b,
            "mcnemar_p": self.p_value,
            "difference": self.diff,
            "difference_ci": [self.diff_low, self.diff_high],
        }


def compare(a: HeldOut, b: HeldOut) -> Comparison:
    """Compare two held-out runs on the same maps."""
    if a.maps != b.maps or a.seed != b.seed or a.task != b.task:
        raise ValueError("a comparison needs both controllers on the same maps")
    only_a = int(np.sum(a.success & ~b.success))
    only_b = int(np.sum(b.success & ~a.success))
    n = a.maps
    d = a.success.astype(np.float64) - b.success.astype(np.float64)
    diff = float(d.mean()) if n else 0.0
    se = float(d.std(ddof=1)) / math.sqrt(n) if n > 1 else 0.0
    return Comparison(
        a,
        b,
        only_a,
        only_b,
        mcnemar_exact(only_a, only_b),
        diff,
        diff - 1.96 * se,
        diff + 1.96 * se,
    )
