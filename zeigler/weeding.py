"""Weeding (docs/design.md §5 step 4, D6; dissertation 3.2.5): drop never-fired and low-rated rules.

Only rules that have been in a problem space (|S| >= 1) and are past their
incubation are judged: such a rule is removed when it never fired in any
generation it was selected in, or when its rating C_i/|S| is below
``K / generation``.
"""

from __future__ import annotations

from collections.abc import Iterable

from zeigler.master import MasterRule, MasterRuleSet

__all__ = ["weed", "weed_candidates", "weeding_bound"]


def weeding_bound(k: float, generation: int) -> float:
    """The low-performance bound K / generation (K = 100, docs/design.md D4)."""
    if generation < 1:
        raise ValueError("generation must be >= 1")
    return k / generation


def _is_weed(e: MasterRule, generation: int, bound: float, incubation: int) -> bool:
    if e.selected == 0 or generation - e.created < incubation:
        return False
    if e.fired == 0:
        return True
    rating = e.rating
    return rating is not None and rating < bound


def weed_candidates(
    entries: Iterable[MasterRule], generation: int, k: float, incubation: int
) -> tuple[int, ...]:
    """Ids of the rules weeding removes at ``generation`` (pure; docs/design.md D6)."""
    bound = weeding_bound(k, generation)
    return tuple(e.rule_id for e in entries if _is_weed(e, generation, bound, incubation))


def weed(
    master: MasterRuleSet,
    generation: int,
    k: float,
    incubation: int,
    *,
    protect: Iterable[int] = (),
) -> tuple[int, ...]:
    """Remove the weeds from ``master`` (except ``protect``); returns the removed ids."""
    keep = set(protect)
    ids = tuple(i for i in weed_candidates(master, generation, k, incubation) if i not in keep)
    master.remove(ids)
    return ids
