"""Master rule set and history: identity, statistics, JSON round trips; the configuration."""

from __future__ import annotations

import json

import pytest

from rulelang.ast import Action, Condition, Header, Rule, RuleSet, Setting
from rulelang.errors import ZeiglerError
from zeigler.config import ZeiglerConfig
from zeigler.history import HistoryEntry, RuleHistory
from zeigler.master import (
    MasterRuleSet,
    rule_from_json,
    rule_set_from_json,
    rule_set_to_json,
    rule_to_json,
)

R = Rule(
    (Condition("speed", 0, 10), Condition("asonar_4", 0, 50)),
    (Action((Setting("change_in_speed", 5), Setting("change_in_angle", -10))),),
    0.125,
)


def test_a_regenerated_identical_rule_is_a_new_rule() -> None:
    m = MasterRuleSet()
    a = m.add(R, 0)
    m.remove([a])
    b = m.add(R, 3, origin="crossover")
    assert b != a and m.get(b).created == 3 and m.get(b).origin == "crossover"
    c = m.add(R, 3)
    assert len({a, b, c}) == 3 and m.ids() == (b, c)


def test_statistics_and_feedback_credit() -> None:
    m = MasterRuleSet()
    a, b = m.add(R, 0), m.add(R, 0)
    m.record([a, b], [10.0, 0.0], [4, 0], [2.0, 0.0])
    assert m.get(a).utility == 5.0 and m.get(b).utility is None  # C_i / Σ u_ip
    m.add_credit(a, 5.0)
    m.add_credit(999, 5.0)  # weeded meanwhile: ignored
    assert m.get(a).credit == 10.0 and m.get(a).feedback == 5.0 and m.get(a).fired == 4
    assert m.get(a).rating == 15.0 and m.get(a).utility == 7.5  # feedback counts like C_i
    assert m.ratings() == {a: 15.0, b: 0.0}
    with pytest.raises(KeyError):
        m.remove([999])
    with pytest.raises(ValueError):
        m.record([a], [1.0, 2.0], [1])


def test_master_json_round_trip_keeps_order_and_next_id() -> None:
    m = MasterRuleSet()
    ids = [m.add(R, g) for g in range(4)]
    m.remove([ids[1]])
    m.record([ids[0]], [1.5], [2])
    text = json.dumps(m.to_json())
    back = MasterRuleSet.from_json(json.loads(text))
    assert back.ids() == m.ids() and back.next_id == m.next_id
    assert [e.to_json() for e in back] == [e.to_json() for e in m]
    assert back.add(R, 9) == 4


def test_rule_json_round_trip() -> None:
    seq = Rule(R.conditions, R.actions * 2, 0.3)
    for r in (R, seq):
        back = rule_from_json(json.loads(json.dumps(rule_to_json(r))))
        assert back == r and back.strength == r.strength
    rs = RuleSet((R,), Header("avoider", "avoid"))
    assert rule_set_from_json(json.loads(json.dumps(rule_set_to_json(rs)))) == rs
    with pytest.raises(ZeiglerError):
        rule_from_json({"if": [["speed", "x"]], "then": [], "strength": 0})


def test_history_keeps_the_strengths_each_set_ran_with() -> None:
    h = RuleHistory()
    assert h.best is None
    h.append(HistoryEntry(1, 40.0, (R,), 42.0, (7,)))
    h.append(HistoryEntry(5, 60.0, (R.with_strength(0.9),), 58.0, (7,)))
    back = RuleHistory.from_json(json.loads(json.dumps(h.to_json())))
    assert back.entries == h.entries
    assert back.best is not None and back.best.rules[0].strength == 0.9
    assert back.entries[0].rules[0].strength == 0.125


def test_config_json_round_trip_and_validation() -> None:
    c = ZeiglerConfig(model="original", problem_space_size=16)
    assert ZeiglerConfig.from_json(json.loads(json.dumps(c.to_json()))) == c
    assert ZeiglerConfig.from_json({}) == ZeiglerConfig()
    with pytest.raises(ZeiglerError, match="unknown configuration key"):
        ZeiglerConfig.from_json({"mutaton": 0.2})
    with pytest.raises(ZeiglerError, match="model"):
        ZeiglerConfig(model="classic")  # type: ignore[arg-type]
    with pytest.raises(ZeiglerError, match="probability"):
        ZeiglerConfig(mutation=1.5)
    with pytest.raises(ZeiglerError, match="positive"):
        ZeiglerConfig(problems=0)
    with pytest.raises(ZeiglerError, match="exceeds"):
        ZeiglerConfig(max_population=10, problem_space_size=20)
