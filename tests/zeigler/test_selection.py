"""Selection (docs/design.md §5 step 5): the cutoff, both modes by hand, and exact-M properties."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zeigler.selection import (
    experimental_cutoff,
    select,
    select_best,
    select_experimental,
    select_incumbent,
)


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def test_experimental_cutoff_by_hand() -> None:
    assert experimental_cutoff(80.0, 0.0) == 70.0
    assert experimental_cutoff(100.0, 20.0) == 90.0  # 87.5 + 2.5
    assert experimental_cutoff(-8.0, -16.0) == -9.0


def test_best_mode_takes_the_m_plus_p_best() -> None:
    ratings = {0: 10.0, 1: 30.0, 2: 20.0, 3: None, 4: 5.0}
    # P = 0: exactly the two best
    assert select_best(ratings, 2, 0, rng()) == (1, 2)
    # P = 1: two of the three best {1, 2, 0}, never 3 (unrated) or 4
    seen = set()
    for s in range(40):
        out = select_best(ratings, 2, 1, rng(s))
        assert len(out) == 2 and set(out) <= {0, 1, 2}
        seen.add(out)
    assert seen == {(0, 1), (0, 2), (1, 2)}  # the reduction really is random


def test_best_mode_tops_up_with_unrated_rules_when_too_few_are_rated() -> None:
    ratings = {0: 1.0, 1: None, 2: None}
    out = select_best(ratings, 2, 5, rng())
    assert 0 in out and len(out) == 2


def test_incumbent_mode_keeps_the_best_so_far_rules() -> None:
    ratings = {0: 10.0, 1: 30.0, 2: 20.0, 3: None, 4: 5.0}
    # the incumbent's rules still in the master set (7 was weeded), topped up by rating
    assert select_incumbent(ratings, [4, 7, 0], 3, rng()) == (0, 1, 4)
    # more incumbent rules than M: the best-rated of them
    assert select_incumbent(ratings, [4, 0, 2, 3], 2, rng()) == (0, 2)
    # an unrated incumbent rule ranks below the rated ones
    assert select_incumbent(ratings, [3, 4], 1, rng()) == (4,)


def test_experimental_mode_by_hand() -> None:
    ratings = {0: 100.0, 1: 95.0, 2: 50.0, 3: 20.0, 4: None, 5: None}
    # cutoff 7/8*100 + 1/8*20 = 90: rules 0 and 1 are above it
    assert select_experimental(ratings, 2, 0, rng()) == (0, 1)
    # P_c = 2 random extra rules, M = 4: union of {0, 1} and two of {2, 3, 4, 5}
    drawn = set()
    for s in range(40):
        out = select_experimental(ratings, 4, 2, rng(s))
        assert len(out) == 4 and {0, 1} <= set(out)
        drawn |= set(out) - {0, 1}
    assert drawn == {2, 3, 4, 5}  # unrated rules can be explored (D6)
    # union shorter than M: topped up by rating (rule 2 next)
    assert select_experimental(ratings, 3, 0, rng()) == (0, 1, 2)


def test_experimental_mode_reduces_the_union_to_m() -> None:
    ratings: dict[int, float | None] = {i: 100.0 for i in range(6)}
    ratings[6] = 0.0  # cutoff 87.5: rules 0..5 are above it
    seen: set[int] = set()
    for s in range(30):
        out = select_experimental(ratings, 3, 0, rng(s))
        assert len(out) == 3 and set(out) <= set(range(6))
        seen |= set(out)
    assert seen == set(range(6))


def test_select_dispatches_and_rejects_bad_input() -> None:
    ratings = {0: 1.0, 1: 2.0}
    assert select("best", ratings, 1, 0, 0, rng()) == (1,)
    assert select("experimental", ratings, 1, 0, 0, rng()) == (1,)
    with pytest.raises(ValueError):
        select("worst", ratings, 1, 0, 0, rng())
    with pytest.raises(ValueError):
        select_best(ratings, 3, 0, rng())


ratings_st = st.dictionaries(
    st.integers(0, 500),
    st.one_of(st.none(), st.floats(-1e4, 1e4, allow_nan=False)),
    min_size=1,
    max_size=60,
)


@settings(max_examples=200, deadline=None)
@given(ratings_st, st.data(), st.integers(0, 80), st.integers(0, 2**32 - 1), st.booleans())
def test_selection_returns_exactly_m_distinct_master_rules(
    ratings: dict[int, float | None], data: st.DataObject, p: int, seed: int, best: bool
) -> None:
    m = data.draw(st.integers(0, len(ratings)))
    mode = "best" if best else "experimental"
    out = select(mode, ratings, m, p, p, rng(seed))
    assert len(out) == m
    assert len(set(out)) == m
    assert set(out) <= set(ratings)
    assert list(out) == sorted(out)


@settings(max_examples=100, deadline=None)
@given(ratings_st, st.integers(0, 2**32 - 1))
def test_best_mode_with_p_zero_is_the_top_m(ratings: dict[int, float | None], seed: int) -> None:
    rated = sorted((i for i, r in ratings.items() if r is not None), key=lambda i: -ratings[i])  # type: ignore[operator]
    m = len(rated) // 2
    out = select_best(ratings, m, 0, rng(seed))
    worst_in = min((ratings[i] for i in out), default=None)  # type: ignore[type-var]
    best_out = max((ratings[i] for i in rated if i not in out), default=None)  # type: ignore[type-var]
    if worst_in is not None and best_out is not None:
        assert worst_in >= best_out
