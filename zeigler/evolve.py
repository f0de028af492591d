"""One species' Zeigler adaptive system: the generation loop of design.md §5 (dissertation 3.2-3.3).

Per generation g: run the problem space r_g on the problems, assign credit to
its rules (and to the covering rules the engine made), compare its CR with the
best-so-far and, if better on training, re-test both on the same fresh problems
before accepting it (docs/design.md D10); weed every W generations; select r_{g+1} in the
alternate mode; generate new rules from it. All randomness comes from one
``SeedSequence``: problem seeds are derived from (kind, generation) so they do
not depend on how many numbers were drawn before, and the generator used for
selection and operators is part of the saved state.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from rulelang.ast import Rule, RuleSet
from rulelang.errors import ZeiglerError
from zeigler.credit import (
    complexities,
    paired_gain_significant,
    rule_credit,
    rule_firings,
    rule_set_performance,
    utilization,
)
from zeigler.history import HistoryEntry, RuleHistory
from zeigler.learner import SpeciesLearner
from zeigler.master import MasterRule, MasterRuleSet, rule_set_to_json
from zeigler.operators import generate_rules, rule_key
from zeigler.population import initial_population
from zeigler.report import GenerationReport
from zeigler.rundir import Fragment, canonical
from zeigler.selection import select
from zeigler.task import EvalRequest, Evaluation, Task, evaluate_requests
from zeigler.weeding import weed

__all__ = ["STATE_FORMAT", "GenerationReport", "Zeigler", "normalised_strengths"]

#: /2: seed rules fire in their file's order on equal strengths (a state of format /1
#: would not resume as it ran)
STATE_FORMAT = "zeigler-species/2"

Mode = Literal["best", "experimental"]

# spawn-key tags of the derived seed sequences
_RNG, _TRAIN, _RETEST = 0, 1, 2
#: decimals kept in a written strength (so that a printed rule file reads back exactly)
STRENGTH_DECIMALS = 4


@dataclass(slots=True)
class _Pending:
    """A generation between :meth:`Zeigler.begin` and :meth:`Zeigler.conclude`."""

    g: int
    ids: tuple[int, ...]
    rules: tuple[Rule, ...]
    ev: Evaluation | None = None
    all_ids: tuple[int, ...] = ()
    all_rules: tuple[Rule, ...] = ()
    cr: float = 0.0
    n_covers: int = 0
    retest: Literal["", "first", "paired"] = ""


@dataclass(slots=True)
class _Rounds:
    """Where the open generation is in its ask/tell rounds."""

    asked: int = 0
    retests: list[EvalRequest] = field(default_factory=list)
    results: list[Evaluation] = field(default_factory=list)
    steps: int = 0


def normalised_strengths(ratings: dict[int, float]) -> dict[int, float]:
    """Ratings mapped linearly onto 0..1 (lowest -> 0, highest -> 1), rounded (design.md D7)."""
    if not ratings:
        return {}
    lo, hi = min(ratings.values()), max(ratings.values())
    span = hi - lo
    if span <= 0.0:
        return dict.fromkeys(ratings, 1.0)
    return {i: round((r - lo) / span, STRENGTH_DECIMALS) for i, r in ratings.items()}


def _firing_key(e: MasterRule) -> tuple[float, int, bool, int]:
    """Sort key of a problem space's firing order (:meth:`Zeigler.space_rules`)."""
    seed = e.origin == "seed"
    return (-e.rule.strength, -e.created, not seed, e.rule_id if seed else -e.rule_id)


