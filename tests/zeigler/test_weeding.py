"""Weeding (design.md §5 step 4, D6): the bound, incubation, never-fired rules; a property."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rulelang.ast import Action, Rule, Setting
from zeigler.master import MasterRule, MasterRuleSet
from zeigler.weeding import weed, weed_candidates, weeding_bound

RULE = Rule((), (Action((Setting("x", 1),)),))


def entry(rid: int, created: int, credit: float, selected: int, fired: int) -> MasterRule:
    return MasterRule(rid, RULE, created, credit, selected, fired)


def test_bound_is_k_over_generation() -> None:
    assert weeding_bound(100.0, 8) == 12.5
    assert weeding_bound(100.0, 1) == 100.0
    with pytest.raises(ValueError):
        weeding_bound(100.0, 0)


def test_weeding_by_hand() -> None:
    # generation 8, K = 100 -> bound 12.5; incubation 5
    entries = [
        entry(0, 0, 24.8, 2, 5),  # rating 12.4 < 12.5: weeded
        entry(1, 0, 25.0, 2, 5),  # rating 12.5, not below: kept
        entry(2, 0, 90.0, 3, 0),  # never fired while selected: weeded
        entry(3, 0, 0.0, 0, 0),  # never selected: no rating, kept (D6)
        entry(4, 4, 0.0, 2, 0),  # age 4 < incubation 5: spared
        entry(5, 3, 0.0, 2, 0),  # age 5: judged, never fired: weeded
        entry(6, 0, -3.0, 1, 2),  # negative rating: weeded
    ]
    assert weed_candidates(entries, 8, 100.0, 5) == (0, 2, 5, 6)


def test_weed_removes_from_master_and_respects_protect() -> None:
    m = MasterRuleSet()
    a = m.add(RULE, 0)
    b = m.add(RULE, 0)
    m.record([a, b], [0.0, 0.0], [0, 0])
    assert weed(m, 10, 100.0, 0, protect=[b]) == (a,)
    assert m.ids() == (b,)


@settings(max_examples=150, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.integers(0, 20),
            st.floats(-100, 1000, allow_nan=False),
            st.integers(0, 10),
            st.integers(0, 50),
        ),
        max_size=30,
    ),
    st.integers(1, 40),
    st.floats(0.0, 500.0, allow_nan=False),
    st.integers(0, 8),
)
def test_weeding_never_removes_a_fired_rule_rated_at_or_above_the_bound(
    rows: list[tuple[int, float, int, int]], generation: int, k: float, incubation: int
) -> None:
    entries = [entry(i, min(c, generation), cr, s, f) for i, (c, cr, s, f) in enumerate(rows)]
    gone = set(weed_candidates(entries, generation, k, incubation))
    bound = weeding_bound(k, generation)
    for e in entries:
        if e.rule_id in gone:
            assert e.selected >= 1 and generation - e.created >= incubation
            assert e.fired == 0 or (e.rating is not None and e.rating < bound)
        else:
            fired_ok = e.fired > 0 and e.rating is not None and e.rating >= bound
            assert fired_ok or e.selected == 0 or generation - e.created < incubation
