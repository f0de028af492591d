"""Conflict-resolution strategies from one registry (design.md §3).

A strategy registered here, in this file alone, is used by the compiled and the
reference matcher, the engine, batched inference, the merge of representatives
and ``zeigler explain``: adding a strategy is one :func:`register` call.
"""

from __future__ import annotations

import contextlib
import io
import json
import pickle
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from rulelang.ast import Action, Condition, Rule, Setting
from rulelang.engine import Engine, EngineConfig
from rulelang.inference import BatchInference
from rulelang.matcher import CompiledMatcher, ReferenceMatcher, reference_winner
from rulelang.resolution import Strategy, lookup, names, register, registered, unregister
from rulelang.schema import Domain, Schema, Variable
from zeigler.merge import Representative, acting_rules, firing_index, merge_on_states

SCHEMA = Schema(
    (Variable("a", Domain(0, 100, 10)), Variable("b", Domain(0, 4, 1))),
    (Variable("turn", Domain(-10, 10, 10)),),
)


def rule(strength: float, turn: int, **conds: tuple[int, int]) -> Rule:
    return Rule(
        tuple(Condition(k, lo, hi) for k, (lo, hi) in conds.items()),
        (Action((Setting("turn", turn),)),),
        strength,
    )


RULES = [
    rule(0.9, 10, a=(0, 100)),
    rule(0.1, -10, a=(0, 50), b=(0, 4)),
    rule(0.2, 0, b=(0, 4), a=(0, 100)),
    rule(0.5, -10, a=(0, 30)),
]
STATES = [{"a": a, "b": b} for a in range(0, 101, 10) for b in range(5)] + [{"a": 20}]


def _conditions(r: Rule) -> float:
    return len(r.conditions)


#: Most conditions first, ties to the rule latest in the set.
MOST_CONDITIONS = Strategy(
    "most-conditions", _conditions, "most conditions ({conditions}) of {n} matching", ties="last"
)
#: A strength-proportional draw walking the matches in the same order.
DRAW_SPECIFIC = Strategy(
    "draw-specific", _conditions, "drawn among {n} matching (u={u:.2f})", draws=True
)


@pytest.fixture
def added() -> Iterator[None]:
    """The two strategies above, registered for one test."""
    register(MOST_CONDITIONS)
    register(DRAW_SPECIFIC)
    try:
        yield
    finally:
        unregister(MOST_CONDITIONS.name)
        unregister(DRAW_SPECIFIC.name)


def test_the_registry_holds_one_object_per_name(added: None) -> None:
    assert names()[:3] == ("strength", "specificity", "random")
    assert names()[3:] == ("most-conditions", "draw-specific")
    assert registered()[0] is Strategy.STRENGTH and Strategy.RANDOM.draws
    assert lookup("most-conditions") is MOST_CONDITIONS is lookup(MOST_CONDITIONS)
    assert pickle.loads(pickle.dumps(EngineConfig(strategy="most-conditions"))).strategy is (
        MOST_CONDITIONS
    )
    with pytest.raises(ValueError, match="exists"):
        register(Strategy("strength", _conditions, ""))
    with pytest.raises(ValueError, match="expected one of strength, specificity"):
        lookup("loudest")
    with pytest.raises(ValueError, match="built-in"):
        unregister("strength")


def test_the_order_is_the_key_highest_first_then_the_tie_rule() -> None:
    assert Strategy.STRENGTH.order(RULES) == [0, 3, 2, 1]
    assert Strategy.SPECIFICITY.order(RULES) == [2, 1, 0, 3]
    assert Strategy.RANDOM.order(RULES) == [0, 1, 2, 3]
    assert MOST_CONDITIONS.order(RULES) == [2, 1, 3, 0]


def test_a_new_strategy_is_used_by_both_matchers(added: None) -> None:
    m = CompiledMatcher(RULES, SCHEMA, order="most-conditions")
    ref = ReferenceMatcher(RULES, "most-conditions")
    x = np.array([[s["a"], s.get("b", 0)] for s in STATES[:-1]], dtype=np.int64)
    want = [ref.winner(s) for s in STATES]
    assert [m.winner(s) for s in STATES] == want
    assert m.match_batch(x).tolist() == want[:-1]
    assert want[:2] == [2, 2] and want[-1] == 3  # two conditions beat one; ties go last
    assert [reference_winner(RULES, s, "most-conditions") for s in STATES] == want


