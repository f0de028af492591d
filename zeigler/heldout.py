"""Held-out evaluation: controllers from rule files or baselines on maps no run trains on,
with the statistics a comparison needs (docs/design.md §7; docs/usage.md, "zeigler run",
"zeigler compare").

Maps come from :func:`zeigler.coevolve.seeds.held_out_seeds`, run in chunks of at most
:data:`MAP_CHUNK` (:class:`Tally` sums them up). One rule file runs through the
inference engine with R0 = the file itself; several run together as a collaboration
(merged as ``zeigler evolve`` merges its species, the fitter file deciding
contradictions, its fitness measured on :data:`MERGE_FITNESS_MAPS` other combined maps).
Two controllers on the same maps are compared by the maps only one of them solves: the
exact McNemar test (a two-sided binomial test on those discordant maps).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rulelang.ast import RuleSet
from rulelang.errors import ZeiglerError

__all__ = [
    "BASELINES",
    "MAP_CHUNK",
    "MERGE_FITNESS_MAPS",
    "Comparison",
    "HeldOut",
    "Tally",
    "compare",
    "controller_for",
    "held_out_chunks",
    "load_rule_files",
    "mcnemar_exact",
    "merge_fitness",
    "resolve_rule_path",
    "run_held_out",
    "run_maps",
    "wilson_interval",
]

#: Maps each of several rule files runs alone on to measure its fitness in the merge.
MERGE_FITNESS_MAPS = 50
#: The simulator's baseline controllers, by name.
BASELINES = ("reactive", "random")
#: Held-out maps run at once: a run holds one chunk's episodes, however many maps it has.
MAP_CHUNK = 500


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
    representatives (:func:`zeigler.coevolve.collect.alone_fitness` on the combined task).

    The maps are the merge problems of generation 0 (:func:`zeigler.coevolve.seeds.merge_seeds`):
    problems no run uses (its merges are those of generations 1 and on) and apart from
    the held-out maps, so the choice of who decides is not made on the maps scored.
    """
    from zeigler.coevolve.collect import alone_fitness
    from zeigler.coevolve.seeds import merge_seeds
    from zeigler.robot_task import RobotTask

    seeds = merge_seeds(seed, 0, MERGE_FITNESS_MAPS)
    return alone_fitness(RobotTask("combined", sim), [rs.rules for rs in rule_sets], seeds)


def held_out_chunks(
    seed: int, n: int, chunk: int = MAP_CHUNK
) -> Iterator[list[np.random.SeedSequence]]:
    """``held_out_seeds(seed, n)`` in lists of at most ``chunk``, made as they are needed.

    Child ``i`` of a ``SeedSequence`` is ``SeedSequence(entropy, spawn_key=(*key, i))``
    (numpy's ``spawn``), so map ``i`` is the same whether ``n`` maps are made at once
    or chunk by chunk.
    """
    from zeigler.coevolve.seeds import held_out_seeds

    first = held_out_seeds(seed, 1)[0]
    key = tuple(first.spawn_key[:-1])
    for a in range(0, n, chunk):
        yield [
            np.random.SeedSequence(first.entropy, spawn_key=(*key, i), pool_size=first.pool_size)
            for i in range(a, min(n, a + chunk))
        ]


class Tally:
    """Successes, payoff and failures of held-out episodes, chunk by chunk; with
    ``per_map``, each map's outcome too."""

    def __init__(self, *, per_map: bool = False) -> None:
        self.n = 0
        self.wins = 0
        self.failures: dict[int, int] = {}
        self.per_map = per_map
        self._success: list[np.ndarray] = []  # per_map: each chunk's arrays
        self._payoff: list[np.ndarray] = []
        self._failure: list[np.ndarray] = []
        self._payoffs: list[float] = []  # one sum per chunk
        self._one = 0.0  # the mean of the last chunk

    def add(self, res: Any) -> None:
        """One chunk's episode results (``success``, ``payoff``, ``failure`` arrays)."""
        self.n += int(res.success.size)
        self.wins += int(np.sum(res.success))
        codes, counts = np.unique(res.failure, return_counts=True)
        for c, m in zip(codes.tolist(), counts.tolist(), strict=True):
            self.failures[int(c)] = self.failures.get(int(c), 0) + int(m)
        self._payoffs.append(float(np.sum(res.payoff)))
        self._one = float(np.mean(res.payoff)) if res.payoff.size else 0.0
        if self.per_map:
            self._success.append(np.asarray(res.success, dtype=bool))
            self._payoff.append(np.asarray(res.payoff, dtype=np.float64))
            self._failure.append(np.asarray(res.failure))

    @property
    def rate(self) -> float:
        return self.wins / self.n if self.n else 0.0

    def interval(self) -> tuple[float, float]:
        """The success rate's 95% Wilson interval."""
        return wilson_interval(self.wins, self.n)

    def mean_payoff(self) -> float:
        """The mean payoff (one chunk: numpy's mean of it, as without chunks)."""
        if not self.n:
            return 0.0
        if len(self._payoffs) == 1:
            return self._one
        return math.fsum(self._payoffs) / self.n

    def failure_counts(self) -> dict[str, int]:
        """Episodes by failure (``robotsim.tasks.Failure`` names, lower case), every one listed."""
        from robotsim.tasks import Failure

        return {
            f.name.lower(): self.failures.get(int(f), 0) for f in Failure if f is not Failure.NONE
        }

    @property
    def success_by_map(self) -> np.ndarray:
        """With ``per_map``: each map's success, in map order."""
        return np.concatenate(self._success) if self._success else np.zeros(0, dtype=bool)

    @property
    def payoff_by_map(self) -> np.ndarray:
        """With ``per_map``: each map's payoff, in map order."""
        return np.concatenate(self._payoff) if self._payoff else np.zeros(0)

    @property
    def failure_by_map(self) -> np.ndarray:
        """With ``per_map``: each map's ``robotsim.tasks.Failure`` code, in map order."""
        return np.concatenate(self._failure) if self._failure else np.zeros(0, dtype=np.int8)


def run_maps(
    task: str,
    controller: Any,
    seed: int,
    maps: int,
    sim: Any,
    *,
    chunk: int = MAP_CHUNK,
    per_map: bool = False,
    record_first: bool = False,
    on_chunk: Callable[[int, Any, Tally], None] | None = None,
) -> Tally:
    """Run ``controller`` on ``maps`` held-out maps of ``seed``, ``chunk`` at a time.

    ``on_chunk(k, result, tally)`` sees each chunk's episodes as they end; with
    ``record_first`` the first chunk's are recorded (to draw them).
    """
    from robotsim import batch

    tally = Tally(per_map=per_map)
    for k, seeds in enumerate(held_out_chunks(seed, maps, chunk)):
        res = batch.run_episodes(task, controller, seeds, sim, record=record_first and k == 0)
        tally.add(res)
        if on_chunk is not None:
            on_chunk(k, res, tally)
    return tally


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
    from zeigler.coevolve.joint import JointController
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
    controller, label, merge = controller_for(files, baseline, task, sim, seed)
    tally = run_maps(task, controller, seed, maps, sim, per_map=True)
    return HeldOut(
        label,
        task,
        seed,
        tally.success_by_map,
        tally.payoff_by_map,
        tally.failure_by_map,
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
