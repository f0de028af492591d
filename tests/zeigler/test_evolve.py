"""The generation loop (design.md §5) on small tasks: selection size, modes, D10 re-test, covering,
weeding, the first population, determinism and the saved state."""

from __future__ import annotations

import json
from collections.abc import Sequence

import numpy as np
import pytest

from rulelang.ast import Action, Condition, Rule, RuleSet, Setting
from rulelang.errors import ZeiglerError
from zeigler.config import ZeiglerConfig
from zeigler.evolve import Zeigler, normalised_strengths
from zeigler.task import Evaluation, PursuitTask, pursuit_schema

SMALL = ZeiglerConfig(
    max_population=120,
    problem_space_size=12,
    p_best=12,
    p_random=12,
    problems=12,
    retest_problems=24,
)


def seed_set() -> RuleSet:
    return RuleSet(PursuitTask().optimal_rules()[:2])


class ConstantTask:
    """Payoff depends on the problem seed only, never on the rules; records what it ran."""

    name = "constant"

    def __init__(self, cover: bool = False) -> None:
        self.schema = pursuit_schema()
        self.calls: list[tuple[tuple[Rule, ...], int]] = []
        self.cover = cover

    def evaluate(
        self, rules: Sequence[Rule], r0: Sequence[Rule], seeds: Sequence[np.random.SeedSequence]
    ) -> Evaluation:
        self.calls.append((tuple(rules), len(seeds)))
        payoff = np.array([np.random.default_rng(s).random() for s in seeds])
        new: tuple[Rule, ...] = ()
        if self.cover:
            new = (Rule((Condition("noise", 3, 3),), (Action((Setting("move", 1),)),)),)
        n = len(rules) + len(new)
        firings = np.ones((len(seeds), n), dtype=np.int64)
        return Evaluation(payoff, firings, firings.sum(axis=1), new, ())


def test_normalised_strengths() -> None:
    assert normalised_strengths({1: -10.0, 2: 0.0, 3: 30.0}) == {1: 0.0, 2: 0.25, 3: 1.0}
    assert normalised_strengths({4: 5.0}) == {4: 1.0}
    assert normalised_strengths({}) == {}


def test_first_population_and_first_space() -> None:
    z = Zeigler("p", seed_set(), PursuitTask(), SMALL, np.random.SeedSequence(1))
    assert len(z.master) == 120
    seeds = [e for e in z.master if e.origin == "seed"]
    assert [e.rule for e in seeds] == list(seed_set().rules)
    assert all(e.created == 0 for e in z.master)
    assert len(z.space_ids) == 12 and {e.rule_id for e in seeds} <= set(z.space_ids)
    # initial_space="seed": the first problem space is the seed set alone
    s = Zeigler(
        "p",
        seed_set(),
        PursuitTask(),
        SMALL.replace(initial_space="seed"),
        np.random.SeedSequence(1),
    )
    assert s.space_ids == tuple(e.rule_id for e in s.master if e.origin == "seed")


def test_every_generation_selects_exactly_m_master_rules_and_modes_alternate() -> None:
    z = Zeigler("p", seed_set(), PursuitTask(), SMALL, np.random.SeedSequence(2))
    modes = []
    for _ in range(12):
        report = z.step()
        modes.append(report.mode)
        m = min(len(z.best.rules), SMALL.problem_space_size)
        selected = z.space_ids[:m]
        assert len(set(selected)) == m and all(i in z.master for i in z.space_ids)
        assert report.space_size >= m or report.generation == 1
        assert report.master_size == len(z.master)
    assert modes[:4] == ["best", "experimental", "best", "experimental"]


def test_no_lucky_picks_a_rule_independent_task_never_accepts_after_generation_1() -> None:
    task = ConstantTask()
    z = Zeigler("c", seed_set(), task, SMALL, np.random.SeedSequence(3))
    reports = [z.step() for _ in range(15)]
    assert reports[0].accepted
    # training CRs fluctuate above the best-so-far, but the paired re-test shows no gain
    assert any(r.retest_cr is not None for r in reports[1:])
    assert not any(r.accepted for r in reports[1:])
    assert len(z.history) == 1