class Zeigler(SpeciesLearner):
    """One species evolving under Zeigler's adaptive system (docs/design.md §5).

    Attributes:
        name: species name.
        generation: number of completed generations.
        master: the master rule set R_g with statistics.
        history: best-so-far rule sets, oldest first.
        best: the best-so-far rule set with the strengths it ran with (header kept).
        best_cr: best-so-far CR on re-test problems (pooled over its re-tests).
        space_ids: master ids of the next problem space r_{g+1}.
    """

    _RNG_KEY = (_RNG, 0)

    def _start(self) -> None:
        """The seed's R0, the initial population in the master set and the first problem
        space r_1 (docs/design.md §5)."""
        seed, config = self.seed, self.config
        self.r0: tuple[Rule, ...] = tuple(seed.rules)
        self.best: RuleSet = seed.with_rules(())
        self._best_ids: tuple[int, ...] = ()
        self.best_cr = -math.inf
        self._best_sum = 0.0
        self._best_n = 0
        self._mode: Mode = "best"
        self._pending: _Pending | None = None
        self._rounds = _Rounds()
        self._seed_text: tuple[RuleSet, str] | None = None  # the seed's JSON, for checkpoints

        population = initial_population(
            seed.rules,
            self.task.schema,
            config.max_population,
            self.rng,
            max_conditions=config.max_conditions,
            max_span=config.max_span,
        )
        n_seed = len(seed.rules)
        ids = [
            self.master.add(r, 0, origin="seed" if k < n_seed else "random")
            for k, r in enumerate(population)
        ]
        seed_ids, random_ids = ids[:n_seed], ids[n_seed:]
        room = max(config.problem_space_size - len(seed_ids), 0)
        if config.initial_space == "seed" and seed_ids:
            room = 0
        take = min(room, len(random_ids))
        picked = sorted(int(j) for j in self.rng.choice(len(random_ids), size=take, replace=False))
        self.space_ids: tuple[int, ...] = tuple(seed_ids) + tuple(random_ids[j] for j in picked)

    # --- seeds ----------------------------------------------------------------------------------

    def training_seeds(self, generation: int) -> list[np.random.SeedSequence]:
        """Problem seeds of a generation: fixed for the original model, fresh for the modified."""
        g = 0 if self.config.model == "original" else generation
        return self._derive(_TRAIN, g).spawn(self.config.problems)

    def retest_seeds(self, generation: int) -> list[np.random.SeedSequence]:
        """Fresh re-test problem seeds of a generation (never used for training)."""
        return self._derive(_RETEST, generation).spawn(self.config.retest_problems)

    # --- the generation -------------------------------------------------------------------------

    def space_rules(self) -> tuple[tuple[int, ...], tuple[Rule, ...]]:
        """The next problem space in firing order: strength high to low; on ties the newer
        rule first, seed rules before other rules of their generation and in the seed
        file's order, other rules of one generation the later-made first
        (docs/fidelity.md "First population")."""
        entries = [self.master.get(i) for i in self.space_ids]
        entries.sort(key=_firing_key)
        return tuple(e.rule_id for e in entries), tuple(e.rule for e in entries)

    def step(self) -> GenerationReport:
        """Run one full generation (docs/design.md §5 steps 1-6) and return its report."""
        while reqs := self.ask():
            self.tell(evaluate_requests(reqs))
        return self.end_generation()

    # A generation in three phases, so that a coordinator can evaluate the requests of
    # many instances together (zeigler.coevolve): begin -> absorb -> conclude. The same
    # as rounds of requests (the protocol both learners share): ask -> tell, ... ->
    # end_generation.

    def ask(self) -> list[EvalRequest]:
        """The requests of the generation's next round (the run of r_g, then its
        re-tests); [] when the generation only has to be concluded."""
        rd = self._rounds
        if rd.asked == 0:
            rd.asked = 1
            return [self.begin()]
        if rd.asked == 1:
            rd.asked = 2
            return list(rd.retests)
        return []

    def tell(self, evs: Sequence[Evaluation]) -> None:
        """The results of the last :meth:`ask`'s requests, in order."""
        rd = self._rounds
        rd.steps += sum(int(ev.steps.sum()) for ev in evs if ev.steps is not None)
        if rd.asked == 1:
            rd.retests = self.absorb(evs[0])
        elif rd.asked == 2:
            rd.results = list(evs)
        else:
            raise RuntimeError(f"{self.name}: tell without an ask")

    def end_generation(self) -> GenerationReport:
        """Conclude the generation whose rounds are done (:meth:`conclude`)."""
        rd, self._rounds = self._rounds, _Rounds()
        report = self.conclude(rd.results)
        return dataclasses.replace(report, steps=rd.steps)

    def begin(self) -> EvalRequest:
        """Phase 1: the request to run the problem space r_g on the generation's problems."""
        if self._pending is not None:
            raise RuntimeError(f"{self.name}: generation {self._pending.g} is still open")
        g = self.generation + 1
        ids, rules = self.space_rules()
        self._pending = _Pending(g, ids, rules)
        return EvalRequest(self.task, rules, self.r0, tuple(self.training_seeds(g)))

    def absorb(self, ev: Evaluation) -> list[EvalRequest]:
        """Phase 2: credit r_g's rules (docs/design.md §5 step 2); returns the D10 re-test requests
        (none, r_g's alone for the first generation, or r_g's and the incumbent's)."""
        pend = self._pending
        if pend is None or pend.ev is not None:
            raise RuntimeError(f"{self.name}: absorb without an open generation")
        g, ids, rules = pend.g, pend.ids, pend.rules
        self._check(ev, len(rules))
        # covering rules join the master set and the problem space
        cover_ids = tuple(self.master.add(r, g, origin="cover") for r in ev.new_rules)
        present = {rule_key(e.rule) for e in self.master} if ev.reintroduced else set()
        for k in ev.reintroduced:  # R0 rules that got the system out of a frozen state
            if rule_key(self.r0[k]) not in present:
                self.master.add(self.r0[k], g, origin="r0")
                present.add(rule_key(self.r0[k]))
        all_ids = ids + cover_ids
        all_rules = rules + tuple(ev.new_rules)
        c_ig = rule_credit(ev.credit, complexities(all_rules), ev.firings, ev.total)
        f_ig = rule_firings(ev.firings)
        uses = utilization(ev.firings, ev.total).sum(axis=0)
        self.master.record(all_ids, c_ig.tolist(), f_ig.tolist(), uses.tolist())
        cr = rule_set_performance(ev.credit)
        pend.ev, pend.all_ids, pend.all_rules, pend.cr = ev, all_ids, all_rules, cr
        pend.n_covers = len(cover_ids)
        n = self.config.retest_problems
        if n and not self.history.entries:
            pend.retest = "first"
            return [EvalRequest(self.task, all_rules, self.r0, tuple(self.retest_seeds(g)))]
        if n and self.history.entries and cr > self.best_cr:
            pend.retest = "paired"
            seeds = tuple(self.retest_seeds(g))
            return [
                EvalRequest(self.task, all_rules, self.r0, seeds),
                EvalRequest(self.task, self.best.rules, self.r0, seeds),
            ]
        return []

    def conclude(self, retests: Sequence[Evaluation]) -> GenerationReport:
        """Phase 3: best-so-far (D10), weeding, selection of r_{g+1}, new rules (steps 3-6)."""
        pend = self._pending
        if pend is None or pend.ev is None:
            raise RuntimeError(f"{self.name}: conclude before absorb")
        want = {"": 0, "first": 1, "paired": 2}[pend.retest]
        if len(retests) != want:
            raise ValueError(f"{self.name}: {want} re-tests expected, {len(retests)} given")
        cfg = self.config
        g, mode, cr, ev = pend.g, self._mode, pend.cr, pend.ev
        all_ids, all_rules = pend.all_ids, pend.all_rules
        # 3. best-so-far, re-tested on fresh problems (D10)
        accepted, retest_cr = self._consider(g, cr, all_ids, all_rules, [r.credit for r in retests])
        # 4. weeding
        weeded: tuple[int, ...] = ()
        if g % cfg.weeding_period == 0:
            weeded = weed(self.master, g, cfg.weeding_k, cfg.incubation)
        # 5. selection of r_{g+1}
        next_mode: Mode = "experimental" if mode == "best" else "best"
        m = min(len(self.best.rules), cfg.problem_space_size, len(self.master))
        ratings = {e.rule_id: e.rating for e in self.master}
        incumbent = self.best_rule_ids() if cfg.best_mode == "incumbent" else None
        selected = select(next_mode, ratings, m, cfg.p_best, cfg.p_random, self.rng, incumbent)
        strengths = normalised_strengths(self._strength_values())
        if cfg.strength_from == "incumbent":
            strengths = self._incumbent_strengths(strengths)
        for i in selected:
            e = self.master.get(i)
            if i in strengths:
                self.master.set_rule(i, e.rule.with_strength(strengths[i]))
            elif cfg.new_rule_strength == "zero" and e.rule.strength != 0.0:
                self.master.set_rule(i, e.rule.with_strength(0.0))
        # 6. new rules from r_{g+1}
        sel_rules = [self.master.get(i).rule for i in selected]
        new = generate_rules(
            sel_rules,
            self.task.schema,
            self.rng,
            crossover_pairs=cfg.crossover_pairs,
            mutation=cfg.mutation,
            and_combination=cfg.and_combination if cfg.model == "original" else 0.0,
        )
        new_ids = []
        for nr in new:
            rule = nr.rule if cfg.new_rule_strength == "parent" else nr.rule.with_strength(0.0)
            new_ids.append(self.master.add(rule, g, origin=nr.origin))
        self.space_ids = tuple(selected) + tuple(new_ids)
        self._mode = next_mode
        self.generation = g
        self._pending = None
        return GenerationReport(
            generation=g,
            mode=mode,
            cr=cr,
            best_cr=self.best_cr,
            accepted=accepted,
            master_size=len(self.master),
            space_size=len(all_rules),
            weeded=len(weeded),
            new_rules=len(new_ids),
            covering_rules=pend.n_covers,
            retest_cr=retest_cr,
            success=None if ev.success is None else float(np.mean(ev.success)),
        )

    def _incumbent_strengths(self, normalised: dict[int, float]) -> dict[int, float]:
        """Best-so-far rules keep the strengths they ran with; others rank below them."""
        kept = {
            rid: r.strength
            for rid, r in zip(self._best_ids, self.best.rules, strict=False)
            if rid in self.master
        }
        floor = min(kept.values(), default=1.0)
        out = {rid: round(v * floor, STRENGTH_DECIMALS) for rid, v in normalised.items()}
        out.update(kept)
        return out

    def _strength_values(self) -> dict[int, float]:
        """The values strengths are normalised from (design.md D7, ``config.strength_from``)."""
        out: dict[int, float] = {}
        for e in self.master:
            v = e.rating if self.config.strength_from == "rating" else e.utility
            if v is not None:
                out[e.rule_id] = v
        return out

    def _check(self, ev: Evaluation, n_rules: int) -> None:
        p = self.config.problems
        want = (p, n_rules + len(ev.new_rules))
        if ev.firings.shape != want or ev.payoff.shape != (p,) or ev.total.shape != (p,):
            raise ZeiglerError(
                f"task {self.task.name!r} returned firings {ev.firings.shape}, payoff "
                f"{ev.payoff.shape}, total {ev.total.shape}; expected firings {want}"
            )

    def _consider(
        self,
        g: int,
        cr: float,
        ids: tuple[int, ...],
        rules: tuple[Rule, ...],
        retest: Sequence[np.ndarray],
    ) -> tuple[bool, float | None]:
        """Accept r_g as best-so-far if it beats it on training and then on a paired re-test
        (``retest``: r_g's re-test credits C_p, then the incumbent's on the same problems,
        as :meth:`absorb` asked). With ``accept_z`` > 0 the paired gain must also exceed
        ``accept_z`` standard errors of the per-problem differences (D10)."""
        n = self.config.retest_problems
        if not self.history.entries:
            first = rule_set_performance(retest[0]) if n else cr
            self._accept(g, cr, first, ids, rules, n)
            return True, (first if n else None)
        if not cr > self.best_cr:
            return False, None
        if n == 0:
            self._accept(g, cr, cr, ids, rules, 0)
            return True, None
        cand, incumbent = (rule_set_performance(r) for r in retest)
        if paired_gain_significant(retest[0], retest[1], self.config.accept_z):
            self._accept(g, cr, cand, ids, rules, n)
            return True, cand
        self._best_sum += incumbent * n
        self._best_n += n
        self.best_cr = self._best_sum / self._best_n
        return False, cand

    def _accept(
        self,
        g: int,
        cr: float,
        retest: float,
        ids: tuple[int, ...],
        rules: tuple[Rule, ...],
        n: int,
    ) -> None:
        self.history.append(HistoryEntry(g, cr, rules, retest, ids))
        self.best = self.seed.with_rules(rules)
        self._best_ids = ids
        self.best_cr = retest
        self._best_sum = retest * n
        self._best_n = n

    # --- coevolution hooks ------------------------------------------------------------------------

    def feedback(self, rule_ids: Sequence[int], credit: Sequence[float]) -> None:
        """Add collaboration credit to master rules (design.md §6); weeded rules are skipped."""
        if len(rule_ids) != len(credit):
            raise ValueError("rule_ids and credit differ in length")
        for rid, c in zip(rule_ids, credit, strict=True):
            self.master.add_credit(int(rid), float(c))

    def inject(self, rules: Sequence[Rule], origin: str = "merge") -> tuple[int, ...]:
        """Add ``rules`` to the master set (created now) and to the next problem space."""
        ids = tuple(self.master.add(r, self.generation, origin=origin) for r in rules)
        self.space_ids = self.space_ids + ids
        return ids

    def best_rule_ids(self) -> tuple[int, ...]:
        """Master ids of the best-so-far set's rules that are still in the master set."""
        return tuple(i for i in self._best_ids if i in self.master)

    # --- state ----------------------------------------------------------------------------------

    def state_dict(self, *, fragments: bool = False) -> dict[str, Any]:
        """The complete state as JSON-able data (big integers as decimal strings).

        ``fragments``: the master set as a ready :class:`~zeigler.rundir.Fragment` of
        JSON text (for :func:`zeigler.rundir.dumps`; the checkpoint of every generation).
        """
        seed = self._seed_fragment() if fragments else rule_set_to_json(self.seed)
        return {
            **self._state_head(STATE_FORMAT, seed),
            "mode": self._mode,
            "master": self.master.to_json_fragment() if fragments else self.master.to_json(),
            "history": self.history.to_json_fragment() if fragments else self.history.to_json(),
            "best_ids": list(self._best_ids),
            "best_cr": None if math.isinf(self.best_cr) else self.best_cr,
            "best_sum": self._best_sum,
            "best_n": self._best_n,
            "space_ids": list(self.space_ids),
        }

    def _seed_fragment(self) -> Fragment:
        cached = self._seed_text
        if cached is None or cached[0] is not self.seed:
            cached = self._seed_text = (self.seed, canonical(rule_set_to_json(self.seed)))
        return Fragment(cached[1])

    @classmethod
    def from_state_dict(cls, d: dict[str, Any], task: Task) -> Zeigler:
        """Rebuild a Zeigler from :meth:`state_dict` output; continues exactly where it stopped."""
        if not isinstance(d, dict) or d.get("format") != STATE_FORMAT:
            raise ZeiglerError(f"not a saved species state (expected format {STATE_FORMAT!r})")
        try:
            self = cls.__new__(cls)
            self._load_head(d, task)
            self.r0 = tuple(self.seed.rules)
            mode = d["mode"]
            if mode not in ("best", "experimental"):
                raise ZeiglerError(f"bad selection mode {mode!r} in saved state")
            self._mode = mode
            self.master = MasterRuleSet.from_json(d["master"])
            self.history = RuleHistory.from_json(d["history"])
            self._best_ids = tuple(int(i) for i in d["best_ids"])
            last = self.history.best
            self.best = self.seed.with_rules(last.rules if last else ())
            self.best_cr = -math.inf if d["best_cr"] is None else float(d["best_cr"])
            self._best_sum = float(d["best_sum"])
            self._best_n = int(d["best_n"])
            self.space_ids = tuple(int(i) for i in d["space_ids"])
            self._pending = None
            self._rounds = _Rounds()
            self._seed_text = None
        except (KeyError, TypeError, ValueError) as e:
            raise ZeiglerError(f"corrupt saved species state: {e}") from e
        for i in self.space_ids:
            if i not in self.master:
                raise ZeiglerError(f"corrupt saved species state: space rule {i} not in master")
        return self
