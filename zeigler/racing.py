"""The racing learner: the incumbent plus targeted edits, raced on shared problems
(docs/design.md, "Racing").

A generation:

1. **Proposals.** :func:`zeigler.proposals.propose` makes candidate edits of the
   incumbent from its recorded episodes on the *screening pool*; each candidate's
   problems — those where it decides otherwise than the incumbent at some recorded
   state (:mod:`zeigler.divergence`) — are known before anything runs. They are put in
   order by how many failed problems against how many solved ones they touch.
2. **Race.** Successive halving in which every survivor of stage ``s`` runs on its
   next ``first_runs * 2**s`` changed problems (in one random order of the screening
   pool shared by all candidates, so that candidates are compared on the same
   problems), all candidates of a stage in one batch; after each stage the better half
   by estimated gain goes on. A candidate's estimated gain per screening problem is its
   mean paired difference so far times the share of the pool it changes; once it has
   run on all of them, it is its exact gain on the pool. As many candidates enter as
   the generation's episode budget pays for.
3. **Confirmation.** The last stage's best few run on their problems of the
   *confirmation pool*, problems no choice was ever made on; a finalist whose paired
   gain there exceeds ``accept_z`` standard errors becomes the incumbent (best-so-far;
   its runs become the pools' records). Rejected finalists are not proposed again
   until the incumbent changes.
4. **Rotation.** Fresh problems join the confirmation pool; its oldest move to the
   screening pool; the screening pool's oldest retire.

Every candidate runs as a rule file runs on held-out maps (R0 = itself), so the
incumbent is exactly the set ``zeigler run`` measures. All randomness comes from one
``SeedSequence``: problem ``k`` of the run is ``(…, POOL, k)``; the generator for
proposals and chunk order is part of the saved state.

The components of the dissertation keep their roles: the master rule set holds every
rule that was ever in the incumbent (with the thesis's credit statistics, computed on
the confirmation pool) and the rules a merge offered, as spares that the
``reintroduce`` operator can put back; the rule history holds every accepted set;
weeding keeps the master set to ``max_population`` rules without touching the
incumbent's.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rulelang.ast import Rule, RuleSet
from rulelang.errors import ZeiglerError
from zeigler.credit import complexities, rule_credit, utilization
from zeigler.edits import Edit, Insert, Rebase, Replace, apply_edit, describe_edit, ranked
from zeigler.history import HistoryEntry, RuleHistory
from zeigler.learner import SpeciesLearner
from zeigler.master import MasterRuleSet, rule_set_to_json, rule_to_json
from zeigler.operators import rule_key
from zeigler.pools import ProblemPool, Record, records_of
from zeigler.proposals import Proposal, ProposalContext, operator_counts, propose
from zeigler.repair import validated_repair
from zeigler.report import GenerationReport
from zeigler.rundir import canonical
from zeigler.task import EvalRequest, Evaluation, Task

__all__ = ["STATE_FORMAT", "Racer", "paired_z"]

STATE_FORMAT = "zeigler-racer/1"

# spawn-key tags of the derived seed sequences
_RNG, _POOL = 0, 3
#: sensors new conditions never read (a rule on the clock fires once an episode)
_CLOCK = ("time", "steps")


def paired_z(diff: np.ndarray) -> float:
    """Mean over standard error of paired differences (0 without spread)."""
    d = np.asarray(diff, dtype=np.float64)
    if d.size < 2:
        return 0.0
    se = float(d.std(ddof=1)) / math.sqrt(d.size)
    return float(d.mean()) / se if se > 0 else 0.0


@dataclass(slots=True)
class _Candidate:
    """A candidate in the race: its rules, proposal, problems, and results so far."""

    proposal: Proposal
    screen: np.ndarray  # screening-pool positions where it decides otherwise, in race order
    first: np.ndarray  # per such position, ascending: the first state it changes there
    rules: tuple[Rule, ...] = ()  # the candidate list, made when it enters the race
    done: int = 0  # how many of them it has run on
    gain: float = 0.0  # sum of paired C_p differences so far
    runs: dict[int, Record] = field(default_factory=dict)  # screening position -> its run

    def estimate(self, pool_size: int) -> float:
        """Estimated gain per screening problem (exact once every changed one ran)."""
        if self.done == 0 or pool_size == 0:
            return 0.0
        return self.gain / self.done * self.screen.size / pool_size

    def next_runs(self, stage: int, first: int, *, rest: bool = False) -> np.ndarray:
        """Positions of the problems it runs on in ``stage`` (``rest``: all it has left)."""
        if rest:
            return self.screen[self.done :]
        return self.screen[self.done : self.done + first * 2**stage]

    confirm: np.ndarray | None = None  # confirmation positions it changes, in halves
    halves: tuple[np.ndarray, np.ndarray] | None = None
    z: float = 0.0
    confirm_gain: float = 0.0
    confirm_diff: dict[int, float] = field(default_factory=dict)  # position -> difference
    confirm_runs: dict[int, Record] = field(default_factory=dict)


@dataclass(slots=True)
class _Generation:
    """The open generation's race."""

    g: int
    phase: str  # "restore", "record", "race", "confirm", "done"
    stage: int = 0
    race_cost: int = 0  # episodes the race has run
    rest: bool = False  # the next stage runs the survivors on all their problems left
    spent: dict[str, int] = field(default_factory=dict)  # episodes by round kind
    power: tuple[int, float, int] | None = None  # best finalist: changed, their SD, pool
    half: int = 0  # the confirmation's half
    alive: list[_Candidate] = field(default_factory=list)
    finalists: list[_Candidate] = field(default_factory=list)
    proposals: int = 0
    kinds: dict[str, int] = field(default_factory=dict)
    entered: int = 0
    episodes: int = 0
    steps: int = 0
    fresh: list[Record] = field(default_factory=list)
    raced: list[_Candidate] = field(default_factory=list)  # every entrant, halved or not
    accepted: _Candidate | None = None
    best_z: float | None = None
    best_gain: float | None = None
    asked: list[str] = field(default_factory=list)  # what the last ask's requests are


