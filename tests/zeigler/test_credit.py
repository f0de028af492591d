"""Credit formulas of docs/design.md §5 with numbers worked by hand."""

from __future__ import annotations

import numpy as np
import pytest

from rulelang.ast import Action, Condition, Rule, Setting
from zeigler.credit import (
    complexities,
    paired_gain_significant,
    problem_credit,
    rule_credit,
    rule_firings,
    rule_set_performance,
    utilization,
)
from zeigler.master import MasterRuleSet
from zeigler.task import Evaluation

PAYOFF = np.array([1.0, 0.25])
FIRINGS = np.array([[3, 1], [0, 2]])
TOTAL = np.array([4, 2])
COMPLEXITY = [2, 3]


def test_problem_credit_is_percent_scale() -> None:
    # D4: C_p = 100 * payoff
    assert problem_credit(PAYOFF).tolist() == [100.0, 25.0]
    ev = Evaluation(PAYOFF, FIRINGS, TOTAL)
    assert ev.credit.tolist() == [100.0, 25.0]


def test_utilization() -> None:
    # u_ip = f_ip / tf_p
    assert utilization(FIRINGS, TOTAL).tolist() == [[0.75, 0.25], [0.0, 1.0]]


def test_utilization_of_a_problem_without_firings_is_zero() -> None:
    u = utilization(np.array([[0, 0], [1, 1]]), np.array([0, 2]))
    assert u.tolist() == [[0.0, 0.0], [0.5, 0.5]]


def test_rule_credit_by_hand() -> None:
    # C_ip = (3*C_p - 0.1*complexity) * u_ip
    # rule 0: (300 - 0.2) * 0.75 + (75 - 0.2) * 0    = 224.85
    # rule 1: (300 - 0.3) * 0.25 + (75 - 0.3) * 1.0  = 74.925 + 74.7 = 149.625
    c = rule_credit(problem_credit(PAYOFF), COMPLEXITY, FIRINGS, TOTAL)
    assert c == pytest.approx([224.85, 149.625], abs=1e-12)


def test_complexity_penalty_can_make_credit_negative() -> None:
    # a rule of complexity 14 alone in a problem that paid nothing: (0 - 1.4) * 1
    c = rule_credit(np.array([0.0]), [14], np.array([[5]]), np.array([5]))
    assert c == pytest.approx([-1.4])


def test_rule_firings_and_cr() -> None:
    # f_ig = Σ_p f_ip ; CR = (1/|P|) Σ_p C_p = (100 + 25) / 2
    assert rule_firings(FIRINGS).tolist() == [3, 3]
    assert rule_set_performance(problem_credit(PAYOFF)) == 62.5


def test_complexity_counts_conditions_and_settings() -> None:
    r = Rule(
        (Condition("a", 0, 1), Condition("b", 2, 2)),
        (Action((Setting("x", 1), Setting("y", 0))), Action((Setting("x", 0),))),
    )
    assert complexities([r]).tolist() == [5]  # D5: 2 conditions + 3 settings


def test_rating_is_credit_per_selected_generation() -> None:
    # C_i = Σ_{g∈S} C_ig ; rating = C_i / |S| = (224.85 + 100) / 2
    m = MasterRuleSet()
    rid = m.add(Rule((), (Action((Setting("x", 1),)),)), 0)
    assert m.get(rid).rating is None
    m.record([rid], [224.85], [3])
    m.record([rid], [100.0], [1])
    e = m.get(rid)
    assert (e.selected, e.fired) == (2, 4)
    assert e.rating == pytest.approx(162.425)


def test_shapes_are_checked() -> None:
    with pytest.raises(ValueError):
        rule_credit(np.array([1.0]), [1, 2], FIRINGS, TOTAL)
    with pytest.raises(ValueError):
        utilization(np.array([1, 2]), np.array([1, 2]))


def test_paired_gain_needs_z_standard_errors() -> None:
    inc = np.array([50.0, 100.0, 20.0, 100.0])
    small = inc + np.array([1.0, -1.0, 2.0, 0.0])  # mean gain 0.5, SE ~0.65
    assert paired_gain_significant(small, inc, 0.0)
    assert not paired_gain_significant(small, inc, 1.0)
    big = inc + np.array([10.0, 12.0, 9.0, 11.0])  # mean gain 10.5, SE ~0.65
    assert paired_gain_significant(big, inc, 2.0)
    # no difference at all is no gain once a margin is asked for
    assert not paired_gain_significant(inc, inc, 1.0)
    # a constant gain has no spread: any positive gain counts
    assert paired_gain_significant(inc + 1.0, inc, 3.0)
    assert not paired_gain_significant(inc - 1.0, inc, 3.0)