def test_a_new_drawing_strategy_draws_in_its_order(added: None) -> None:
    m = CompiledMatcher(RULES, SCHEMA, order=DRAW_SPECIFIC)
    us = np.linspace(0.0, 0.99, 12)
    s = {"a": 20, "b": 1}  # all four match; drawn in the order 1, 2, 0, 3
    got = [m.pick_random(s, float(u)) for u in us]
    assert got == [reference_winner(RULES, s, DRAW_SPECIFIC, u=float(u)) for u in us]
    assert m.pick_random_batch(m.match_mask_batch(np.array([[20, 1]] * 12)), us).tolist() == got
    assert got[0] == 1 and got[-1] == 3
    engine = Engine(RULES, SCHEMA, config=EngineConfig(strategy="draw-specific"))
    d = engine.decide(s, u=0.0)
    assert (d.winner, d.tie, d.reason) == (1, False, "drawn among 4 matching (u=0.00)")


def test_a_new_strategy_decides_and_explains_in_the_engine(added: None) -> None:
    engine = Engine(RULES, SCHEMA, config=EngineConfig(strategy="most-conditions"))
    d = engine.decide({"a": 20, "b": 1})
    assert d.pick is not None
    assert (d.winner, d.pick.candidates, d.pick.key, d.pick.tied) == (2, (0, 1, 2, 3), 2, (1,))
    assert d.reason == (
        "most conditions (2 conditions) of 4 matching; tie with rule(s) 1 broken by reverse order"
    )
    d = engine.decide({"a": 80, "b": 1})
    assert (d.winner, d.tie, d.reason) == (2, False, "most conditions (2 conditions) of 2 matching")
    run = BatchInference(engine, len(STATES) - 1, np.random.default_rng(0))
    x = np.array([[s["a"], s["b"]] for s in STATES[:-1]], dtype=np.int64)
    want = [engine.decide(s).action["turn"] for s in STATES[:-1]]
    assert run.step(x)[:, 0].tolist() == want


def test_a_new_strategy_decides_what_each_representative_fires_in_a_merge(added: None) -> None:
    assert [firing_index(RULES, s, "most-conditions") for s in STATES[:2]] == [2, 2]
    assert firing_index(RULES, {"a": 20}, "most-conditions") == 3
    assert firing_index(RULES, {"a": 20}) == 0  # the strength strategy by default
    x = np.array([[s["a"], s["b"]] for s in STATES[:-1]], dtype=np.int64)
    got = acting_rules(RULES, x, ("a", "b"), "most-conditions").tolist()
    assert got == [firing_index(RULES, s, MOST_CONDITIONS) for s in STATES[:-1]]
    rep = Representative("s", tuple(RULES), (10, 11, 12, 13), 0.5)
    merged = merge_on_states([rep], [{"a": 20, "b": 1}, {"a": 20}], "most-conditions")
    assert [m.rule for m in merged.rules] == [RULES[2], RULES[3]]
    assert [m.sources[0].key for m in merged.rules] == [12, 13]
    with pytest.raises(ValueError, match="an order"):
        firing_index(RULES, {"a": 20}, "draw-specific")


RULE_FILE = """\
if ((speed is [0 40]))
then ((change_in_speed is [5]))
strength 0.9

if ((speed is [0 40]) (asonar_1 is [0 100]))
then ((change_in_angle is [10]))
strength 0.1

if ((asonar_1 is [0 100]) (speed is [20 40]))
then ((change_in_angle is [-10]))
strength 0.2
"""


def test_a_new_strategy_is_a_choice_of_zeigler_explain(added: None, tmp_path: Path) -> None:
    from zeigler.cli import main

    p = tmp_path / "r.rule"
    p.write_text(RULE_FILE)
    out = io.StringIO()
    args = ["explain", str(p), "--state", "speed=30 asonar_1=50"]
    with contextlib.redirect_stdout(out):
        assert main([*args, "--strategy", "most-conditions", "--json"]) == 0
    got = json.loads(out.getvalue())
    assert (got["strategy"], got["winner_line"], got["tie"]) == ("most-conditions", 9, True)
    assert got["reason"] == (
        "most conditions (2 conditions) of 3 matching; tie with rule at line 5 broken by "
        "reverse order"
    )
