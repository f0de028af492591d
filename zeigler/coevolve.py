"""Cooperative coevolution: one Zeigler per species plus the collaboration (docs/design.md §6).

Per generation (:meth:`Coevolution.step`):

1. every species runs one Zeigler generation on its own task;
2. **re-merge** — in the first generation, and whenever some species accepted a new
   best-so-far set in this generation (or in every generation with
   ``remerge="every"``), the representatives (best-so-far sets) act together on
   ``merge_problems`` combined-task problems (:class:`JointController`: at each
   step the merged action of the rules they fire is performed) and the visited
   states are merged (:func:`zeigler.merge.merge_on_states`); a representative's
   fitness in the merge is its mean payoff alone on the same problems
   (``fitness="own"``: its best-so-far CR / 100). The first merge
   seeds the collaboration's Zeigler instance (task ``combined``; its M, P and P_c
   are the species' times ``collaboration_scale``, a merged set being several
   representatives' worth of rules); a later merge
   re-seeds it: the fresh merged set becomes its next problem space (rules it
   already has are reused; ``reseed=False`` instead injects the new merged rules,
   at most M, alongside the selected ones). Merged rules get strengths that make
   the engine act as the representatives did together
   (:func:`zeigler.merge.joint_order`; ``strengths="credit"``: strength = credit);
3. the collaboration runs one generation on the combined task;
4. **feedback** — for every collaboration rule that came from a merge, the
   credit it earned in this generation (its C_ig, the change of its C_i) times
   ``feedback_weight`` is added to the species rules it was merged from
   (``Zeigler.feedback``), shared equally among that species' sources of the
   rule. Rules the collaboration evolved by itself (crossover, mutation,
   covering) have no provenance and feed nothing back.

With one species there is no collaboration: the species evolves alone.

All randomness comes from the run's seed through fixed ``SeedSequence`` spawn
keys: species *i* ``(0, i)``, the collaboration ``(1,)``, the merge problems of
generation *g* ``(2, g)``. Held-out evaluation (``zeigler run``) uses ``(9, …)``,
so it never meets a training problem.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, Protocol, runtime_checkable

import numpy as np

from robotsim.streams import EpisodeStreams
from rulelang.ast import Header, Rule, RuleSet
from rulelang.errors import ZeiglerError
from zeigler.config import ZeiglerConfig, check_accept_z
from zeigler.history import RuleHistory
from zeigler.master import MasterRuleSet
from zeigler.merge import (
    MergedRule,
    MergedSet,
    Representative,
    Source,
    acting_rules,
    fold_rules,
    joint_order,
    merge_on_states,
    rule_key,
)
from zeigler.report import GenerationReport
from zeigler.species import COLLABORATION, SpeciesSpec, representative
from zeigler.task import EvalRequest, Evaluation, Task, evaluate_requests

if TYPE_CHECKING:
    from zeigler.evolve import Zeigler

__all__ = [
    "COEVOLUTION_SEARCH",
    "HELD_OUT_KEY",
    "MERGE_KEY",
    "Coevolution",
    "CoevolutionConfig",
    "CoevolutionReport",
    "JointController",
    "MergeReport",
    "RobotStateCollector",
    "StateCollector",
    "alone_fitness",
    "coevolution_zeigler_config",
    "fallback_rules",
    "held_out_seeds",
    "history_lines",
    "report_line",
    "rule_file_text",
]

SPECIES_KEY = 0
COLLABORATION_KEY = 1
MERGE_KEY = 2
#: Spawn key of held-out evaluation problems (never used in training).
HELD_OUT_KEY = 9

#: ZeiglerConfig changes a coevolution makes for every instance (``zeigler evolve`` with two
#: or more seed files; :func:`coevolution_zeigler_config`): best mode searches around the
#: best-so-far set, which runs with the strengths it was accepted with. Held-out
#: collaboration success over 24 run seeds, 41.1% against 37.6% with design.md §5's best
#: mode (with an earlier track seed; with the current one, 56.2% both, run seeds 1-8);
#: one species alone keeps docs/design.md §5's (better from a weak seed; docs/fidelity.md,
#: "Coevolution: the track seed, and search around the incumbent").
COEVOLUTION_SEARCH: Mapping[str, str] = {"best_mode": "incumbent", "strength_from": "incumbent"}

Remerge = Literal["on-change", "every"]
Strengths = Literal["joint", "credit"]
Fitness = Literal["combined", "own"]


def coevolution_zeigler_config(base: ZeiglerConfig | None = None) -> ZeiglerConfig:
    """``base`` (default: the defaults) with :data:`COEVOLUTION_SEARCH` applied."""
    return (ZeiglerConfig() if base is None else base).replace(**COEVOLUTION_SEARCH)


def alone_fitness(
    task: Task, rule_sets: Sequence[Sequence[Rule]], seeds: Sequence[np.random.SeedSequence]
) -> list[float]:
    """Each rule set's fitness in a merge (``CoevolutionConfig.fitness="combined"``): its
    mean payoff alone on ``seeds`` of ``task`` (R0 = the set itself), all in one batch."""
    return _alone_fitness(task, rule_sets, seeds)[0]


def _alone_fitness(
    task: Task, rule_sets: Sequence[Sequence[Rule]], seeds: Sequence[np.random.SeedSequence]
) -> tuple[list[float], int]:
    """:func:`alone_fitness` and the robot-steps it ran."""
    evs = evaluate_requests(
        [EvalRequest(task, tuple(rs), tuple(rs), tuple(seeds), covers=False) for rs in rule_sets]
    )
    steps = sum(int(ev.steps.sum()) for ev in evs if ev.steps is not None)
    return [float(np.mean(ev.payoff)) for ev in evs], steps


def held_out_seeds(seed: int, n: int) -> list[np.random.SeedSequence]:
    """``n`` problem seeds disjoint from every training seed of a run seeded with any value."""
    return np.random.SeedSequence(seed, spawn_key=(HELD_OUT_KEY,)).spawn(n)


@dataclass(frozen=True, slots=True)
class CoevolutionConfig:
    """Parameters of the coevolution itself (the species' are a :class:`ZeiglerConfig`).

    Attributes:
        merge_problems: combined-task episodes the representatives run together
            to collect the states they are merged on (100: the merged set then acts
            nearly as the representatives do together; held-out collaboration success
            61.3% against 56.2% with 10, docs/fidelity.md "Coevolution: a tracker that
            does not speed up into obstacles").
        feedback_weight: factor on the collaboration credit fed back to species rules.
        remerge: ``"on-change"`` (when a species' best-so-far changed) or ``"every"``
            generation.
        strengths: ``"joint"`` — merged rules get strengths that make the engine act
            as the representatives did together (:func:`zeigler.merge.joint_order`);
            ``"credit"`` — a merged rule's strength is its merge credit.
        reseed: a re-merge replaces the collaboration's next problem space by the
            fresh merged set (``True``), or only injects the merged rules it does
            not have yet, at most M, alongside the selected ones (``False``).
        fitness: a representative's fitness in the merge (which species decides
            contradicting settings, and the partial-merge credit): ``"combined"`` —
            its mean payoff alone on the merge problems of the combined task, the
            task the collaboration is for; ``"own"`` — its best-so-far CR / 100 on
            its own task.
        collaboration_scale: the collaboration's M, P and P_c are the species'
            (``ZeiglerConfig.problem_space_size``, ``p_best``, ``p_random``) times
            this factor, rounded, M capped at the population; ``1.0`` gives it the
            species' configuration. The merged set is two to three times the size
            of a representative; with the species' M its own selection keeps a
            third of it and its best-so-far stalls after the first merges (held-out
            measurements in docs/fidelity.md, "Coevolution: the measurements behind the
            collaboration's defaults").
        collaboration_budget: racing learner: the collaboration's race may run this many
            times the species' episodes a generation (``RacingConfig.episodes``): the
            collaboration is what the run is for, and it is already good, so its gains
            are small and its candidates must run on all their problems to be seen
            (docs/design.md §8.5).
        collaboration_entrants: racing learner: the collaboration's
            ``RacingConfig.entrants`` (the species race as many as their budget pays
            for): once it solves half of its problems, at most this many candidates
            enter its race, each run on all its changed problems (docs/design.md §8.5).
        collaboration_accept_z: the collaboration's ``ZeiglerConfig.accept_z``: a new
            collaboration set replaces the best-so-far only when its paired re-test
            gain is this many standard errors (2: held-out success over run seeds 1–8
            73.8% against 72.8% with 0 and no run below 72%, docs/fidelity.md
            "Coevolution: a tracker that slows beside the object").
    """

    merge_problems: int = 100
    feedback_weight: float = 1.0
    remerge: Remerge = "on-change"
    strengths: Strengths = "joint"
    reseed: bool = True
    fitness: Fitness = "combined"
    collaboration_scale: float = 3.0
    collaboration_budget: float = 8.0
    collaboration_entrants: int = 24
    collaboration_accept_z: float = 2.0

    def __post_init__(self) -> None:
        if not isinstance(self.merge_problems, int) or self.merge_problems < 1:
            raise ZeiglerError(
                f"merge_problems must be a positive integer, not {self.merge_problems!r}"
            )
        if not isinstance(self.feedback_weight, int | float) or self.feedback_weight < 0:
            raise ZeiglerError(f"feedback_weight must be >= 0, not {self.feedback_weight!r}")
        if self.remerge not in ("on-change", "every"):
            raise ZeiglerError(f"remerge must be 'on-change' or 'every', not {self.remerge!r}")
        if self.strengths not in ("joint", "credit"):
            raise ZeiglerError(f"strengths must be 'joint' or 'credit', not {self.strengths!r}")
        if self.fitness not in ("combined", "own"):
            raise ZeiglerError(f"fitness must be 'combined' or 'own', not {self.fitness!r}")
        for name in ("collaboration_scale", "collaboration_budget"):
            scale = getattr(self, name)
            if isinstance(scale, bool) or not isinstance(scale, int | float) or not scale > 0:
                raise ZeiglerError(f"{name} must be > 0, not {scale!r}")
        check_accept_z("collaboration_accept_z", self.collaboration_accept_z)
        n = self.collaboration_entrants
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ZeiglerError(f"collaboration_entrants must be a positive integer, not {n!r}")
        if not isinstance(self.reseed, bool):
            raise ZeiglerError(f"reseed must be true or false, not {self.reseed!r}")

    def to_json(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> CoevolutionConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ZeiglerError("unknown coevolution option(s): " + ", ".join(unknown))
        # a run written before the acceptance test existed accepted any re-test gain
        return cls(**{"collaboration_accept_z": 0.0, **dict(d)})


class StateCollector(Protocol):
    """Runs representatives together on combined-task problems and returns the states seen."""

    def collect(
        self, representatives: Sequence[Representative], seeds: Sequence[np.random.SeedSequence]
    ) -> list[dict[str, int]]:
        """Every state (sensor name -> reading) at which the joint controller acted."""
        ...


class JointController:
    """A robot controller (``reset``/``act``) for several rule sets acting together.

    At each step every rule set's firing rule is found (highest strength, ties by
    order); the acting rule is their left-folded merge (:mod:`zeigler.merge`), and
    its first action is performed (an action sequence is not continued over later
    steps). Where no rule set fires the robot holds its course (no change).
    With ``record=True`` every active observation row is kept in :attr:`states`.
    """

    def __init__(
        self,
        representatives: Sequence[Representative],
        sensors: Sequence[str],
        actions: Sequence[str] = ("change_in_speed", "change_in_angle"),
        *,
        record: bool = False,
    ) -> None:
        self.representatives = tuple(representatives)
        self.sensors = tuple(sensors)
        self.action_names = tuple(actions)
        self.record = record
        self.states: list[np.ndarray] = []
        self.silent = 0
        self._cache: dict[tuple[int, ...], np.ndarray | None] = {}

    def reset(self, streams: EpisodeStreams) -> None:
        """Nothing to reset (the controller is stateless between steps)."""

    def _action(self, idx: tuple[int, ...]) -> np.ndarray | None:
        if idx not in self._cache:
            merged = fold_rules(self.representatives, idx)
            if merged is None:
                self._cache[idx] = None
            else:
                first = merged.rule.actions[0].as_dict() if merged.rule.actions else {}
                self._cache[idx] = np.array(
                    [first.get(a, 0) for a in self.action_names], dtype=np.int64
                )
        return self._cache[idx]

    def act(self, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        """The merged actions for a batch of observations (rows in sensor order)."""
        obs = np.asarray(obs)
        out = np.zeros((obs.shape[0], len(self.action_names)), dtype=np.int64)
        rows = np.flatnonzero(np.asarray(active, dtype=bool))
        if rows.size == 0:
            return out
        sub = obs[rows][:, : len(self.sensors)]
        fired = np.stack(
            [acting_rules(r.rules, sub, self.sensors) for r in self.representatives], axis=1
        )
        for k, row in enumerate(rows):
            a = self._action(tuple(int(i) for i in fired[k]))
            if a is None:
                self.silent += 1
            else:
                out[row] = a
        if self.record:
            self.states.append(sub.copy())
        return out

    def recorded_states(self) -> list[dict[str, int]]:
        """The recorded observation rows as sensor-name dicts, in the order seen."""
        if not self.states:
            return []
        allrows = np.concatenate(self.states, axis=0)
        return [dict(zip(self.sensors, (int(v) for v in row), strict=True)) for row in allrows]


@dataclass(frozen=True, slots=True)
class MergeReport:
    """What a re-merge produced: merged rules by kind, states seen, rules injected."""

    rules: int
    states: int
    silent: int
    kinds: tuple[tuple[str, int], ...]
    injected: int
    steps: int = 0  # robot-steps the merge ran (fitness alone, states together)

    def to_json(self) -> dict[str, Any]:
        return {
            "rules": self.rules,
            "states": self.states,
            "silent": self.silent,
            "kinds": [list(k) for k in self.kinds],
            "injected": self.injected,
            "steps": self.steps,
        }

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> MergeReport:
        kinds = tuple((str(k), int(n)) for k, n in d["kinds"])
        return cls(
            int(d["rules"]),
            int(d["states"]),
            int(d["silent"]),
            kinds,
            int(d["injected"]),
            int(d.get("steps", 0)),
        )


@dataclass(frozen=True, slots=True)
class CoevolutionReport:
    """One coevolution generation: each species' report, the collaboration's, merge, feedback."""

    generation: int
    species: tuple[tuple[str, GenerationReport], ...]
    collaboration: GenerationReport | None
    merge: MergeReport | None
    feedback: float
    wall_s: Mapping[str, float] = dataclasses.field(default_factory=dict)


def report_line(
    name: str, report: GenerationReport, extra: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """One history.jsonl line: the species name and every GenerationReport field as JSON."""
    line: dict[str, Any] = {"species": name}
    for f in dataclasses.fields(report):
        line[f.name] = _jsonable(getattr(report, f.name))
    if extra:
        line.update(extra)
    return line


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, tuple | list):
        return [_jsonable(x) for x in v]
    if isinstance(v, Mapping):
        return {str(k): _jsonable(x) for k, x in v.items()}
    return v


@runtime_checkable
class _Offerable(Protocol):
    """A learner that races a whole offered rule set (:meth:`zeigler.racing.Racer.offer`)."""

    master: MasterRuleSet

    def offer(self, rules: Sequence[Rule], label: str = "merge") -> tuple[int, ...]: ...


class Learner(Protocol):
    """What the coordinator drives: one species' (or the collaboration's) learner,
    :class:`zeigler.evolve.Zeigler` or :class:`zeigler.racing.Racer`."""

    name: str
    generation: int
    master: MasterRuleSet
    history: RuleHistory
    best: RuleSet
    best_cr: float

    @property
    def r0(self) -> tuple[Rule, ...]: ...

    def ask(self) -> list[EvalRequest]: ...
    def tell(self, evs: Sequence[Evaluation]) -> None: ...
    def end_generation(self) -> GenerationReport: ...
    def step(self) -> GenerationReport: ...
    def feedback(self, rule_ids: Sequence[int], credit: Sequence[float]) -> None: ...
    def best_rule_ids(self) -> tuple[int, ...]: ...
    def state_dict(self, *, fragments: bool = False) -> dict[str, Any]: ...


ZeiglerFactory = Callable[[str, RuleSet, Task, ZeiglerConfig, np.random.SeedSequence], Any]
ZeiglerLoader = Callable[[dict[str, Any], Task], Any]


def learner_factory(model: str) -> tuple[ZeiglerFactory, ZeiglerLoader]:
    """The learner class of a model: :class:`zeigler.racing.Racer` for ``racing``,
    :class:`zeigler.evolve.Zeigler` (the dissertation's loop) for the others; a saved
    state is loaded by the class its format names."""
    from zeigler.evolve import Zeigler
    from zeigler.racing import Racer

    def load(d: dict[str, Any], task: Task) -> Learner:
        from zeigler.racing import STATE_FORMAT as RACER

        if isinstance(d, dict) and d.get("format") == RACER:
            return Racer.from_state_dict(d, task)
        return Zeigler.from_state_dict(d, task)

    if model == "racing":
        return Racer, load
    return Zeigler, load


def run_rounds(instances: Sequence[Learner]) -> None:
    """Run the open generation's rounds of every instance, each round's requests of all
    of them evaluated in one :func:`evaluate_requests` call (one batch, cut into equal
    jobs for the workers). Every problem depends only on its seed, so the results are
    those of running the instances one after the other."""
    active = list(instances)
    while active:
        asks = [(z, z.ask()) for z in active]
        asks = [(z, reqs) for z, reqs in asks if reqs]
        if not asks:
            return
        flat = evaluate_requests([q for _, reqs in asks for q in reqs])
        k = 0
        for z, reqs in asks:
            z.tell(flat[k : k + len(reqs)])
            k += len(reqs)
        active = [z for z, _ in asks]


class Coevolution:
    """The coordinator: species Zeiglers, the collaboration Zeigler, merge and feedback.

    Args:
        species: the species, in command-line order (the merge folds in this order).
        tasks: a Task per task name the species use, plus ``"combined"`` when there
            is more than one species.
        config: the Zeigler configuration every instance uses.
        coevo: the coevolution's own parameters.
        seed: the run's seed.
        collector: runs representatives together (required with two or more species).
    """

    def __init__(
        self,
        species: Sequence[SpeciesSpec],
        tasks: Mapping[str, Task],
        config: ZeiglerConfig,
        coevo: CoevolutionConfig,
        seed: int,
        collector: StateCollector | None = None,
        *,
        factory: tuple[ZeiglerFactory, ZeiglerLoader] | None = None,
        _state: Mapping[str, Any] | None = None,
    ) -> None:
        if not species:
            raise ZeiglerError("coevolution needs at least one species")
        self.specs = tuple(species)
        self.tasks = dict(tasks)
        self.config = config
        self.coevo = coevo
        self.seed = int(seed)
        self.collector = collector
        self._make, self._load = factory or learner_factory(config.model)
        if len(self.specs) > 1 and (collector is None or "combined" not in self.tasks):
            raise ZeiglerError("several species need a combined task and a state collector")
        self.species: dict[str, Zeigler] = {}
        self.collaboration: Zeigler | None = None
        #: collaboration master id -> the species rules it was merged from
        self.provenance: dict[int, tuple[Source, ...]] = {}
        self.generation = 0
        #: the merge made after the last species generation (reported with the
        #: collaboration generation that runs on it)
        self._last_merge: MergeReport | None = None
        self._merge_steps = 0
        if _state is None:
            for i, s in enumerate(self.specs):
                seq = np.random.SeedSequence(self.seed, spawn_key=(SPECIES_KEY, i))
                self.species[s.name] = self._make(s.name, s.seed, self.tasks[s.task], config, seq)
        else:
            self._restore(_state)

    # -- one generation

    def step(self) -> CoevolutionReport:
        """One generation of every species, with the collaboration's pending generation.

        The collaboration runs one generation behind the species: its
        generation g uses the merge made after the species' generation g, and is
        evaluated in one batch with the species' generation g + 1, which does not
        depend on it. Then the collaboration concludes and feeds its credit back
        before the species conclude (weed, select), so the species see exactly
        the feedback they would see run one after the other. (Feedback is kept
        apart from a rule's own credit, ``MasterRule.feedback``, so the order of
        the two sums never matters.) :meth:`finish` runs the last pending
        collaboration generation alone.
        """
        import time

        wall: dict[str, float] = {}
        t0 = time.perf_counter()
        names = list(self.species)
        collab = self.collaboration if self.collaboration_pending else None
        zs = ([collab] if collab is not None else []) + [self.species[n] for n in names]
        before = self._credit_snapshot()
        run_rounds(zs)
        creport: GenerationReport | None = None
        fed = 0.0
        merge_before = self._last_merge
        if collab is not None:
            creport = collab.end_generation()
            fed = self._feedback(before)
        reports = [(n, self.species[n].end_generation()) for n in names]
        for name in names:  # the instances run in one phase: each gets its wall time
            wall[name] = time.perf_counter() - t0
        if creport is not None:
            wall[COLLABORATION] = wall[names[0]]
        self.generation += 1
        if len(self.species) >= 2:
            changed = any(r.accepted for _, r in reports)
            self._last_merge = None
            if self.collaboration is None or changed or self.coevo.remerge == "every":
                t1 = time.perf_counter()
                self._last_merge = self._remerge()
                wall["merge"] = time.perf_counter() - t1
        return CoevolutionReport(self.generation, tuple(reports), creport, merge_before, fed, wall)

    @property
    def last_merge(self) -> MergeReport | None:
        """The merge made at the end of the last :meth:`step` (None if there was none);
        it is reported with the collaboration generation that runs on it."""
        return self._last_merge

    @property
    def collaboration_pending(self) -> bool:
        """The collaboration has a generation to run (it is one behind the species)."""
        c = self.collaboration
        return c is not None and c.generation < self.generation

    def finish(self) -> CoevolutionReport | None:
        """Run the collaboration's pending generation alone (end of a run); None if none."""
        import time

        collab = self.collaboration
        if collab is None or not self.collaboration_pending:
            return None
        t0 = time.perf_counter()
        before = self._credit_snapshot()
        creport = collab.step()
        fed = self._feedback(before)
        wall = {COLLABORATION: time.perf_counter() - t0}
        merge, self._last_merge = self._last_merge, None
        return CoevolutionReport(self.generation, (), creport, merge, fed, wall)

    def _credit_snapshot(self) -> dict[int, float]:
        collab = self.collaboration
        if collab is None:
            return {}
        return {
            rid: collab.master.get(rid).credit for rid in self.provenance if rid in collab.master
        }

    def collaboration_config(self) -> ZeiglerConfig:
        """The collaboration's configuration: M, P, P_c scaled (``collaboration_scale``),
        and its acceptance test (``collaboration_accept_z``)."""
        scale = float(self.coevo.collaboration_scale)
        if self.config.model == "racing":  # the race's budget is scaled
            rc = self.config.racing
            episodes = max(1, round(rc.episodes * float(self.coevo.collaboration_budget)))
            racing = dataclasses.replace(
                rc, episodes=episodes, entrants=self.coevo.collaboration_entrants
            )
            return self.config.replace(racing=racing)
        c = self.config.replace(accept_z=float(self.coevo.collaboration_accept_z))
        if scale == 1.0:
            return c
        m = min(max(1, round(c.problem_space_size * scale)), c.max_population)
        return c.replace(
            problem_space_size=m,
            p_best=round(c.p_best * scale),
            p_random=round(c.p_random * scale),
        )

    def representatives(self) -> list[Representative]:
        """The species' representatives, in species order."""
        return [representative(name, z) for name, z in self.species.items()]

    def merged_set(self, generation: int | None = None) -> MergedSet:
        """Merge the current representatives on the states of one generation's merge problems."""
        if self.collector is None:
            raise ZeiglerError("merging needs a state collector")
        g = self.generation if generation is None else generation
        reps = self.representatives()
        seeds = np.random.SeedSequence(self.seed, spawn_key=(MERGE_KEY, g)).spawn(
            self.coevo.merge_problems
        )
        self._merge_steps = 0
        if self.coevo.fitness == "combined":
            fits, self._merge_steps = _alone_fitness(
                self.tasks["combined"], [r.rules for r in reps], seeds
            )
            reps = [dataclasses.replace(r, fitness=f) for r, f in zip(reps, fits, strict=True)]
        states = self.collector.collect(reps, seeds)
        self._merge_steps += len(states)
        merged = merge_on_states(reps, states)
        if not merged.rules:
            # Nobody fired anywhere: fall back to every representative rule as it is.
            singles = tuple(
                MergedRule(r, r.strength, "single", (Source(rep.species, k),))
                for rep in reps
                for r, k in zip(rep.rules, rep.keys, strict=True)
            )
            merged = MergedSet(singles, (0,) * len(singles), merged.silent, merged.fitness)
        if self.coevo.strengths == "joint":
            merged = joint_order(merged, reps)
        return merged

    def _remerge(self) -> MergeReport:
        merged = self.merged_set()
        kinds: dict[str, int] = {}
        for m in merged.rules:
            kinds[m.kind] = kinds.get(m.kind, 0) + 1
        header = Header(COLLABORATION, "combined")
        injected = 0
        if self.collaboration is None:
            seq = np.random.SeedSequence(self.seed, spawn_key=(COLLABORATION_KEY,))
            self.collaboration = self._make(
                COLLABORATION,
                merged.rule_set(header),
                self.tasks["combined"],
                self.collaboration_config(),
                seq,
            )
            by_key = merged.provenance()
            for e in self.collaboration.master:
                srcs = by_key.get(rule_key(e.rule)) if e.origin == "seed" else None
                if srcs is not None:
                    self.provenance[e.rule_id] = srcs
            injected = len(merged.rules)
        elif isinstance(self.collaboration, _Offerable):
            injected = self._offer(self.collaboration, merged)
        else:
            collab = self.collaboration
            existing: dict[tuple[object, ...], int] = {}
            for rid in self.provenance:
                if rid in collab.master:
                    existing.setdefault(rule_key(collab.master.get(rid).rule), rid)
            if self.coevo.reseed:
                injected = self._reseed(collab, merged, existing)
            else:
                fresh: list[MergedRule] = []
                for m in merged.rules:
                    known = existing.get(rule_key(m.rule))
                    if known is None:
                        fresh.append(m)
                    else:
                        both = set(self.provenance[known]) | set(m.sources)
                        self.provenance[known] = tuple(sorted(both))
                fresh = fresh[: self.config.problem_space_size]  # at most M new rules at once
                ids = _inject(collab, [m.rule for m in fresh])
                for rid, m in zip(ids, fresh, strict=True):
                    self.provenance[rid] = m.sources
                injected = len(fresh)
        states = sum(merged.states) + merged.silent
        return MergeReport(
            len(merged.rules),
            states,
            merged.silent,
            tuple(sorted(kinds.items())),
            injected,
            self._merge_steps + merged.silent,
        )

    def _offer(self, collab: _Offerable, merged: MergedSet) -> int:
        """Racing: the fresh merged set races against the collaboration's incumbent in its
        next generation; its rules join the master set as spares. Returns the new rules."""
        before = len(collab.master)
        ids = collab.offer([m.rule for m in merged.rules], "merge")
        for rid, m in zip(ids, merged.rules, strict=True):
            self.provenance[rid] = tuple(sorted(set(self.provenance.get(rid, ())) | set(m.sources)))
        return len(collab.master) - before

    def _reseed(
        self, collab: Zeigler, merged: MergedSet, existing: Mapping[tuple[object, ...], int]
    ) -> int:
        """Make the fresh merged set the collaboration's next problem space; returns new rules.

        A merged rule the collaboration already has (same conditions and actions,
        still in its master set) is reused with the fresh strength and the union
        of sources; the others are added to the master set (origin ``merge``).
        """
        ids: list[int] = []
        new = 0
        for m in merged.rules:
            rid = existing.get(rule_key(m.rule))
            if rid is None:
                rid = collab.master.add(m.rule, collab.generation, origin="merge")
                self.provenance[rid] = m.sources
                new += 1
            else:
                collab.master.set_rule(rid, m.rule)
                self.provenance[rid] = tuple(sorted(set(self.provenance[rid]) | set(m.sources)))
            if rid not in ids:
                ids.append(rid)
        collab.space_ids = tuple(ids)
        return new

    def _feedback(self, before: Mapping[int, float]) -> float:
        """Feed each provenance rule's credit of this generation back to its sources."""
        assert self.collaboration is not None
        collab = self.collaboration
        per_species: dict[str, dict[int, float]] = {n: {} for n in self.species}
        total = 0.0
        for rid, srcs in list(self.provenance.items()):
            if rid not in collab.master:
                del self.provenance[rid]  # weeded from the collaboration
                continue
            delta = (
                collab.master.get(rid).credit - before.get(rid, 0.0)
            ) * self.coevo.feedback_weight
            if delta == 0.0:
                continue
            counts: dict[str, int] = {}
            for s in srcs:
                counts[s.species] = counts.get(s.species, 0) + 1
            for s in srcs:
                if s.key < 0 or s.species not in per_species:
                    continue
                share = delta / counts[s.species]
                acc = per_species[s.species]
                acc[s.key] = acc.get(s.key, 0.0) + share
                total += share
        for name, credits in per_species.items():
            if credits:
                ids = sorted(credits)
                self.species[name].feedback(ids, [credits[i] for i in ids])
        return total

    # -- persistence

    def state_dict(self, *, fragments: bool = False) -> dict[str, Any]:
        """The complete JSON-able state (every Zeigler's state, provenance, generation);
        ``fragments`` as in :meth:`Zeigler.state_dict`."""
        return {
            "generation": self.generation,
            "species": {n: z.state_dict(fragments=fragments) for n, z in self.species.items()},
            "collaboration": None
            if self.collaboration is None
            else self.collaboration.state_dict(fragments=fragments),
            "provenance": [
                [rid, [[s.species, s.key] for s in srcs]]
                for rid, srcs in sorted(self.provenance.items())
            ],
            "last_merge": None if self._last_merge is None else self._last_merge.to_json(),
        }

    @classmethod
    def from_state_dict(
        cls,
        state: Mapping[str, Any],
        species: Sequence[SpeciesSpec],
        tasks: Mapping[str, Task],
        config: ZeiglerConfig,
        coevo: CoevolutionConfig,
        seed: int,
        collector: StateCollector | None = None,
        *,
        factory: tuple[ZeiglerFactory, ZeiglerLoader] | None = None,
    ) -> Coevolution:
        """Rebuild a coordinator from :meth:`state_dict` (a checkpoint)."""
        return cls(species, tasks, config, coevo, seed, collector, factory=factory, _state=state)

    def _restore(self, state: Mapping[str, Any]) -> None:
        try:
            self.generation = int(state["generation"])
            saved = state["species"]
            if sorted(saved) != sorted(s.name for s in self.specs):
                raise ZeiglerError(
                    "the checkpoint's species ("
                    + ", ".join(sorted(saved))
                    + ") are not the run's ("
                    + ", ".join(s.name for s in self.specs)
                    + ")"
                )
            for s in self.specs:
                self.species[s.name] = self._load(saved[s.name], self.tasks[s.task])
            if state.get("collaboration") is not None:
                self.collaboration = self._load(state["collaboration"], self.tasks["combined"])
            self.provenance = {
                int(rid): tuple(Source(str(sp), int(k)) for sp, k in srcs)
                for rid, srcs in state.get("provenance", [])
            }
            last = state.get("last_merge")
            self._last_merge = None if last is None else MergeReport.from_json(last)
        except (KeyError, TypeError, ValueError) as e:
            raise ZeiglerError(f"the checkpoint is incomplete or damaged ({e!r})") from e


def _inject(z: Zeigler, rules: Sequence[Rule]) -> tuple[int, ...]:
    """Put new merged rules into a running Zeigler: its master set and its next problem space.

    The rules run in the next generation alongside the selected ones, so they get
    a rating and can be selected from then on (a rule that only sat in the master
    set would have no rating, docs/design.md D6).
    """
    if not rules:
        return ()
    inject = getattr(z, "inject", None)
    if callable(inject):
        return tuple(int(i) for i in inject(list(rules), origin="merge"))
    ids = tuple(z.master.add(r, z.generation, origin="merge") for r in rules)
    z.space_ids = tuple(z.space_ids) + ids
    return ids


def _collect_job(
    job: tuple[str, Any, tuple[Representative, ...], tuple[np.random.SeedSequence, ...]],
) -> list[dict[str, int]]:
    """One state-collection job (:class:`RobotStateCollector`), picklable for the workers."""
    from robotsim.batch import run_episodes
    from robotsim.config import obs_names

    task, sim, reps, seeds = job
    ctl = JointController(reps, obs_names(sim), record=True)
    run_episodes(task, ctl, list(seeds), sim)
    return ctl.recorded_states()


class RobotStateCollector:
    """Collects merge states by running representatives together in the robot simulator.

    Args:
        sim_config: the simulator configuration (``robotsim.config.SimConfig``).
        task: the task the joint episodes run (``combined``).
        executor: runs the joint episodes as one job (``zeigler.parallel.map_batches``),
            so that with workers the main process never steps the simulator; None = in
            process. The states do not depend on it.
    """

    def __init__(
        self, sim_config: Any = None, task: str = "combined", executor: Any = None
    ) -> None:
        from robotsim.config import SimConfig

        self.sim_config = sim_config or SimConfig()
        self.task = task
        self.executor = executor

    def collect(
        self, representatives: Sequence[Representative], seeds: Sequence[np.random.SeedSequence]
    ) -> list[dict[str, int]]:
        """Every state the joint controller acted in, episode by episode in lockstep order."""
        job = (self.task, self.sim_config, tuple(representatives), tuple(seeds))
        if self.executor is None:
            return _collect_job(job)
        from zeigler.parallel import map_batches

        return map_batches(self.executor, _collect_job, [job])[0]


# -- run directory outputs -------------------------------------------------------------------


def fallback_rules(best: Sequence[Rule], r0: Sequence[Rule]) -> tuple[Rule, ...]:
    """R0 as rules to append to ``best`` so the file alone acts as ``best`` did with R0.

    In training a frozen state runs the subtask with R0 before covering (docs/design.md §3);
    ``zeigler run`` evaluates a file with R0 = the file itself, so a set that
    relied on R0 would cover with random actions instead. Appended at strength 0
    after every rule of ``best`` (strengths are >= 0 and ties go to the earlier
    rule), in R0's own firing order, the R0 rules fire exactly when no rule of
    ``best`` matches, and the one R0's conflict resolution would pick. Rules of
    R0 that ``best`` already has (same conditions and actions) are left out.
    """
    have = {rule_key(r) for r in best}
    order = sorted(range(len(r0)), key=lambda i: -r0[i].strength)  # stable: ties by index
    out: list[Rule] = []
    for i in order:
        k = rule_key(r0[i])
        if k not in have:
            have.add(k)
            out.append(r0[i].with_strength(0.0))
    return tuple(out)


def rule_file_text(
    name: str,
    z: Zeigler,
    *,
    provenance: Mapping[int, tuple[Source, ...]] | None = None,
    fallback: bool | None = None,
) -> str:
    """A species' (or the collaboration's) best-so-far set in canonical rule language.

    A comment block above says where it comes from; each rule carries its
    master-set statistics (and, for the collaboration, the species rules it was
    merged from) as comments. With ``fallback`` (default: for the collaboration
    only) the instance's R0 follows the set as strength-0 rules
    (:func:`fallback_rules`), so the file alone acts on held-out maps as the set
    did in training, where frozen states fell back to R0.
    """
    from rulelang.printer import FileComments, format_rule_set

    best = z.best
    entry = z.history.best
    ids: tuple[int, ...] = entry.rule_ids if entry is not None else ()
    preamble = [
        f"{name}: best-so-far rule set after generation {z.generation}",
        f"best-so-far CR {z.best_cr:.2f} (re-tested)"
        + (f", accepted in generation {entry.generation}" if entry is not None else ""),
    ]
    if fallback is None:
        fallback = name == COLLABORATION
    extra = fallback_rules(best.rules, z.r0) if fallback and best.rules else ()
    comments: dict[int, tuple[str, ...]] = {}
    for i, rid in enumerate(ids[: len(best.rules)]):
        lines: list[str] = []
        if rid in z.master:
            e = z.master.get(rid)
            rating = "unrated" if e.rating is None else f"rating {e.rating:.2f}"
            lines.append(
                f"rule {rid} ({e.origin}, generation {e.created}): {rating}, "
                f"selected {e.selected}, fired {e.fired}"
            )
        else:
            lines.append(f"rule {rid}: weeded from the master set since")
        if provenance and rid in provenance:
            lines.append(
                "merged from " + ", ".join(f"{s.species} rule {s.key}" for s in provenance[rid])
            )
        comments[i] = tuple(lines)
    if extra:
        n = len(best.rules)
        preamble.append(
            f"rules {n + 1}-{n + len(extra)}: the R0 it ran with, as strength-0 fallback "
            "(they fire only where no rule above matches, as R0 did in training)"
        )
        comments[n] = ("fallback: R0 (the frozen-state subtask's rule set in training)",)
        best = best.with_rules(best.rules + extra)
    return format_rule_set(best, comments=FileComments(preamble=tuple(preamble), rules=comments))


def history_lines(report: CoevolutionReport) -> list[dict[str, Any]]:
    """The history.jsonl lines of one step: the collaboration's generation (one behind
    the species, see :meth:`Coevolution.step`), then each species'."""
    out = []
    if report.collaboration is not None:
        extra: dict[str, Any] = {
            "wall_s": round(report.wall_s.get(COLLABORATION, 0.0), 4),
            "remerged": report.merge is not None,
            "feedback": round(report.feedback, 6),
        }
        if report.merge is not None:
            extra["merged_rules"] = report.merge.rules
            extra["merge_states"] = report.merge.states
            extra["merge_steps"] = report.merge.steps
            extra["merge_kinds"] = dict(report.merge.kinds)
            extra["injected"] = report.merge.injected
        out.append(report_line(COLLABORATION, report.collaboration, extra))
    out.extend(
        report_line(name, r, {"wall_s": round(report.wall_s.get(name, 0.0), 4)})
        for name, r in report.species
    )
    return out
