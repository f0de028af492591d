"""Selection of the problem space r_g from the master set (design.md §5 step 5; dissertation 3.2.5).

Two modes alternate each generation. Both return exactly M distinct master ids
(sorted ascending), M being the best-so-far size. A rule that was never
selected has no rating (None): best mode never picks it unless there are fewer
than M rated rules; experimental mode's P_c random rules can (docs/design.md D6).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

__all__ = [
    "experimental_cutoff",
    "select",
    "select_best",
    "select_experimental",
    "select_incumbent",
]


def experimental_cutoff(best: float, worst: float) -> float:
    """C = 7/8 * best + 1/8 * worst."""
    return 7.0 / 8.0 * best + 1.0 / 8.0 * worst


def _ranked(ratings: Mapping[int, float | None]) -> list[int]:
    """Rated ids, best rating first; ties by ascending id."""
    rated = [(r, i) for i, r in ratings.items() if r is not None]
    rated.sort(key=lambda t: (-t[0], t[1]))
    return [i for _, i in rated]


def _reduce(ids: Sequence[int], m: int, rng: np.random.Generator) -> list[int]:
    """Randomly reduce ``ids`` to ``m`` of them (keeps all when there are no more than m)."""
    if len(ids) <= m:
        return list(ids)
    pick = rng.choice(len(ids), size=m, replace=False)
    return [ids[int(j)] for j in pick]


def _fill(
    chosen: list[int], ratings: Mapping[int, float | None], m: int, rng: np.random.Generator
) -> list[int]:
    """Top ``chosen`` up to m: next best-rated rules first, then random unrated ones."""
    have = set(chosen)
    for i in _ranked(ratings):
        if len(chosen) >= m:
            return chosen
        if i not in have:
            chosen.append(i)
            have.add(i)
    rest = [i for i in ratings if i not in have]
    chosen += _reduce(rest, m - len(chosen), rng)
    return chosen


def _check(ratings: Mapping[int, float | None], m: int) -> None:
    if m < 0:
        raise ValueError("M must be >= 0")
    if m > len(ratings):
        raise ValueError(f"cannot select {m} rules from a master set of {len(ratings)}")


def select_best(
    ratings: Mapping[int, float | None], m: int, p: int, rng: np.random.Generator
) -> tuple[int, ...]:
    """Best mode: the M+P best-rated rules, randomly reduced to M.

    Args:
        ratings: every master id with its rating (None = never selected).
        m: M, the size of the result.
        p: P.
        rng: the generator for the random reduction.
    """
    _check(ratings, m)
    top = _ranked(ratings)[: m + p]
    chosen = _fill(_reduce(top, m, rng), ratings, m, rng)
    return tuple(sorted(chosen))


def select_experimental(
    ratings: Mapping[int, float | None], m: int, p_c: int, rng: np.random.Generator
) -> tuple[int, ...]:
    """Experimental mode: all rules rated above C = 7/8*best + 1/8*worst, plus P_c random
    master rules, the union randomly reduced to M (topped up by rating when short)."""
    _check(ratings, m)
    ranked = _ranked(ratings)
    above: list[int] = []
    if ranked:
        values = [ratings[i] for i in ranked]
        best, worst = float(values[0]), float(values[-1])  # type: ignore[arg-type]
        cut = experimental_cutoff(best, worst)
        above = [i for i in ranked if float(ratings[i]) > cut]  # type: ignore[arg-type]
    taken = set(above)
    others = [i for i in ratings if i not in taken]
    randoms = _reduce(others, p_c, rng)
    union = above + randoms
    chosen = _fill(_reduce(union, m, rng), ratings, m, rng)
    return tuple(sorted(chosen))


def select_incumbent(
    ratings: Mapping[int, float | None],
    incumbent: Sequence[int],
    m: int,
    rng: np.random.Generator,
) -> tuple[int, ...]:
    """Best mode from the incumbent (``best_mode="incumbent"``, docs/fidelity.md): the
    best-so-far set's rules still in the master set (the best-rated M when more), topped
    up to M by rating (then random unrated rules), so that the generation's new rules
    are tried against the accepted set."""
    _check(ratings, m)
    have = [i for i in dict.fromkeys(incumbent) if i in ratings]
    if len(have) > m:
        rank = {i: k for k, i in enumerate(_ranked(ratings))}
        have = sorted(have, key=lambda i: (rank.get(i, len(rank)), i))[:m]
    chosen = _fill(have, ratings, m, rng)
    return tuple(sorted(chosen))


def select(
    mode: str,
    ratings: Mapping[int, float | None],
    m: int,
    p_best: int,
    p_random: int,
    rng: np.random.Generator,
    incumbent: Sequence[int] | None = None,
) -> tuple[int, ...]:
    """Dispatch on ``mode`` ("best" | "experimental"); best mode searches around
    ``incumbent`` (:func:`select_incumbent`) when it is given."""
    if mode == "best":
        if incumbent is not None:
            return select_incumbent(ratings, incumbent, m, rng)
        return select_best(ratings, m, p_best, rng)
    if mode == "experimental":
        return select_experimental(ratings, m, p_random, rng)
    raise ValueError(f"unknown selection mode {mode!r}")
