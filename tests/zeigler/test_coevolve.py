"""The coevolution coordinator (design.md §6) on the toy pursuit task, and the joint controller."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest

from rulelang.ast import Action, Condition, Header, Rule, RuleSet, Setting
from rulelang.errors import ZeiglerError
from zeigler.coevolve import (
    Coevolution,
    CoevolutionConfig,
    JointController,
    held_out_seeds,
    report_line,
)
from zeigler.config import ZeiglerConfig
from zeigler.merge import Representative, Source
from zeigler.species import COLLABORATION, SpeciesSpec
from zeigler.task import PursuitTask


def move_rule(lo: int, hi: int, move: int, strength: float = 0.5) -> Rule:
    return Rule((Condition("offset", lo, hi),), (Action((Setting("move", move),)),), strength)


def spec(name: str, rules: Sequence[Rule]) -> SpeciesSpec:
    return SpeciesSpec(name, "pursuit", RuleSet(tuple(rules), Header(name, "pursuit")), "", name)


class PursuitStates:
    """A fake state collector: random pursuit states drawn from the problem seeds."""

    def __init__(self) -> None:
        self.calls: list[list[Representative]] = []

    def collect(
        self, representatives: Sequence[Representative], seeds: Sequence[np.random.SeedSequence]
    ) -> list[dict[str, int]]:
        self.calls.append(list(representatives))
        out = []
        for s in seeds:
            rng = np.random.default_rng(s)
            out += [
                {"offset": int(rng.integers(-2, 3)), "noise": int(rng.integers(0, 4))}
                for _ in range(5)
            ]
        return out


#: the dissertation's loop (the racing learner's coevolution: test_coevolve_racing.py)
CONFIG = ZeiglerConfig(
    model="modified",
    max_population=40,
    problem_space_size=6,
    p_best=4,
    p_random=4,
    problems=6,
    retest_problems=6,
)
LEFT = spec("left", [move_rule(-2, -1, -1), move_rule(0, 0, 0, 0.2)])
RIGHT = spec("right", [move_rule(1, 2, 1), move_rule(-2, 2, 0, 0.1)])


def make(seed: int = 3, **coevo: object) -> tuple[Coevolution, PursuitStates]:
    task = PursuitTask(max_step=10)
    collector = PursuitStates()
    co = Coevolution(
        [LEFT, RIGHT],
        {"pursuit": task, "combined": task},
        CONFIG,
        CoevolutionConfig(merge_problems=3, **coevo),  # type: ignore[arg-type]
        seed,
        collector,
    )
    return co, collector


def test_first_generation_seeds_the_collaboration_with_provenance() -> None:
    co, collector = make()
    rep = co.step()
    assert rep.generation == 1 and co.generation == 1
    assert [n for n, _ in rep.species] == ["left", "right"]
    # The collaboration runs one generation behind: made by the merge, not yet run.
    assert rep.collaboration is None and co.last_merge is not None and co.collaboration_pending
    assert len(collector.calls) == 1
    assert co.collaboration is not None and co.collaboration.generation == 0
    fin = co.finish()
    assert fin is not None and fin.collaboration is not None and fin.merge is not None
    assert fin.collaboration.generation == 1 and not co.collaboration_pending
    assert co.finish() is None
    # Every merged rule is in the collaboration's master set with the sources it came from,
    # and each source is a rule id of that species' best-so-far set.
    assert co.provenance
    best = {n: set(z.history.entries[-1].rule_ids) for n, z in co.species.items()}
    for rid, srcs in co.provenance.items():
        assert rid in co.collaboration.master
        assert co.collaboration.master.get(rid).origin == "seed"
        for s in srcs:
            assert s.key in best[s.species]


def test_remerge_only_when_a_best_so_far_changed() -> None:
    co, collector = make()
    merges = 0
    previous = None
    for _ in range(6):
        rep = co.step()
        changed = any(r.accepted for _, r in rep.species)
        assert (co.last_merge is not None) == (changed or rep.generation == 1)
        assert rep.merge is previous  # reported with the collaboration generation it fed
        previous = co.last_merge
        merges += co.last_merge is not None
    assert len(collector.calls) == merges


def test_remerge_reseeds_the_collaborations_next_problem_space() -> None:
    co, collector = make(remerge="every")
    co.step()
    collab = co.collaboration
    assert collab is not None
    ran: list[list[Rule]] = []
    begin = collab.begin

    def spy() -> object:
        ran.append([collab.master.get(i).rule for i in collab.space_ids])
        return begin()

    co.step()  # the collaboration's generation 1 runs, then the re-merge of generation 2
    assert co.last_merge is not None and len(collector.calls) == 2
    collab.begin = spy  # type: ignore[method-assign]
    co.finish()  # its generation 2 runs on the re-merged set
    merged = co.merged_set(2)  # the same representatives and merge problems again
    assert [(r.conditions, r.actions, r.strength) for r in ran[0]] == [
        (m.rule.conditions, m.rule.actions, m.rule.strength) for m in merged.rules
    ]


def test_reseed_sets_the_space_to_the_merged_rules() -> None:
    co, _ = make()
    co.step()
    collab = co.collaboration
    assert collab is not None
    merged = co.merged_set()
    existing = {
        (collab.master.get(r).rule.conditions, collab.master.get(r).rule.actions): r
        for r in co.provenance
    }
    new = co._reseed(collab, merged, existing)
    space = [collab.master.get(i).rule for i in collab.space_ids]
    assert [(r.conditions, r.actions, r.strength) for r in space] == [
        (m.rule.conditions, m.rule.actions, m.rule.strength) for m in merged.rules
    ]
    assert new == sum(
        1 for m in merged.rules if (m.rule.conditions, m.rule.actions) not in existing
    )


def test_strengths_follow_the_joint_order_or_the_credit() -> None:
    joint, _ = make()
    credit, _ = make(strengths="credit")
    joint.step()
    credit.step()
    j, c = joint.merged_set(), credit.merged_set()
    assert sorted(m.credit for m in j.rules) == sorted(m.credit for m in c.rules)
    assert all(m.rule.strength == pytest.approx(m.credit) for m in c.rules)
    n = len(j.rules)
    assert [m.rule.strength for m in j.rules] == [round(1 - k / n, 4) for k in range(n)]


def test_remerge_every_generation_injects_when_not_reseeding() -> None:
    co, collector = make(remerge="every", reseed=False)
    co.step()
    assert co.collaboration is not None
    before = set(co.collaboration.master.ids())
    co.step()
    merge = co.last_merge
    assert len(collector.calls) == 2 and merge is not None
    new = [e for e in co.collaboration.master if e.rule_id not in before and e.origin == "merge"]
    assert len(new) == merge.injected
    # Injected rules ran (or will run) in the collaboration and carry provenance.
    for e in new:
        assert e.rule_id in co.provenance


def test_feedback_moves_collaboration_credit_to_the_source_rules() -> None:
    co, _ = make()
    co.step()
    collab = co.collaboration
    assert collab is not None
    rid, srcs = next(iter(co.provenance.items()))
    # Credit 60 earned by one merged rule this generation; the others earned nothing.
    before = {r: collab.master.get(r).credit for r in co.provenance}
    collab.master.get(rid).credit += 60.0
    species_before = {
        (s.species, s.key): co.species[s.species].master.get(s.key).feedback for s in srcs
    }
    fed = co._feedback(before)
    per_species = {s.species for s in srcs}
    assert fed == pytest.approx(60.0 * len(per_species))
    for s in srcs:
        share = 60.0 / sum(1 for t in srcs if t.species == s.species)
        got = co.species[s.species].master.get(s.key).feedback - species_before[(s.species, s.key)]
        assert got == pytest.approx(share)


def test_feedback_weight_scales_and_zero_switches_it_off() -> None:
    co, _ = make(feedback_weight=0.0)
    co.step()
    collab = co.collaboration
    assert collab is not None
    before = {r: collab.master.get(r).credit for r in co.provenance}
    for r in co.provenance:
        collab.master.get(r).credit += 10.0
    assert co._feedback(before) == 0.0


def test_feedback_skips_rules_weeded_from_the_collaboration() -> None:
    co, _ = make()
    co.step()
    collab = co.collaboration
    assert collab is not None
    rid = next(iter(co.provenance))
    collab.master.remove([rid])
    co._feedback({})
    assert rid not in co.provenance


def test_runs_are_reproducible_and_resume_exactly() -> None:
    a, _ = make(seed=11)
    b, _ = make(seed=11)
    for _ in range(3):
        a.step()
        b.step()
    assert a.state_dict() == b.state_dict()
    task = PursuitTask(max_step=10)
    c = Coevolution.from_state_dict(
        a.state_dict(),
        [LEFT, RIGHT],
        {"pursuit": task, "combined": task},
        CONFIG,
        CoevolutionConfig(merge_problems=3),
        11,
        PursuitStates(),
    )
    ra, rc = a.step(), c.step()
    assert report_line("x", ra.species[0][1]) == report_line("x", rc.species[0][1])
    assert a.state_dict() == c.state_dict()


def test_a_checkpoint_of_other_species_is_refused() -> None:
    a, _ = make()
    a.step()
    task = PursuitTask(max_step=10)
    other = spec("other", [move_rule(-2, 2, 0)])
    with pytest.raises(Exception, match="species"):
        Coevolution.from_state_dict(
            a.state_dict(),
            [LEFT, other],
            {"pursuit": task, "combined": task},
            CONFIG,
            CoevolutionConfig(),
            3,
            PursuitStates(),
        )


def test_one_species_evolves_alone() -> None:
    task = PursuitTask(max_step=10)
    co = Coevolution([LEFT], {"pursuit": task}, CONFIG, CoevolutionConfig(), 5)
    rep = co.step()
    assert rep.collaboration is None and co.collaboration is None
    assert co.state_dict()["collaboration"] is None


def test_history_line_is_json_and_named() -> None:
    co, _ = make()
    co.step()
    rep = co.finish()
    assert rep is not None and rep.collaboration is not None
    line = report_line(COLLABORATION, rep.collaboration, {"wall_s": 0.5})
    assert line["species"] == COLLABORATION and line["generation"] == 1
    assert isinstance(line["cr"], float) and line["wall_s"] == 0.5


def test_held_out_seeds_differ_from_training_seeds() -> None:
    held = {tuple(s.generate_state(2)) for s in held_out_seeds(3, 20)}
    co, _ = make(seed=3)
    train = set()
    for z in co.species.values():
        for g in range(1, 4):
            train |= {tuple(s.generate_state(2)) for s in z.training_seeds(g)}
            train |= {tuple(s.generate_state(2)) for s in z.retest_seeds(g)}
    assert held and not held & train


def test_joint_controller_performs_the_merged_action_and_records_states() -> None:
    sensors = ("speed", "asonar_1")
    avoid = Representative(
        "avoid",
        (
            Rule(
                (Condition("asonar_1", 0, 50),),
                (Action((Setting("change_in_angle", 10), Setting("change_in_speed", -5))),),
                0.9,
            ),
        ),
        (4,),
        0.7,
    )
    track = Representative(
        "track",
        (
            Rule(
                (Condition("speed", 0, 20),),
                (Action((Setting("change_in_angle", -10), Setting("change_in_speed", -5))),),
                0.5,
            ),
        ),
        (2,),
        0.4,
    )
    jc = JointController([avoid, track], sensors, record=True)
    obs = np.array([[10, 30], [30, 30], [10, 100], [30, 100]])
    act = jc.act(obs, np.array([True, True, True, False]))
    # row 0: both fire, angle contradicts -> fitter avoid's +10, speed agrees -5
    # row 1: only avoid; row 2: only track; row 3: inactive (ignored, not recorded)
    assert act[:3].tolist() == [[-5, 10], [-5, 10], [-5, -10]]
    assert jc.recorded_states() == [
        {"speed": 10, "asonar_1": 30},
        {"speed": 30, "asonar_1": 30},
        {"speed": 10, "asonar_1": 100},
    ]
    assert Source("avoid", 4) < Source("track", 2)


def test_fitness_in_the_merge_is_the_payoff_on_the_combined_task() -> None:
    co, _ = make()
    co.step()
    task = co.tasks["combined"]
    seeds = np.random.SeedSequence(3, spawn_key=(2, co.generation)).spawn(3)
    want = max(
        float(np.mean(task.evaluate(r.rules, r.rules, seeds).payoff)) for r in co.representatives()
    )
    assert co.merged_set().fitness == pytest.approx(want)
    own, _ = make(fitness="own")
    own.step()
    assert own.merged_set().fitness == pytest.approx(
        max(z.best_cr for z in own.species.values()) / 100
    )


def test_fallback_rules_act_as_r0_did_in_frozen_states() -> None:
    from rulelang.engine import Engine
    from zeigler.coevolve import fallback_rules
    from zeigler.task import pursuit_schema

    schema = pursuit_schema()
    rng = np.random.default_rng(5)

    def some_rules(n: int) -> list[Rule]:
        out = []
        for _ in range(n):
            lo = int(rng.integers(-2, 3))
            hi = int(rng.integers(lo, 3))
            out.append(move_rule(lo, hi, int(rng.integers(-1, 2)), float(rng.integers(0, 3)) / 2))
        return out

    for _ in range(30):
        r0 = some_rules(5)
        best = [*some_rules(2), r0[0].with_strength(0.7)]
        fb = fallback_rules(best, r0)
        assert all(r.strength == 0.0 for r in fb)
        assert len(fb) == len(
            {(r.conditions, r.actions) for r in r0} - {(r.conditions, r.actions) for r in best}
        )
        trained = Engine(best, schema, r0=r0)
        alone = Engine([*best, *fb], schema, r0=[*best, *fb])
        for offset in range(-2, 3):
            state = {"offset": offset, "noise": 0}
            a, b = trained.decide(state, rng), alone.decide(state, rng)
            if a.source != "cover":  # where R0 is frozen too both cover at random
                assert a.action == b.action


def test_the_collaboration_file_carries_its_r0_as_fallback() -> None:
    from rulelang.parser import parse
    from zeigler.coevolve import fallback_rules, rule_file_text

    co, _ = make(collaboration_scale=1.0)
    co.step()
    assert co.collaboration is not None
    z = co.collaboration
    co.finish()
    while not fallback_rules(z.best.rules, z.r0) and co.generation < 30:
        co.step()  # until the best-so-far lost some of R0's rules
        co.finish()
    schema = PursuitTask().schema
    plain = parse(rule_file_text(COLLABORATION, z, fallback=False), schema=schema)
    text = rule_file_text(COLLABORATION, z)
    full = parse(text, schema=schema)
    assert plain.rules == z.best.rules
    assert full.rules[: len(plain.rules)] == plain.rules
    extra = full.rules[len(plain.rules) :]
    assert extra and all(r.strength == 0.0 for r in extra)
    assert "fallback" in text
    species = co.species["left"]
    assert parse(rule_file_text("left", species), schema=schema).rules == species.best.rules


def test_the_collaboration_gets_a_scaled_problem_space() -> None:
    co, _ = make(collaboration_scale=2.0)
    co.step()
    assert co.collaboration is not None
    c = co.collaboration.config
    assert (c.problem_space_size, c.p_best, c.p_random) == (12, 8, 8)
    assert all(z.config == CONFIG for z in co.species.values())
    same, _ = make(collaboration_scale=1.0)
    same.step()
    assert same.collaboration is not None
    assert same.collaboration.config == CONFIG.replace(accept_z=2.0)
    huge, _ = make(collaboration_scale=100.0)  # M is capped at the population
    assert huge.collaboration_config().problem_space_size == CONFIG.max_population
    for bad in (0, -1.0, True):
        with pytest.raises(ZeiglerError):
            CoevolutionConfig(collaboration_scale=bad)


def test_only_the_collaboration_asks_for_a_significant_re_test_gain() -> None:
    co, _ = make()
    co.step()
    assert co.collaboration is not None and co.collaboration.config.accept_z == 2.0
    assert all(z.config.accept_z == 0.0 for z in co.species.values())
    loose, _ = make(collaboration_accept_z=0.0)
    assert loose.collaboration_config().accept_z == 0.0
    # a run directory written before the option existed accepted any gain
    old = CoevolutionConfig().to_json()
    del old["collaboration_accept_z"]
    assert CoevolutionConfig.from_json(old).collaboration_accept_z == 0.0
    assert CoevolutionConfig.from_json(CoevolutionConfig().to_json()) == CoevolutionConfig()
    for bad in (-1.0, True, "2"):
        with pytest.raises(ZeiglerError):
            CoevolutionConfig(collaboration_accept_z=bad)  # type: ignore[arg-type]


def test_robot_state_collector_gives_the_same_states_through_workers() -> None:
    from pathlib import Path

    from robotsim.config import SimConfig
    from rulelang.parser import parse_file
    from zeigler.coevolve import RobotStateCollector
    from zeigler.parallel import make_executor
    from zeigler.robot_schema import robot_schema

    root = Path(__file__).resolve().parents[2]
    schema = robot_schema(SimConfig())
    reps = [
        Representative.from_rule_set(name, parse_file(root / "rules" / f"{name}.rule", schema), 0.5)
        for name in ("track", "avoid")
    ]
    seeds = np.random.SeedSequence(5).spawn(4)
    alone = RobotStateCollector().collect(reps, seeds)
    with make_executor(workers=2) as pool:
        shipped = RobotStateCollector(executor=pool).collect(reps, seeds)
    assert alone and shipped == alone
