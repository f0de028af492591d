"""The racing learner (zeigler.racing): exact replay, determinism, resume, learning, weeding."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rulelang.ast import Action, Condition, Header, Rule, RuleSet, Setting
from zeigler.config import RacingConfig, ZeiglerConfig
from zeigler.edits import Delete, Insert, Replace, apply_edit, ranked
from zeigler.pools import ProblemPool, records_of
from zeigler.racing import Racer, paired_z
from zeigler.task import PursuitTask

SMALL = RacingConfig(
    screen_problems=40,
    confirm_problems=80,
    fresh_problems=8,
    proposals=60,
    episodes=400,
    stages=4,
    first_runs=4,
    min_changed=3,
)
CONFIG = ZeiglerConfig(racing=SMALL, max_population=40)


def _r(lo: int, hi: int, move: int, noise: tuple[int, int] | None = None) -> Rule:
    conds = [Condition("offset", lo, hi)]
    if noise is not None:
        conds.append(Condition("noise", *noise))
    return Rule(tuple(conds), (Action((Setting("move", move),)),))


#: a weak start: stands still whatever the offset
WEAK = RuleSet((_r(-2, 2, 0),), Header("p", "pursuit"))


def _racer(seed: int = 3, config: ZeiglerConfig = CONFIG) -> Racer:
    return Racer("p", WEAK, PursuitTask(), config, np.random.SeedSequence(seed, spawn_key=(0, 0)))


def test_paired_z() -> None:
    assert paired_z(np.zeros(10)) == 0.0
    d = np.array([1.0, 2.0, 3.0, 2.0])
    assert paired_z(d) == pytest.approx(d.mean() / (d.std(ddof=1) / 2.0))


SLOW = ("change_in_speed", -5)


def test_a_candidate_replays_the_incumbent_where_it_decides_alike() -> None:
    """The premise of the race: off its changed problems a candidate's result is the
    incumbent's, bit for bit, covering and noise included (robot task)."""
    from pathlib import Path

    from zeigler.robot_schema import robot_schema
    from zeigler.robot_task import RobotTask
    from zeigler.species import load_species

    root = Path(__file__).resolve().parents[2]
    seed = load_species([root / "rules" / "track.rule"], robot_schema())[0].seed
    task = RobotTask("combined")
    rules = ranked(seed.rules)
    seeds = np.random.SeedSequence(11).spawn(30)
    ev = task.evaluate(rules, rules, seeds, record=True)
    pool = ProblemPool(records_of(range(30), seeds, ev))
    pool.index(rules, task.schema)
    edits = [
        Delete(2),
        Replace(0, Rule(rules[0].conditions, (Action((Setting("change_in_angle", -10),)),))),
        Insert(
            1, Rule((Condition("asonar_4", 0, 40),), (Action((Setting("change_in_speed", -5),)),))
        ),
    ]
    for edit in edits:
        cand = apply_edit(rules, edit)
        out = task.evaluate(cand, cand, seeds)
        same = np.setdiff1d(np.arange(30), pool.diverging(edit))
        assert same.size, "the edit should leave some problems alone"
        assert np.array_equal(out.payoff[same], ev.payoff[same])


def test_the_racer_learns_the_pursuit_task() -> None:
    z = _racer()
    first = None
    for _ in range(12):
        rep = z.step()
        first = rep.best_cr if first is None else first
    assert z.best_cr > first + 20, (first, z.best_cr)
    assert len(z.history) >= 2
    assert rep.race is not None and rep.steps > 0


def test_the_run_is_determined_by_its_seed() -> None:
    a, b = _racer(5), _racer(5)
    ra = [a.step() for _ in range(4)]
    rb = [b.step() for _ in range(4)]
    assert ra == rb and a.rules == b.rules


def test_resume_continues_exactly() -> None:
    straight = _racer(7)
    for _ in range(6):
        straight.step()
    half = _racer(7)
    for _ in range(3):
        half.step()
    back = Racer.from_state_dict(half.state_dict(), PursuitTask())
    for _ in range(3):
        back.step()
    assert back.rules == straight.rules
    assert back.state_dict() == straight.state_dict()


def test_weeding_and_rejection_never_change_the_incumbent() -> None:
    """Weeding keeps the master set small but never touches the incumbent's rules; a
    generation that accepts nothing leaves the incumbent exactly as it was."""
    z = _racer(9, dataclasses.replace(CONFIG, max_population=3, problem_space_size=3))
    for _ in range(10):
        before = z.rules
        rep = z.step()
        assert all(i in z.master for i in z.best_rule_ids())
        assert len(z.master) <= max(3, len(z.rules))
        if not rep.accepted:
            assert z.rules == before
        else:
            assert rep.race is not None and rep.race["z"] > SMALL.accept_z


def test_an_offered_set_races_and_joins_the_spares() -> None:
    z = _racer(4)
    z.step()
    assert z.best_cr < 90
    good = ranked([_r(-2, -1, -1), _r(0, 0, 0), _r(1, 2, 1)])
    ids = z.offer(good, "merge")
    assert len(ids) == 3 and all(i in z.master for i in ids)
    rep = z.step()
    assert rep.accepted and z.rules == good
    assert rep.race is not None and rep.race["operator"] == "merge"


def test_repairs_race_in_the_next_generation_and_survive_a_resume() -> None:
    """A raced insertion that helped somewhere comes back narrowed (zeigler.repair) and
    races next generation; the waiting repairs are part of the saved state."""
    z = _racer(11)
    raced = saved = 0
    for g in range(8):
        rep = z.step()
        assert rep.race is not None
        raced += rep.race["operators"].get("repair", 0)
        if z.state_dict()["repairs"] and not saved:
            saved = g + 1
            back = Racer.from_state_dict(z.state_dict(), PursuitTask())
    assert raced > 0 and saved
    straight = _racer(11)
    for _ in range(saved + 2):
        straight.step()
    for _ in range(2):
        back.step()
    assert back.state_dict() == straight.state_dict()
    off = _racer(11, dataclasses.replace(CONFIG, racing=dataclasses.replace(SMALL, repairs=0)))
    for _ in range(4):
        rep = off.step()
        assert rep.race is not None and "repair" not in rep.race["operators"]
