"""The compiled episode loop (zeigler.episodes) against the reference it replaces (one
RuleController per rule set through robotsim.run_episodes): the same payoffs, firings,
covering rules, R0 rules, steps and recorded states, bit for bit."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from robotsim import SimConfig
from rulelang.ast import Action, Condition, Rule, Setting
from rulelang.engine import CoverConfig, EngineConfig, FrozenPolicy
from rulelang.loading import load_rule_file
from zeigler import episodes
from zeigler.population import initial_population
from zeigler.robot_schema import robot_schema
from zeigler.robot_task import RobotTask, _Group, _run_job_reference, default_engine_config
from zeigler.task import EvalRequest, Evaluation

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.skipif(
    not episodes.enabled(), reason="no compiled loop here (numba missing or checks failed)"
)


def same(a: episodes.GroupResult, b: episodes.GroupResult) -> bool:
    def eq(x: object, y: object) -> bool:
        u, v = np.asarray(x), np.asarray(y)
        return u.shape == v.shape and u.dtype == v.dtype and u.tobytes() == v.tobytes()

    states = (a.states is None) == (b.states is None) and (
        a.states is None
        or b.states is None
        or all(eq(u, v) for u, v in zip(a.states, b.states, strict=True))
    )
    return bool(
        eq(a.payoff, b.payoff)
        and eq(a.success, b.success)
        and eq(a.set_firings, b.set_firings)
        and a.covers == b.covers
        and eq(a.cover_episode, b.cover_episode)
        and eq(a.cover_count, b.cover_count)
        and eq(a.total, b.total)
        and a.r0_fired == b.r0_fired
        and eq(a.steps, b.steps)
        and states
    )


def seed_rules() -> tuple[tuple[Rule, ...], tuple[Rule, ...]]:
    schema = robot_schema()
    avoid = tuple(load_rule_file(ROOT / "rules" / "avoid.rule", schema).rules)
    track = tuple(load_rule_file(ROOT / "rules" / "track.rule", schema).rules)
    return avoid, track


def two_step(strength: float = 0.95) -> Rule:
    """Slow down, then turn: an action sequence (the original model's and-combination)."""
    return Rule(
        (Condition("speed", 20, 40),),
        (
            Action((Setting("change_in_speed", -5),)),
            Action((Setting("change_in_angle", 10),)),
        ),
        strength,
    )


def groups_of(sim: SimConfig, record: bool) -> tuple[_Group, ...]:
    """A job's worth of variety: the three tasks, seed sets and random sets, R0 the set
    itself, the seeds, empty; sequences; policy none; no subtask; shared seeds."""
    avoid, track = seed_rules()
    schema = robot_schema(sim)
    pop = tuple(initial_population(avoid + track, schema, 120, np.random.default_rng(4)))
    seeds = np.random.SeedSequence(31).spawn(40)
    cfg = {t: default_engine_config(t, sim) for t in ("avoid", "track", "combined")}
    none = EngineConfig(frozen_policy=FrozenPolicy.NONE, cover=cfg["combined"].cover)
    shallow = EngineConfig(max_depth=0, cover=CoverConfig(window=0))
    short = (two_step(), *avoid[:4])
    return (
        _Group("avoid", cfg["avoid"], avoid, avoid, tuple(seeds[:12]), record),
        _Group("track", cfg["track"], track[:5], track, tuple(seeds[5:15]), record),
        _Group("combined", cfg["combined"], pop, pop, tuple(seeds[10:30]), record),
        _Group("combined", none, pop[:30], pop, tuple(seeds[:6]), False),
        _Group("avoid", shallow, short, avoid, tuple(seeds[30:40]), record),
        _Group("track", cfg["track"], (), track, tuple(seeds[:4]), record),
        _Group("combined", cfg["combined"], short, (), tuple(seeds[2:9]), record),
    )


@pytest.mark.parametrize("noiseless", [False, True], ids=["noise", "noiseless"])
@pytest.mark.parametrize("record", [True, False], ids=["record", "plain"])
def test_loop_equals_the_reference(noiseless: bool, record: bool) -> None:
    sim = SimConfig().noiseless() if noiseless else SimConfig()
    schema = robot_schema(sim)
    groups = groups_of(sim, record)
    fast = episodes.run_groups(sim, schema, groups)
    assert fast is not None
    ref = _run_job_reference(sim, schema, groups)
    assert len(fast) == len(ref)
    for k, (a, b) in enumerate(zip(fast, ref, strict=True)):
        assert same(a, b), k
    assert sum(len(r.covers) for r in ref) > 10  # covering happened
    assert any(r.r0_fired for r in ref)  # and the R0 subtask fired


def test_numpys_arctan2_and_growing_cover_arrays_change_nothing() -> None:
    """A wide arctan2 margin hands many rows to numpy; room for one covering rule makes
    the arrays grow many times: the results stay the reference's."""
    sim = SimConfig()
    schema = robot_schema(sim)
    groups = groups_of(sim, True)
    ref = _run_job_reference(sim, schema, groups)
    for kw in ({"margin": 0.05}, {"cover_room": 1}, {"margin": 0.3, "cover_room": 3}):
        fast = episodes.run_groups(sim, schema, groups, **kw)  # type: ignore[arg-type]
        assert fast is not None
        assert all(same(a, b) for a, b in zip(fast, ref, strict=True)), kw


def test_shorter_episodes_and_other_sensors() -> None:
    sim = SimConfig(max_step=30, no_of_sensors=5, no_of_object_sensors=2, rays_per_cell=3)
    schema = robot_schema(sim)
    avoid, _ = seed_rules()
    rules = tuple(r for r in avoid if all(c.sensor in schema.sensor_names for c in r.conditions))
    seeds = tuple(np.random.SeedSequence(5).spawn(25))
    groups = (
        _Group("combined", default_engine_config("combined", sim), rules, rules, seeds, True),
        _Group("avoid", default_engine_config("avoid", sim), rules[:2], rules, seeds[:9], True),
    )
    fast = episodes.run_groups(sim, schema, groups)
    assert fast is not None
    ref = _run_job_reference(sim, schema, groups)
    assert all(same(a, b) for a, b in zip(fast, ref, strict=True))


def test_the_switches_and_what_the_loop_does_not_take(monkeypatch: pytest.MonkeyPatch) -> None:
    sim = SimConfig()
    schema = robot_schema(sim)
    avoid, _ = seed_rules()
    cfg = default_engine_config("avoid", sim)
    g = (_Group("avoid", cfg, avoid, avoid, tuple(np.random.SeedSequence(1).spawn(3)), False),)
    assert episodes.run_groups(sim, schema, g) is not None
    assert episodes.run_groups(sim, schema, ()) is None
    rnd = EngineConfig(strategy="random", cover=cfg.cover)
    assert (
        episodes.run_groups(sim, schema, (_Group("avoid", rnd, avoid, avoid, g[0].seeds),)) is None
    )
    for name in ("RULELANG_JIT", "ROBOTSIM_JIT"):
        monkeypatch.setenv(name, "0")
        assert not episodes.enabled()
        assert episodes.run_groups(sim, schema, g) is None
        monkeypatch.delenv(name)
    assert episodes.enabled()


def test_evaluations_do_not_depend_on_the_job_cut(monkeypatch: pytest.MonkeyPatch) -> None:
    """RobotTask.evaluate_batch in one job or five, and with the kernels off (the
    reference end to end): the same evaluations."""
    avoid, track = seed_rules()
    seeds = tuple(np.random.SeedSequence(8).spawn(30))

    def requests(jobs: int) -> list[EvalRequest]:
        a, t = RobotTask("avoid", jobs=jobs), RobotTask("track", jobs=jobs)
        return [
            EvalRequest(a, avoid, avoid, seeds[:20], record=True),
            EvalRequest(t, track, track, seeds[10:], record=True),
            EvalRequest(a, avoid[:6], avoid, seeds[:7]),
        ]

    one = requests(1)[0].task.evaluate_batch(requests(1))  # type: ignore[attr-defined]
    five = requests(5)[0].task.evaluate_batch(requests(5))  # type: ignore[attr-defined]
    monkeypatch.setenv("RULELANG_JIT", "0")
    monkeypatch.setenv("ROBOTSIM_JIT", "0")
    ref = requests(2)[0].task.evaluate_batch(requests(2))  # type: ignore[attr-defined]
    for a, b, c in zip(one, five, ref, strict=True):
        assert same_evaluation(a, b) and same_evaluation(a, c)


def same_evaluation(a: Evaluation, b: Evaluation) -> bool:
    def eq(x: object, y: object) -> bool:
        u, v = np.asarray(x), np.asarray(y)
        return u.shape == v.shape and u.dtype == v.dtype and u.tobytes() == v.tobytes()

    fields = ("payoff", "firings", "total", "success", "steps")
    return (
        all(eq(getattr(a, f), getattr(b, f)) for f in fields)
        and a.new_rules == b.new_rules
        and a.reintroduced == b.reintroduced
        and (a.states is None) == (b.states is None)
        and all(eq(u, v) for u, v in zip(a.states or (), b.states or (), strict=True))
    )


def test_negative_strengths_equal_the_reference() -> None:
    """Rule sets with negative strengths (a covering rule made earlier in the episode,
    strength 0, outranks a matching rule below 0): the loop gives the reference's results."""
    sim = SimConfig()
    schema = robot_schema(sim)
    avoid, track = seed_rules()
    pop = tuple(initial_population(avoid + track, schema, 60, np.random.default_rng(9)))
    short = tuple(r.with_strength(r.strength - 0.6) for r in (two_step(), *avoid[:4]))
    low_track = tuple(r.with_strength(-1.0 - r.strength) for r in track[:5])
    mixed = tuple(r.with_strength(r.strength - 0.5) for r in pop)
    # from step 30 on a rule at -0.5 matches everywhere (covering ignores ``time``): the
    # episode's earlier covers fire where they match, the rule elsewhere
    late = (
        Rule((Condition("time", 30, 100),), (Action((Setting("change_in_angle", 10),)),), -0.5),
        *short[1:],
    )
    seeds = tuple(np.random.SeedSequence(17).spawn(30))
    cfg = {t: default_engine_config(t, sim) for t in ("avoid", "track", "combined")}
    groups = (
        _Group("avoid", cfg["avoid"], short, (), seeds[:20], True),
        _Group("combined", cfg["combined"], short, avoid, seeds[5:25], False),
        _Group("track", cfg["track"], low_track, (), seeds[10:], True),
        _Group("combined", cfg["combined"], mixed, pop, seeds[:10], True),
        _Group("avoid", cfg["avoid"], late, (), seeds, True),
    )
    fast = episodes.run_groups(sim, schema, groups)
    assert fast is not None
    ref = _run_job_reference(sim, schema, groups)
    assert all(same(a, b) for a, b in zip(fast, ref, strict=True))
    assert sum(len(r.covers) for r in ref) > 10
    # covers fired again after they were made, over matching rules of negative strength
    assert any(int(r.cover_count.sum()) > len(r.covers) for r in ref)
