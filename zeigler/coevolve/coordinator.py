"""The coordinator: one learner per species plus the collaboration (docs/design.md §6).

Per generation (:meth:`Coevolution.step`):

1. every species runs one Zeigler generation on its own task;
2. **re-merge** — in the first generation, and whenever some species accepted a new
   best-so-far set in this generation (or in every generation with
   ``remerge="every"``), the representatives (best-so-far sets) act together on
   ``merge_problems`` combined-task problems
   (:class:`~zeigler.coevolve.joint.JointController`: at each step the merged action
   of the rules they fire is performed) and the visited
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

All randomness comes from the run's seed through the spawn keys of
:mod:`zeigler.coevolve.seeds`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from rulelang.ast import Header, Rule
from rulelang.errors import ZeiglerError
from zeigler.coevolve.collect import StateCollector, alone_fitness_and_steps
from zeigler.coevolve.config import CoevolutionConfig
from zeigler.coevolve.learners import (
    Offerable,
    ZeiglerFactory,
    ZeiglerLoader,
    learner_factory,
    run_rounds,
)
from zeigler.coevolve.reports import CoevolutionReport, MergeReport
from zeigler.coevolve.seeds import COLLABORATION_KEY, SPECIES_KEY, merge_seeds
from zeigler.config import ZeiglerConfig
from zeigler.merge import (
    MergedRule,
    MergedSet,
    Representative,
    Source,
    joint_order,
    merge_on_states,
    rule_key,
)
from zeigler.report import GenerationReport
from zeigler.species import COLLABORATION, SpeciesSpec, representative
from zeigler.task import Task

if TYPE_CHECKING:
    from zeigler.evolve import Zeigler

__all__ = ["Coevolution"]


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
        concurrent: each instance runs its generation's rounds on its own thread
            (:func:`run_rounds`); for tasks whose executor is a thread pool. Results do
            not depend on it.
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
        concurrent: bool = False,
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
        self.concurrent = concurrent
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
        run_rounds(zs, concurrent=self.concurrent)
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
        and its acceptance test (``collaboration_accept_z``); with the racing learner,
        the race's budget, entrants and confirmation z (``collaboration_budget``,
        ``collaboration_entrants``, ``collaboration_confirm_z``)."""
        scale = float(self.coevo.collaboration_scale)
        if self.config.model == "racing":  # the race's budget is scaled
            rc = self.config.racing
            episodes = max(1, round(rc.episodes * float(self.coevo.collaboration_budget)))
            z = self.coevo.collaboration_confirm_z
            racing = dataclasses.replace(
                rc,
                episodes=episodes,
                entrants=self.coevo.collaboration_entrants,
                accept_z=rc.accept_z if z is None else float(z),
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
        seeds = merge_seeds(self.seed, g, self.coevo.merge_problems)
        self._merge_steps = 0
        if self.coevo.fitness == "combined":
            fits, self._merge_steps = alone_fitness_and_steps(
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
        elif isinstance(self.collaboration, Offerable):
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

    def _offer(self, collab: Offerable, merged: MergedSet) -> int:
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
        concurrent: bool = False,
    ) -> Coevolution:
        """Rebuild a coordinator from :meth:`state_dict` (a checkpoint)."""
        return cls(
            species,
            tasks,
            config,
            coevo,
            seed,
            collector,
            factory=factory,
            concurrent=concurrent,
            _state=state,
        )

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