def test_accept_z_keeps_a_set_whose_re_test_gain_is_within_noise() -> None:
    loose = Zeigler("p", seed_set(), PursuitTask(), SMALL, np.random.SeedSequence(6))
    strict = Zeigler(
        "p", seed_set(), PursuitTask(), SMALL.replace(accept_z=1000.0), np.random.SeedSequence(6)
    )
    loose_reports = [loose.step() for _ in range(6)]
    strict_reports = [strict.step() for _ in range(6)]
    assert sum(r.accepted for r in loose_reports[1:]) > 0
    # same search, but no re-test gain is a thousand standard errors
    assert strict_reports[0].accepted and not any(r.accepted for r in strict_reports[1:])
    for bad in (-0.5, True, "1"):
        with pytest.raises(ZeiglerError):
            SMALL.replace(accept_z=bad)


def test_history_keeps_the_rules_with_the_strengths_they_ran_with() -> None:
    task = ConstantTask(cover=True)
    z = Zeigler("c", seed_set(), task, SMALL, np.random.SeedSequence(4))
    z.step()
    entry = z.history.entries[0]
    ran, n = task.calls[0]
    assert n == SMALL.problems
    cover = Rule((Condition("noise", 3, 3),), (Action((Setting("move", 1),)),))
    assert entry.rules == (*ran, cover)  # covering rules join the problem space
    assert z.best.rules == entry.rules
    assert z.best_rule_ids() == entry.rule_ids
    assert z.master.get(entry.rule_ids[-1]).origin == "cover"
    # later generations rewrite master strengths, never the history's
    for _ in range(4):
        z.step()
    assert z.history.entries[0].rules == (*ran, cover)
    assert [r.strength for r in z.history.entries[0].rules] == [r.strength for r in ran] + [0.0]


@pytest.mark.parametrize("source", ["rating", "utility"])
def test_strengths_are_normalised_values_in_the_next_space(source: str) -> None:
    cfg = SMALL.replace(strength_from=source)
    z = Zeigler("p", seed_set(), PursuitTask(), cfg, np.random.SeedSequence(5))
    for _ in range(3):
        z.step()
    values = {
        e.rule_id: (e.rating if source == "rating" else e.utility)
        for e in z.master
        if (e.rating if source == "rating" else e.utility) is not None
    }
    norm = normalised_strengths(values)  # type: ignore[arg-type]
    ids, rules = z.space_rules()
    checked = 0
    for i, r in zip(ids, rules, strict=True):
        if i in norm:
            assert r.strength == norm[i]
            checked += 1
    assert checked > 0
    assert all(0.0 <= r.strength <= 1.0 for r in rules)
    strengths = [r.strength for r in rules]
    assert strengths == sorted(strengths, reverse=True)


def test_firing_order_on_ties_keeps_the_seed_files_order() -> None:
    """Equal strengths: newer generation first, seed rules first and in file order, other
    rules of one generation the later-made first."""
    rules = PursuitTask().optimal_rules()[:3]
    z = Zeigler("p", RuleSet(rules), PursuitTask(), SMALL, np.random.SeedSequence(4))
    seed_ids = [e.rule_id for e in z.master if e.origin == "seed"]
    made = [e.rule_id for e in z.master if e.origin != "seed"][:2]
    later = z.master.add(rules[0], 1, origin="mutation")
    for i in (*seed_ids, *made, later):
        z.master.set_rule(i, z.master.get(i).rule.with_strength(0.5))
    z.space_ids = (made[0], *seed_ids[::-1], made[1], later)
    ids, _ = z.space_rules()
    assert ids == (later, *seed_ids, made[1], made[0])


def test_weeding_removes_rules() -> None:
    z = Zeigler("p", seed_set(), PursuitTask(), SMALL, np.random.SeedSequence(6))
    weeded = sum(z.step().weeded for _ in range(12))
    assert weeded > 0


def test_original_model_and_combines_into_sequences() -> None:
    cfg = SMALL.replace(model="original", and_combination=1.0)
    z = Zeigler("p", seed_set(), PursuitTask(), cfg, np.random.SeedSequence(7))
    for _ in range(4):
        z.step()
    made = [e for e in z.master if e.origin == "and"]
    assert made and all(len(e.rule.actions) >= 2 for e in made)
    # the original model trains on one fixed problem set
    assert [s.entropy for s in z.training_seeds(1)] == [s.entropy for s in z.training_seeds(9)]
    assert z.training_seeds(1)[0].spawn_key == z.training_seeds(9)[0].spawn_key
    modified = Zeigler("p", seed_set(), PursuitTask(), SMALL, np.random.SeedSequence(7))
    assert modified.training_seeds(1)[0].spawn_key != modified.training_seeds(2)[0].spawn_key
    assert not [e for e in modified.master if e.origin == "and"]