def _positions(a: np.ndarray | None) -> list[int]:
    return [] if a is None else [int(p) for p in a]


def _halves(c: _Candidate) -> tuple[np.ndarray, np.ndarray]:
    if c.halves is None:
        raise RuntimeError("the candidate has no confirmation problems")
    return c.halves


def _digest(edit: Edit) -> str:
    """A stable name of an edit of the current incumbent (the tabu list's key)."""
    if isinstance(edit, Rebase):
        body: Any = [rule_to_json(r.with_strength(0.0)) for r in edit.rules]
    else:
        rules = (edit.rule,) if isinstance(edit, Replace | Insert) else getattr(edit, "rules", ())
        body = [rule_to_json(r.with_strength(0.0)) for r in rules]
    key = [type(edit).__name__, getattr(edit, "index", None), getattr(edit, "before", None), body]
    return hashlib.sha256(canonical(key).encode()).hexdigest()[:20]


class Racer(SpeciesLearner):
    """One species (or the collaboration) under the racing learner.

    The same attributes as :class:`zeigler.evolve.Zeigler` where a coordinator or the
    run directory reads them: ``name``, ``task``, ``config``, ``generation``,
    ``master``, ``history``, ``best`` (the incumbent, with its position strengths),
    ``best_cr`` (its CR on the confirmation pool), ``r0``.
    """

    _RNG_KEY = (_RNG,)

    def _start(self) -> None:
        """The seed as the incumbent, its rules in the master set; empty pools."""
        seed = self.seed
        rules = ranked(seed.rules)
        self._ids = tuple(self.master.add(r, 0, origin="seed") for r in rules)
        self._rules = rules
        self.best: RuleSet = seed.with_rules(rules)
        self.best_cr = -math.inf
        self.screen = ProblemPool()
        self.confirm = ProblemPool()
        self._next_problem = 0
        self._offers: list[tuple[tuple[Rule, ...], str]] = []
        self._repairs: list[tuple[int, Rule]] = []  # (insert before, rule) for the next race
        self._tabu: dict[str, int] = {}  # rejected edit -> the generation it was rejected
        self._restore_problems: tuple[list[int], list[int]] | None = None
        self._open: _Generation | None = None
        self._pending_fresh: tuple[list[int], list[np.random.SeedSequence]] = ([], [])
        self.steps = 0  # robot-steps of every generation so far

    @property
    def r0(self) -> tuple[Rule, ...]:
        """The frozen-state subtask's rule set: the incumbent itself (as on held-out maps)."""
        return self._rules

    @property
    def rules(self) -> tuple[Rule, ...]:
        """The incumbent in firing order."""
        return self._rules

    # -- seeds ----------------------------------------------------------------------------------

    def problem_seed(self, k: int) -> np.random.SeedSequence:
        """The seed of the run's problem number ``k``."""
        return self._derive(_POOL, k)

    def _fresh(self, n: int) -> tuple[list[int], list[np.random.SeedSequence]]:
        ks = list(range(self._next_problem, self._next_problem + n))
        self._next_problem += n
        return ks, [self.problem_seed(k) for k in ks]

    def best_rule_ids(self) -> tuple[int, ...]:
        """Master ids of the incumbent's rules, in firing order."""
        return self._ids

    # -- the task -------------------------------------------------------------------------------

    def _request(
        self, rules: Sequence[Rule], seeds: Sequence[np.random.SeedSequence]
    ) -> EvalRequest:
        # the racer keeps no covering rules: they serve the episode that made them
        return EvalRequest(
            self.task, tuple(rules), tuple(rules), tuple(seeds), record=True, covers=False
        )

    def _sensors(self) -> tuple[str, ...]:
        given = getattr(self.task, "condition_sensors", None)
        if given is not None:
            return tuple(given)
        return tuple(s for s in self.task.schema.sensor_names if s not in _CLOCK)

    def _exact(self) -> bool:
        cfg = getattr(self.task, "engine_config", None)
        if cfg is None:
            return True
        from rulelang.engine import FrozenPolicy
        from rulelang.matcher import Strategy

        return cfg.strategy is Strategy.STRENGTH and cfg.frozen_policy is not FrozenPolicy.PARTIAL

    def _index(self) -> None:
        exact = self._exact()
        self.screen.index(self._rules, self.task.schema, exact=exact)
        self.confirm.index(self._rules, self.task.schema, exact=exact)

    # -- coevolution hooks ----------------------------------------------------------------------

    def offer(self, rules: Sequence[Rule], label: str = "merge") -> tuple[int, ...]:
        """A whole rule set to race against the incumbent next generation (e.g. a fresh
        merge of the species); its rules become spares the ``reintroduce`` operator may
        put back. Returns the master id of each rule (an equal rule's, if there is one)."""
        have = {rule_key(e.rule): e.rule_id for e in self.master}
        ids = []
        for r in rules:
            rid = have.get(rule_key(r))
            if rid is None:
                rid = have[rule_key(r)] = self.master.add(r, self.generation, origin=label)
            ids.append(rid)
        self._offers.append((ranked(rules), label))
        return tuple(ids)

    def feedback(self, rule_ids: Sequence[int], credit: Sequence[float]) -> None:
        """Collaboration credit for master rules (kept in their statistics, docs/design.md §6)."""
        if len(rule_ids) != len(credit):
            raise ValueError("rule_ids and credit differ in length")
        for rid, c in zip(rule_ids, credit, strict=True):
            self.master.add_credit(int(rid), float(c))

    # -- the generation: ask / tell -------------------------------------------------------------

    def ask(self) -> list[EvalRequest]:
        """The requests of the generation's next round; [] when it is complete."""
        gen = self._open
        if gen is None:
            gen = self._open = self._begin()
        if gen.phase == "restore":
            assert self._restore_problems is not None
            s, c = self._restore_problems
            gen.asked = ["restore"]
            return [self._request(self._rules, [self.problem_seed(k) for k in s + c])]
        if gen.phase == "record":
            rc = self.config.racing
            full = rc.screen_problems + rc.confirm_problems
            total = full if rc.start_problems is None else min(rc.start_problems, full)
            ks, seeds = self._fresh(total)
            gen.asked = ["record"]
            self._pending_fresh = ks, seeds
            return [self._request(self._rules, seeds)]
        if gen.phase == "race":
            reqs: list[EvalRequest] = []
            gen.asked = []
            if gen.stage == 0 and self.config.racing.fresh_problems and self.generation > 0:
                ks, seeds = self._fresh(self.config.racing.fresh_problems)
                self._pending_fresh = ks, seeds
                reqs.append(self._request(self._rules, seeds))
                gen.asked.append("fresh")
            seeds_all = self.screen.seeds
            first = self.config.racing.first_runs
            for cand in gen.alive:
                pos = cand.next_runs(gen.stage, first, rest=gen.rest)
                reqs.append(self._request(cand.rules, [seeds_all[int(p)] for p in pos]))
                gen.asked.append("stage")
            return reqs
        if gen.phase == "confirm":
            seeds_c = self.confirm.seeds
            gen.asked = ["confirm"] * len(gen.finalists)
            return [
                self._request(c.rules, [seeds_c[int(p)] for p in _halves(c)[gen.half]])
                for c in gen.finalists
            ]
        return []

    def tell(self, evs: Sequence[Evaluation]) -> None:
        """The results of the last :meth:`ask`'s requests, in order."""
        gen = self._open
        if gen is None or len(evs) != len(gen.asked):
            raise RuntimeError(f"{self.name}: tell does not answer the last ask")
        for ev, what in zip(evs, gen.asked, strict=True):
            if ev.steps is not None:
                gen.steps += int(ev.steps.sum())
            gen.episodes += len(ev.payoff)
            gen.spent[what] = gen.spent.get(what, 0) + len(ev.payoff)
        if gen.phase == "restore":
            self._restored(evs[0])
        elif gen.phase == "record":
            ks, seeds = self._pending_fresh
            recs = records_of(ks, seeds, evs[0])
            n_s = self._screen_share(len(recs))
            self.screen = ProblemPool(recs[:n_s])
            self.confirm = ProblemPool(recs[n_s:])
            self._index()
            self.best_cr = float(self.confirm.credit.mean())
            self._start_race(gen)
        elif gen.phase == "race":
            evs = list(evs)
            if gen.asked and gen.asked[0] == "fresh":
                # fresh problems join the confirmation pool before anything is confirmed
                ks, seeds = self._pending_fresh
                gen.fresh = records_of(ks, seeds, evs.pop(0))
                self.confirm.extend(gen.fresh)
            self._stage_done(gen, evs)
        elif gen.phase == "confirm":
            self._confirmed(gen, evs)
        gen.asked = []

    def _begin(self) -> _Generation:
        g = self.generation + 1
        keep = self.config.racing.tabu_generations
        self._tabu = {k: t for k, t in self._tabu.items() if g - t <= keep}
        if self._restore_problems is not None:
            return _Generation(g, "restore")
        if not len(self.screen):
            return _Generation(g, "record")
        gen = _Generation(g, "race")
        self._start_race(gen)
        return gen

    def _restored(self, ev: Evaluation) -> None:
        assert self._restore_problems is not None
        s, c = self._restore_problems
        seeds = [self.problem_seed(k) for k in s + c]
        recs = records_of(s + c, seeds, ev)
        self.screen = ProblemPool(recs[: len(s)])
        self.confirm = ProblemPool(recs[len(s) :])
        self._index()
        self._restore_problems = None
        gen = self._open
        assert gen is not None
        gen.steps = gen.episodes = 0  # restoring replays what was there: not this run's work
        gen.spent = {}
        gen.phase = "race"
        self._start_race(gen)

    # -- proposals and the race

    def _screen_share(self, total: int) -> int:
        """The screening pool's share of ``total`` problems (at least one each side)."""
        rc = self.config.racing
        share = round(total * rc.screen_problems / (rc.screen_problems + rc.confirm_problems))
        return min(max(1, share), total - 1, rc.screen_problems)

    def _spares(self) -> tuple[Rule, ...]:
        inside = set(self._ids)
        return tuple(e.rule for e in self.master if e.rule_id not in inside)

    def _start_race(self, gen: _Generation) -> None:
        rc = self.config.racing
        pool = self.screen
        ctx = ProposalContext(
            rules=self._rules,
            pool=pool,
            schema=self.task.schema,
            sensors=self._sensors(),
            memory=getattr(self.task, "memory_sensors", {}),
            spare=self._spares(),
            max_rules=rc.max_rules,
        )
        props = propose(ctx, self.rng, rc.proposals)
        offers, self._offers = self._offers, []
        repairs, self._repairs = self._repairs, []
        have = {rule_key(r) for r in self._rules}
        n_rules = len(self._rules)
        props = (
            [Proposal(Rebase(rules, label), label) for rules, label in offers]
            + [
                Proposal(Insert(min(at, n_rules), rule), "repair")
                for at, rule in repairs
                if rule_key(rule) not in have and n_rules < rc.max_rules
            ]
            + props
        )
        gen.proposals = len(props)
        gen.kinds = operator_counts(props)
        n = len(pool)
        rank = np.empty(n, dtype=np.int64)
        rank[self.rng.permutation(n)] = np.arange(n)  # the race's order of the problems
        failed = ~pool.success
        penalty = rc.penalty
        if penalty is None:  # failures per success: a random change of any size scores 0
            solved = int(pool.success.sum())
            penalty = (n - solved) / solved if solved else float(n)
        scored: list[tuple[float, int, _Candidate]] = []
        for k, p in enumerate(props):
            if self._tabu and _digest(p.edit) in self._tabu:
                continue  # rejected lately (the pools have not moved on much since)
            where, first = pool.first_changed(p.edit)
            if where.size == 0:
                continue
            nf = int(failed[where].sum())
            score = nf - penalty * (where.size - nf)
            if isinstance(p.edit, Rebase) or p.kind == "repair":
                score = math.inf  # offered sets and repairs always race
            order = where[np.argsort(rank[where], kind="stable")]
            scored.append((score, k, _Candidate(p, order, first)))
        scored.sort(key=lambda t: (-t[0], t[1]))
        ranked_c = [c for _, _, c in scored]
        k = self._entrants(ranked_c)
        if rc.entrants is not None and n and pool.success.mean() >= 0.5:
            k = min(k, rc.entrants)  # gains are rare and small: a few, each run thoroughly
        gen.alive = ranked_c[:k]
        gen.raced = list(gen.alive)
        for c in gen.alive:
            c.rules = apply_edit(self._rules, c.proposal.edit)
        gen.entered = len(gen.alive)
        gen.stage = 0
        gen.phase = "race" if gen.alive else "done"
        if gen.phase == "done":
            self._finish_race(gen)

    def _entrants(self, ranked_c: Sequence[_Candidate]) -> int:
        """How many candidates the episode budget lets enter: the cost of the race of the
        first K (survivors halving, each stage's runs doubling), counted on the
        best-ordered ones."""
        rc = self.config.racing
        sizes = np.array([c.screen.size for c in ranked_c], dtype=np.int64)
        best = 0
        for k in range(1, len(ranked_c) + 1):
            cost, alive, done = 0, k, 0
            for stage in range(rc.stages):
                runs = rc.first_runs * 2**stage
                cost += int(np.minimum(np.maximum(sizes[:alive] - done, 0), runs).sum())
                done += runs
                alive = max(1, (alive + 1) // 2)
            if cost > rc.episodes and best > 0:
                break
            best = k
        return best

    def _stage_done(self, gen: _Generation, evs: Sequence[Evaluation]) -> None:
        rc = self.config.racing
        pool = self.screen
        seeds = pool.seeds
        problems = pool.problems
        n = len(pool)
        for cand, ev in zip(gen.alive, evs, strict=True):
            pos = cand.next_runs(gen.stage, rc.first_runs, rest=gen.rest)
            gen.race_cost += int(pos.size)
            recs = records_of([problems[int(p)] for p in pos], [seeds[int(p)] for p in pos], ev)
            cand.gain += float(ev.credit.sum() - pool.credit[pos].sum())
            cand.done += int(pos.size)
            for p, r in zip(pos, recs, strict=True):
                cand.runs[int(p)] = r
        gen.alive.sort(key=lambda c: -c.estimate(n))
        left = sum(c.screen.size - c.done for c in gen.alive)
        if left and gen.stage < rc.stages - 1 and len(gen.alive) > 1:
            # halve, unless the rest of every survivor's problems fits the budget left
            if gen.race_cost + left > rc.episodes:
                gen.alive = gen.alive[: max(1, (len(gen.alive) + 1) // 2)]
            else:
                gen.rest = True
            gen.stage += 1
            return
        # the survivors run on the rest of their changed problems only if confirmed
        self._repairs = self._repaired(gen)
        gen.finalists = [c for c in gen.alive[: rc.finalists] if c.estimate(n) > 0]
        gen.best_gain = gen.alive[0].estimate(n) if gen.alive else None
        if not gen.finalists:
            gen.phase = "done"
            self._finish_race(gen)
            return
        half = np.zeros(len(self.confirm), dtype=bool)
        half[self.rng.permutation(len(self.confirm))[: len(self.confirm) // 2]] = True
        for c in gen.finalists:
            c.confirm = self.confirm.diverging(c.proposal.edit)
            c.halves = (c.confirm[half[c.confirm]], c.confirm[~half[c.confirm]])
        gen.half = 0
        gen.phase = "confirm"

    def _repaired(self, gen: _Generation) -> list[tuple[int, Rule]]:
        """Repairs for the next race (:mod:`zeigler.repair`): each raced insertion that
        helped somewhere, its rule narrowed toward the problems it helped, where that
        predicts more gain on the screening pool than the candidate had; the best
        ``RacingConfig.repairs``."""
        rc = self.config.racing
        if rc.repairs == 0:
            return []
        pool, schema, sensors = self.screen, self.task.schema, self._sensors()
        numbers = np.asarray(pool.problems, dtype=np.int64)
        out: list[tuple[float, int, int, Rule]] = []
        for k, c in enumerate(gen.raced):
            edit = c.proposal.edit
            if not isinstance(edit, Insert) or not c.runs:
                continue
            pos = np.array(sorted(c.runs), dtype=np.int64)
            gains = np.array([c.runs[int(p)].credit for p in pos]) - pool.credit[pos]
            if not (gains > 0).any():
                continue
            at = np.searchsorted(np.sort(c.screen), pos)  # every run problem is a changed one
            states = pool.table.states(c.first[at])
            fold = numbers[pos] % 2 == 0
            fix = validated_repair(edit.rule, schema, sensors, states, gains, fold)
            if fix is None or fix.predicted <= max(c.gain, 0.0) or fix.kept < rc.min_changed:
                continue
            out.append((fix.predicted, k, edit.index, fix.rule))
        out.sort(key=lambda t: (-t[0], t[1]))
        return [(at_, rule) for _, _, at_, rule in out[: rc.repairs]]

    def _confirmed(self, gen: _Generation, evs: Sequence[Evaluation]) -> None:
        """A confirmation half is in. After the first, a finalist goes on only if its
        paired z on that half is at least ``accept_z / 2`` (a real gain is about
        ``1/sqrt 2`` of its whole-pool z there); after the second, the best one whose z
        on the whole pool exceeds ``accept_z`` is accepted."""
        rc = self.config.racing
        pool = self.confirm
        seeds, problems = pool.seeds, pool.problems
        n = len(pool)
        for cand, ev in zip(gen.finalists, evs, strict=True):
            pos = _halves(cand)[gen.half]
            recs = records_of([problems[int(p)] for p in pos], [seeds[int(p)] for p in pos], ev)
            for p, r, c in zip(pos, recs, ev.credit, strict=True):
                cand.confirm_runs[int(p)] = r
                cand.confirm_diff[int(p)] = float(c - pool.credit[p])
            size = n // 2 if gen.half == 0 else n
            d = np.zeros(max(size, 1))
            d[: len(cand.confirm_diff)] = list(cand.confirm_diff.values())
            cand.z = paired_z(d)
            cand.confirm_gain = float(d.mean())
        rejected: list[_Candidate] = []
        if gen.half == 0:
            go = [c for c in gen.finalists if c.z >= rc.accept_z / 2]
            rejected = [c for c in gen.finalists if c not in go]
            if go:
                gen.best_z = max(c.z for c in gen.finalists)
                for c in rejected:
                    self._tabu[_digest(c.proposal.edit)] = gen.g
                gen.finalists = go
                gen.half = 1
                return
        best: _Candidate | None = None
        for cand in gen.finalists:
            changed = sum(1 for v in cand.confirm_diff.values() if v != 0.0)
            ok = gen.half == 1 and cand.z > rc.accept_z and changed >= rc.min_changed
            if ok and (best is None or cand.z > best.z):
                best = cand
        top = max(gen.finalists, key=lambda c: c.z)
        gen.best_z, gen.best_gain = top.z, top.confirm_gain
        nz = np.array([v for v in top.confirm_diff.values() if v != 0.0])
        gen.power = (int(nz.size), float(nz.std()) if nz.size > 1 else 0.0, len(pool))
        for cand in gen.finalists:
            if cand is not best:
                self._tabu[_digest(cand.proposal.edit)] = gen.g
        if best is not None:
            self._accept(gen, best)
        gen.phase = "done"
        self._finish_race(gen)

    def _accept(self, gen: _Generation, cand: _Candidate) -> None:
        """The candidate becomes the incumbent; its runs become the pools' records (the
        screening problems it changes but did not run on leave the pool; the rotation
        fills it up again)."""
        spos = sorted(cand.runs)
        self.screen.update(spos, [cand.runs[p] for p in spos])
        self.screen.remove([int(p) for p in cand.screen[cand.done :]])
        cpos = sorted(cand.confirm_runs)
        self.confirm.update(cpos, [cand.confirm_runs[p] for p in cpos])
        old = {rule_key(self.master.get(i).rule): i for i in self._ids}
        spare = {rule_key(e.rule): e.rule_id for e in self.master}
        ids = []
        for r in cand.rules:
            k = rule_key(r)
            rid = old.get(k)
            if rid is None:
                rid = spare.get(k)
            if rid is None:
                rid = self.master.add(r, gen.g, origin=cand.proposal.kind)
            self.master.set_rule(rid, r)
            ids.append(rid)
        self._ids = tuple(ids)
        self._rules = cand.rules
        self.best = self.seed.with_rules(cand.rules)
        self._tabu.clear()
        gen.accepted = cand

    def _finish_race(self, gen: _Generation) -> None:
        """Rotation, indexing, statistics and history once the race is decided."""
        rc = self.config.racing
        if gen.fresh:
            # the oldest confirmation problems move on to keep the pools' ratio and caps
            s, c = len(self.screen), len(self.confirm)
            move = max(self._screen_share(s + c) - s, c - rc.confirm_problems, 0)
            self.screen.extend(self.confirm.pop_oldest(move))
            self.screen.pop_oldest(max(0, len(self.screen) - rc.screen_problems))
        if gen.accepted is not None:
            self._index()
        self.best_cr = float(self.confirm.credit.mean()) if len(self.confirm) else self.best_cr
        if gen.accepted is not None or not self.history.entries:
            s_cr = float(self.screen.credit.mean())
            self.history.append(HistoryEntry(gen.g, s_cr, self._rules, self.best_cr, self._ids))
        self._record_credit()

    def _record_credit(self) -> None:
        """The thesis's statistics of the incumbent's rules on the confirmation pool
        (docs/design.md §5 step 2: C_ig, f_ig, utilization), so that ratings can be read."""
        pool = self.confirm
        if not len(pool) or not self._rules:
            return
        f = pool.firings(len(self._rules))
        total = pool.lengths
        c_ig = rule_credit(pool.credit, complexities(self._rules), f, total)
        uses = utilization(f, total).sum(axis=0)
        self.master.record(self._ids, c_ig.tolist(), f.sum(axis=0).tolist(), uses.tolist())

    def end_generation(self) -> GenerationReport:
        """Close the generation (after :meth:`ask` returned []) and report it."""
        gen = self._open
        if gen is None or gen.phase != "done":
            raise RuntimeError(f"{self.name}: the generation is not complete")
        self._open = None
        self.generation = gen.g
        self.steps += gen.steps
        weeded = self._weed()
        acc = gen.accepted
        race: dict[str, Any] = {
            "proposals": gen.proposals,
            "operators": dict(sorted(gen.kinds.items())),
            "entered": gen.entered,
            "finalists": len(gen.finalists),
            "episodes": gen.episodes,
            "spent": dict(sorted(gen.spent.items())),
            "confirm_changed": None if gen.power is None else gen.power[0],
            "confirm_sd": None if gen.power is None else round(gen.power[1], 3),
            "confirm_problems": None if gen.power is None else gen.power[2],
            "best_z": None if gen.best_z is None else round(gen.best_z, 3),
            "best_gain": None if gen.best_gain is None else round(gen.best_gain, 4),
        }
        if acc is not None:
            race["edit"] = describe_edit(acc.proposal.edit)
            race["operator"] = acc.proposal.kind
            race["z"] = round(acc.z, 3)
            race["gain"] = round(acc.confirm_gain, 4)
        success = float(self.confirm.success.mean()) if len(self.confirm) else None
        return GenerationReport(
            generation=gen.g,
            mode="race",
            cr=float(self.screen.credit.mean()) if len(self.screen) else 0.0,
            best_cr=self.best_cr,
            accepted=acc is not None,
            master_size=len(self.master),
            space_size=len(self._rules),
            weeded=weeded,
            new_rules=gen.entered,
            covering_rules=0,
            retest_cr=None if acc is None else self.best_cr,
            success=success,
            steps=gen.steps,
            race=race,
        )

    def _weed(self) -> int:
        """Keep the master set to ``max_population`` rules: the oldest rules outside the
        incumbent go first; the incumbent's rules are never weeded."""
        cap = self.config.max_population
        extra = len(self.master) - cap
        if extra <= 0:
            return 0
        inside = set(self._ids)
        out = [e.rule_id for e in self.master if e.rule_id not in inside][:extra]
        self.master.remove(out)
        return len(out)

    def step(self) -> GenerationReport:
        """One whole generation, evaluating in process (for tests and single use)."""
        from zeigler.task import evaluate_requests

        while reqs := self.ask():
            self.tell(evaluate_requests(reqs))
        return self.end_generation()

    # -- state ----------------------------------------------------------------------------------

    def state_dict(self, *, fragments: bool = False) -> dict[str, Any]:
        """The state between generations as JSON-able data. The pools are saved as their
        problem numbers; the incumbent's records are replayed when the state is loaded."""
        if self._open is not None:
            raise RuntimeError(f"{self.name}: cannot save in the middle of a generation")
        restore = self._restore_problems
        return {
            **self._state_head(STATE_FORMAT, rule_set_to_json(self.seed)),
            "rules": [rule_to_json(r) for r in self._rules],
            "rule_ids": list(self._ids),
            "master": self.master.to_json_fragment() if fragments else self.master.to_json(),
            "history": self.history.to_json_fragment() if fragments else self.history.to_json(),
            "best_cr": None if math.isinf(self.best_cr) else self.best_cr,
            "screen": list(restore[0]) if restore else list(self.screen.problems),
            "confirm": list(restore[1]) if restore else list(self.confirm.problems),
            "next_problem": self._next_problem,
            "offers": [
                {"label": label, "rules": [rule_to_json(r) for r in rules]}
                for rules, label in self._offers
            ],
            "repairs": [{"at": at, "rule": rule_to_json(r)} for at, r in self._repairs],
            "tabu": [[k, g] for k, g in sorted(self._tabu.items())],
            "steps": self.steps,
        }

    @classmethod
    def from_state_dict(cls, d: dict[str, Any], task: Task) -> Racer:
        """Rebuild a Racer from :meth:`state_dict`; it continues exactly where it stopped
        (its first round replays the incumbent on the pools' problems)."""
        from zeigler.master import rule_from_json

        if not isinstance(d, dict) or d.get("format") != STATE_FORMAT:
            raise ZeiglerError(f"not a saved racer state (expected format {STATE_FORMAT!r})")
        try:
            self = cls.__new__(cls)
            self._load_head(d, task)
            self._rules = tuple(rule_from_json(x) for x in d["rules"])
            self._ids = tuple(int(i) for i in d["rule_ids"])
            self.master = MasterRuleSet.from_json(d["master"])
            self.history = RuleHistory.from_json(d["history"])
            self.best = self.seed.with_rules(self._rules)
            self.best_cr = -math.inf if d["best_cr"] is None else float(d["best_cr"])
            screen = [int(k) for k in d["screen"]]
            confirm = [int(k) for k in d["confirm"]]
            self._restore_problems = (screen, confirm) if screen or confirm else None
            self.screen = ProblemPool()
            self.confirm = ProblemPool()
            self._next_problem = int(d["next_problem"])
            self._offers = [
                (tuple(rule_from_json(x) for x in o["rules"]), str(o["label"])) for o in d["offers"]
            ]
            self._repairs = [
                (int(x["at"]), rule_from_json(x["rule"])) for x in d.get("repairs", [])
            ]
            self._tabu = {str(k): int(g) for k, g in d["tabu"]}
            self.steps = int(d["steps"])
            self._open = None
            self._pending_fresh = ([], [])
        except (KeyError, TypeError, ValueError) as e:
            raise ZeiglerError(f"corrupt saved racer state: {e}") from e
        if len(self._ids) != len(self._rules) or any(i not in self.master for i in self._ids):
            raise ZeiglerError("corrupt saved racer state: the incumbent's rules are not in master")
        return self
