"""Merge of representatives (design.md §6, dissertation 3.4.5): each case with hand-made rules."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rulelang.ast import Action, Condition, Rule, Setting
from zeigler.merge import (
    MergeError,
    Representative,
    Source,
    acting_rules,
    firing_index,
    fold_rules,
    joint_order,
    merge_conditions,
    merge_on_states,
    merge_rules,
)


def rule(conds: dict[str, tuple[int, int]], acts: dict[str, int], strength: float = 0.0) -> Rule:
    return Rule(
        tuple(Condition(s, lo, hi) for s, (lo, hi) in conds.items()),
        (Action(tuple(Setting(v, x) for v, x in acts.items())),),
        strength,
    )


AVOID = rule({"asonar_4": (0, 50)}, {"change_in_angle": 10, "change_in_speed": -5}, 0.8)
TRACK = rule({"o_s_2": (0, 200), "asonar_4": (30, 100)}, {"change_in_angle": 10}, 0.6)


def test_conditions_are_conjoined_and_shared_sensors_intersected() -> None:
    merged = merge_conditions(AVOID.conditions, TRACK.conditions)
    assert {c.sensor: (c.lo, c.hi) for c in merged} == {"asonar_4": (30, 50), "o_s_2": (0, 200)}


def test_disjoint_conditions_cannot_merge() -> None:
    a = rule({"speed": (0, 10)}, {"change_in_angle": 0})
    b = rule({"speed": (20, 40)}, {"change_in_angle": 0})
    with pytest.raises(MergeError, match="speed"):
        merge_conditions(a.conditions, b.conditions)


def test_equal_actions_give_one_rule_with_the_highest_credit() -> None:
    a = rule({"speed": (10, 20)}, {"change_in_angle": 10, "change_in_speed": 5})
    b = rule({"o_s_1": (0, 100)}, {"change_in_angle": 10, "change_in_speed": 5})
    m = merge_rules(
        a, b, 0.9, 0.2, 0.3, 0.7, sources_a=[Source("a", 4)], sources_b=[Source("b", 1)]
    )
    assert m.kind == "equal"
    assert m.credit == pytest.approx(0.7)
    assert m.rule.strength == pytest.approx(0.7)
    assert m.rule.actions == a.actions
    assert {c.sensor for c in m.rule.conditions} == {"speed", "o_s_1"}
    assert m.sources == (Source("a", 4), Source("b", 1))
    assert (m.agreeing, m.contradicting) == (2, 0)


def test_a_setting_only_one_side_makes_is_not_a_contradiction() -> None:
    m = merge_rules(AVOID, TRACK, 0.5, 0.4, 0.8, 0.6)
    assert m.kind == "equal"
    assert m.rule.actions[0].as_dict() == {"change_in_angle": 10, "change_in_speed": -5}
    assert m.credit == pytest.approx(0.8)


@pytest.mark.parametrize(
    ("fit_a", "fit_b", "speed"),
    [(0.9, 0.4, 5), (0.3, 0.6, -5), (0.5, 0.5, 5)],
    ids=["a-fitter", "b-fitter", "tie-goes-left"],
)
def test_partly_contradicting_takes_the_fitter_side_and_scales_credit(
    fit_a: float, fit_b: float, speed: int
) -> None:
    a = rule({"speed": (10, 20)}, {"change_in_angle": -10, "change_in_speed": 5}, 0.9)
    b = rule({"speed": (20, 30)}, {"change_in_angle": -10, "change_in_speed": -5}, 0.9)
    m = merge_rules(a, b, fit_a, fit_b, 0.9, 0.9)
    assert m.kind == "partial"
    assert m.rule.actions[0].as_dict() == {"change_in_angle": -10, "change_in_speed": speed}
    # N = 1 agreeing, M = 1 contradicting: 1/2 * fitness of the best representative.
    assert m.credit == pytest.approx(0.5 * max(fit_a, fit_b))
    assert m.rule.condition_for("speed") == Condition("speed", 20, 20)


def test_fully_contradicting_takes_the_fitter_action_with_credit_zero() -> None:
    a = rule({}, {"change_in_angle": -10, "change_in_speed": 5}, 1.0)
    b = rule({}, {"change_in_angle": 10, "change_in_speed": 0}, 1.0)
    m = merge_rules(a, b, 0.2, 0.7, 1.0, 1.0)
    assert m.kind == "contradicting"
    assert m.rule.actions == b.actions
    assert m.credit == 0.0
    assert (m.agreeing, m.contradicting) == (0, 2)


def test_action_sequences_merge_step_by_step() -> None:
    a = Rule(
        (), (Action((Setting("change_in_angle", 10),)), Action((Setting("change_in_angle", 0),)))
    )
    b = Rule((), (Action((Setting("change_in_angle", 10),)),))
    m = merge_rules(a, b, 0.5, 0.5, 0.1, 0.2)
    assert m.kind == "equal"
    assert m.rule.actions == a.actions


def test_firing_index_is_highest_strength_then_first() -> None:
    rules = [
        rule({"speed": (0, 40)}, {"change_in_angle": 0}, 0.5),
        rule({"speed": (10, 10)}, {"change_in_angle": 10}, 0.7),
        rule({"speed": (10, 10)}, {"change_in_angle": -10}, 0.7),
    ]
    assert firing_index(rules, {"speed": 10}) == 1
    assert firing_index(rules, {"speed": 20}) == 0
    assert firing_index(rules, {"speed": 45}) is None


SENSORS = ("speed", "asonar_4", "o_s_2")


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.integers(0, 40), st.integers(0, 40), st.sampled_from([0.0, 0.5, 1.0]), st.booleans()
        ),
        min_size=0,
        max_size=6,
    ),
    st.lists(st.tuples(*(st.integers(0, 220) for _ in SENSORS)), min_size=1, max_size=10),
)
def test_vectorised_acting_rules_agree_with_firing_index(
    specs: list[tuple[int, int, float, bool]], states: list[tuple[int, ...]]
) -> None:
    rules = [
        rule({"speed": (min(x, y), max(x, y))} if use else {"o_s_2": (0, max(x, y) * 5)}, {}, s)
        for x, y, s, use in specs
    ]
    got = acting_rules(rules, np.array(states), SENSORS)
    for row, g in zip(states, got, strict=True):
        want = firing_index(rules, dict(zip(SENSORS, row, strict=True)))
        assert g == (-1 if want is None else want)


def rep(species: str, rules: list[Rule], fitness: float, first_key: int = 100) -> Representative:
    return Representative(
        species, tuple(rules), tuple(range(first_key, first_key + len(rules))), fitness
    )


def test_merge_on_states_covers_each_case_with_provenance() -> None:
    avoid = rep(
        "avoid",
        [
            rule({"asonar_4": (0, 50)}, {"change_in_angle": 10, "change_in_speed": -5}, 0.9),
            rule({"asonar_4": (60, 220)}, {"change_in_angle": 0, "change_in_speed": 5}, 0.4),
        ],
        0.8,
    )
    track = rep(
        "track",
        [
            rule({"o_s_2": (0, 200)}, {"change_in_angle": 0, "change_in_speed": 5}, 0.7),
            rule({"o_s_1": (0, 200)}, {"change_in_angle": 10, "change_in_speed": 5}, 0.5),
        ],
        0.6,
        first_key=7,
    )
    states = [
        {"asonar_4": 100, "o_s_1": 220, "o_s_2": 50},  # avoid#1 + track#0: equal
        {"asonar_4": 20, "o_s_1": 80, "o_s_2": 220},  # avoid#0 + track#1: partial
        {"asonar_4": 20, "o_s_1": 220, "o_s_2": 50},  # avoid#0 + track#0: contradicting
        {"asonar_4": 55, "o_s_1": 220, "o_s_2": 40},  # only track#0: single
        {"asonar_4": 55, "o_s_1": 220, "o_s_2": 220},  # nobody fires
        {"asonar_4": 110, "o_s_1": 220, "o_s_2": 60},  # equal again
    ]
    merged = merge_on_states([avoid, track], states)
    assert [m.kind for m in merged.rules] == ["equal", "partial", "contradicting", "single"]
    assert merged.states == (2, 1, 1, 1)
    assert merged.silent == 1
    assert merged.fitness == pytest.approx(0.8)
    eq, part, contra, single = merged.rules
    assert eq.sources == (Source("avoid", 101), Source("track", 7))
    assert eq.credit == pytest.approx(0.7)
    assert part.rule.actions[0].as_dict() == {"change_in_angle": 10, "change_in_speed": -5}
    assert part.credit == pytest.approx(0.5 * 0.8)
    assert contra.rule.actions[0].as_dict() == {"change_in_angle": 10, "change_in_speed": -5}
    assert contra.credit == 0.0
    assert single.rule == track.rules[0]
    assert single.sources == (Source("track", 7),)
    rs = merged.rule_set()
    assert len(rs) == 4 and rs.rules[0].strength == pytest.approx(0.7)
    assert merged.provenance()[(eq.rule.conditions, eq.rule.actions)] == eq.sources
    # states whose sensors come in another order: the same set
    mixed = [dict(reversed(list(x.items()))) if k % 2 else x for k, x in enumerate(states)]
    assert merge_on_states([avoid, track], mixed) == merged
    # a state that lacks a sensor takes the state-by-state path (a rule on it never fires)
    lacking = [*states, {"asonar_4": 100, "o_s_2": 50}]
    again = merge_on_states([avoid, track], lacking)
    assert again.rules == merged.rules and again.states == (3, 1, 1, 1)


def test_three_species_fold_left() -> None:
    a = rep("a", [rule({"speed": (0, 20)}, {"change_in_angle": 10}, 0.5)], 0.3)
    b = rep("b", [rule({"speed": (10, 40)}, {"change_in_speed": 5}, 0.6)], 0.5)
    c = rep("c", [rule({"o_s_1": (0, 100)}, {"change_in_angle": -10}, 0.9)], 0.9)
    state = {"speed": 15, "o_s_1": 50}
    merged = merge_on_states([a, b, c], [state])
    (m,) = merged.rules
    # merge(a, b) is "equal" (angle from a, speed from b), then c contradicts on the angle
    # and is the fittest: angle from c; N=1 (speed), M=1 (angle) -> 1/2 * 0.9.
    assert m.kind == "partial"
    assert m.rule.actions[0].as_dict() == {"change_in_angle": -10, "change_in_speed": 5}
    assert m.credit == pytest.approx(0.45)
    assert {s.species for s in m.sources} == {"a", "b", "c"}
    assert m.rule.condition_for("speed") == Condition("speed", 10, 20)
    # Same as merging the (a, b) merge with c by hand.
    ab = merge_rules(a.rules[0], b.rules[0], 0.3, 0.5, 0.5, 0.6)
    abc = merge_rules(ab.rule, c.rules[0], 0.5, 0.9, ab.credit, 0.9)
    assert abc.rule == m.rule


def test_merge_with_a_silent_species_keeps_the_other_rules_as_they_are() -> None:
    a = rep("a", [rule({"speed": (0, 20)}, {"change_in_angle": 10}, 0.5)], 0.3)
    b = rep("b", [rule({"speed": (30, 40)}, {"change_in_speed": 5}, 0.6)], 0.5)
    merged = merge_on_states([a, b], [{"speed": 10}, {"speed": 35}, {"speed": 10}])
    assert [m.rule for m in merged.rules] == [a.rules[0], b.rules[0]]
    assert merged.states == (2, 1)


def test_identical_merged_rules_from_different_pairs_are_kept_once() -> None:
    a = rep(
        "a",
        [
            rule({"speed": (0, 20)}, {"change_in_angle": 10}, 0.5),
            rule({"speed": (0, 20)}, {"change_in_angle": 10}, 0.2),
        ],
        0.3,
    )
    # Second rule never fires (lower strength, same condition): one merged rule only.
    merged = merge_on_states([a], [{"speed": 5}, {"speed": 15}])
    assert len(merged) == 1 and merged.rules[0].sources == (Source("a", 100),)


def test_credit_strengths_can_make_the_engine_pick_another_merge() -> None:
    # a0 outranks a1 in species a; both match speed 10. At speed 10 the species fire
    # (a0, b0); at speed 30 (a1, b0). With strength = credit, merge(a1, b0) (equal,
    # credit 0.9) beats merge(a0, b0) (partial, credit 0.25) at speed 10 as well.
    a = rep(
        "a",
        [
            rule({"speed": (0, 20)}, {"change_in_angle": -10, "change_in_speed": 5}, 0.8),
            rule({"speed": (0, 40)}, {"change_in_angle": 10, "change_in_speed": 5}, 0.3),
        ],
        0.5,
    )
    b = rep("b", [rule({}, {"change_in_angle": 10, "change_in_speed": 5}, 0.9)], 0.4)
    states = [{"speed": 10}, {"speed": 30}]
    merged = merge_on_states([a, b], states)
    by_credit = [m.rule for m in merged.rules]
    joint = [m.rule for m in joint_order(merged, [a, b]).rules]
    want = fold_rules([a, b], (0, 0))
    assert want is not None
    assert by_credit[firing_index(by_credit, states[0])] != want.rule  # type: ignore[index]
    got = joint[firing_index(joint, states[0])]  # type: ignore[index]
    assert (got.conditions, got.actions) == (want.rule.conditions, want.rule.actions)
    # Credits are kept; strengths are distinct and descending in the new order.
    assert sorted(m.credit for m in joint_order(merged, [a, b]).rules) == sorted(
        m.credit for m in merged.rules
    )
    assert [r.strength for r in joint] == sorted({r.strength for r in joint}, reverse=True)


@settings(max_examples=80, deadline=None)
@given(
    st.lists(
        st.lists(
            st.tuples(
                st.integers(0, 4),
                st.integers(0, 4),
                st.sampled_from([-10, 0, 10]),
                st.sampled_from([-5, 0, 5]),
                st.integers(0, 9),
            ),
            min_size=1,
            max_size=4,
        ),
        min_size=2,
        max_size=3,
    ),
    st.lists(st.tuples(st.integers(0, 4), st.integers(0, 4)), min_size=1, max_size=12),
)
def test_joint_order_reproduces_the_joint_acting_rule_at_every_visited_state(
    species: list[list[tuple[int, int, int, int, int]]], raw: list[tuple[int, int]]
) -> None:
    sensors = ("speed", "o_s_1")
    reps = []
    for k, rules in enumerate(species):
        rs = [
            rule(
                {sensors[k % 2]: (min(x, y), max(x, y))},
                {"change_in_angle": ang, "change_in_speed": spd},
                s / 10,
            )
            for x, y, ang, spd, s in rules
        ]
        reps.append(rep(f"s{k}", rs, (k + 1) / 10))
    states = [dict(zip(sensors, st_, strict=True)) for st_ in raw]
    joint = [m.rule for m in joint_order(merge_on_states(reps, states), reps).rules]
    for state in states:
        idx = tuple(-1 if (i := firing_index(r.rules, state)) is None else i for r in reps)
        want = fold_rules(reps, idx)
        got = firing_index(joint, state)
        if want is None:
            assert got is None
        else:
            assert got is not None
            assert (joint[got].conditions, joint[got].actions) == (
                want.rule.conditions,
                want.rule.actions,
            )