def test_same_seed_same_run_and_state_round_trip() -> None:
    def run(n: int) -> Zeigler:
        z = Zeigler("p", seed_set(), PursuitTask(), SMALL, np.random.SeedSequence(8))
        for _ in range(n):
            z.step()
        return z

    a, b = run(6), run(6)
    assert json.dumps(a.state_dict()) == json.dumps(b.state_dict())
    # stop after 3, save through JSON, restore, continue: identical to the straight run
    c = run(3)
    d = Zeigler.from_state_dict(json.loads(json.dumps(c.state_dict())), PursuitTask())
    for _ in range(3):
        d.step()
    assert json.dumps(d.state_dict()) == json.dumps(a.state_dict())
    other = Zeigler("p", seed_set(), PursuitTask(), SMALL, np.random.SeedSequence(9))
    other.step()
    assert json.dumps(other.state_dict()) != json.dumps(run(1).state_dict())


def test_feedback_inject_and_bad_states() -> None:
    z = Zeigler("p", seed_set(), PursuitTask(), SMALL, np.random.SeedSequence(10))
    z.step()
    rid = z.best_rule_ids()[0]
    before = z.master.get(rid).credit
    z.feedback([rid, 10**9], [2.5, 1.0])
    assert z.master.get(rid).feedback == 2.5 and z.master.get(rid).credit == before
    new = z.inject([Rule((Condition("offset", 0, 0),), (Action((Setting("move", 0),)),))])
    assert z.space_ids[-1] == new[0] and z.master.get(new[0]).origin == "merge"
    z.step()
    with pytest.raises(ZeiglerError):
        Zeigler.from_state_dict({"format": "other"}, PursuitTask())
    state = z.state_dict()
    state["space_ids"] = [10**9]
    with pytest.raises(ZeiglerError):
        Zeigler.from_state_dict(state, PursuitTask())


def test_task_shape_errors_are_reported() -> None:
    class Broken(ConstantTask):
        def evaluate(self, rules, r0, seeds):  # type: ignore[no-untyped-def]
            ev = super().evaluate(rules, r0, seeds)
            return Evaluation(ev.payoff, ev.firings[:, :1], ev.total)

    z = Zeigler("b", seed_set(), Broken(), SMALL, np.random.SeedSequence(11))
    with pytest.raises(ZeiglerError, match="expected firings"):
        z.step()


def test_pursuit_learns_quickly() -> None:
    cfg = SMALL.replace(problems=20, retest_problems=40)
    z = Zeigler("p", RuleSet(()), PursuitTask(), cfg, np.random.SeedSequence(12))
    first = z.step().best_cr
    for _ in range(40):
        z.step()
    held = np.random.SeedSequence(99).spawn(200)
    task = PursuitTask()
    best = task.evaluate(z.best.rules, (), held).credit.mean()
    assert z.best_cr > first + 10
    assert best > 50


def test_incumbent_strengths_keep_the_best_sets_strengths() -> None:
    """strength_from="incumbent": best-so-far rules run again with the strengths they
    ran with; every other selected rule ranks below the lowest of them."""
    cfg = SMALL.replace(strength_from="incumbent")
    z = Zeigler("p", seed_set(), PursuitTask(), cfg, np.random.SeedSequence(21))
    for _ in range(4):
        z.step()
        ids = z._best_ids  # aligned with z.best.rules (some may have been weeded since)
        kept = {i: r.strength for i, r in zip(ids, z.best.rules, strict=True) if i in z.master}
        floor = min(kept.values())
        for rid in z.space_ids:
            e = z.master.get(rid)
            if rid in kept:
                assert e.rule.strength == kept[rid]
            elif e.created < z.generation:  # selected (not made this generation)
                assert e.rule.strength <= floor
    with pytest.raises(ZeiglerError):
        ZeiglerConfig(strength_from="nonsense")  # type: ignore[arg-type]
