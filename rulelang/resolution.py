"""Conflict resolution (design.md §3): the strategies by name, and a decision between rules as data.

A :class:`Strategy` says which of the rules matching a state fires. Its ``key``
ranks them, compared highest first; ``ties`` says which of the rules sharing the
best key wins, the one earliest in the rule set or the latest; a strategy that
``draws`` walks the matches in that order and picks one at random, with
probability proportional to strength, from a uniform number the caller supplies
(:func:`random_pick`). :meth:`Strategy.order` is the priority order the matchers
lay their bits out in (:mod:`rulelang.matcher`); the engine, batched inference,
``zeigler explain`` and the merge of representatives (``zeigler.merge``) take
their strategy from the registry here, so a new strategy is one :func:`register`
call.

A :class:`Pick` is one decision between matching rules: the candidates, the
winner, the key that decided, the candidates it tied with on that key (beaten by
the rules' order) and a draw's uniform number. :meth:`Pick.describe` renders it
with the strategy's ``reason`` template; the engine's reasons and
``zeigler explain`` both come from it.

The built-in strategies: ``strength``, the matching rule of highest strength, ties
by the rules' order (what evolution uses); ``specificity``, most conditions, then
highest strength, then order; ``random``, a strength-proportional draw (negative
strengths count as 0; all zero: uniform).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import ClassVar, Literal

from rulelang.ast import Rule

__all__ = [
    "Key",
    "Pick",
    "Strategy",
    "Ties",
    "lookup",
    "names",
    "random_pick",
    "register",
    "registered",
    "rule_numbers",
    "unregister",
]

#: Which of the rules sharing the best key wins: the first in the rule set, or the last.
Ties = Literal["first", "last"]

#: What a strategy compares, highest first: a number, or a tuple of them (lexicographic).
Key = float | tuple[float, ...]

_TIE_ORDER: dict[str, str] = {"first": "order", "last": "reverse order"}


@dataclass(frozen=True, slots=True, eq=False, repr=False)
class Strategy:
    """A conflict-resolution strategy (docs/design.md §3); one object per name, registered.

    Attributes:
        name: the registry's key (``EngineConfig(strategy=...)``, ``--strategy``).
        key: what is compared (:data:`Key`), highest first; the best key among the
            matches decides.
        reason: the explanation, a :meth:`str.format` template over ``n`` (the rules
            competing), ``strength`` (the winner's), ``conditions`` (the winner's, as
            ``"2 conditions"``) and ``u`` (a draw's uniform number).
        ties: which of the rules sharing the best key fires (:data:`Ties`).
        draws: draw among the matches, in priority order, with probability
            proportional to strength (:func:`random_pick`) instead of taking the first.

    Strategies compare by identity and pickle by name, so a configuration sent to a
    worker process keeps the registered object.
    """

    name: str
    key: Callable[[Rule], Key]
    reason: str
    ties: Ties = "first"
    draws: bool = False

    STRENGTH: ClassVar[Strategy]
    SPECIFICITY: ClassVar[Strategy]
    RANDOM: ClassVar[Strategy]

    def __post_init__(self) -> None:
        if self.ties not in _TIE_ORDER:
            raise ValueError(f"ties must be 'first' or 'last', not {self.ties!r}")

    def __str__(self) -> str:
        return self.name

    def __repr__(self) -> str:
        return f"Strategy({self.name!r})"

    def __reduce__(self) -> tuple[object, ...]:
        return (lookup, (self.name,))

    def order(self, rules: Sequence[Rule]) -> list[int]:
        """Indices of ``rules`` in priority order: best key first, ties as :attr:`ties` says
        (a stable sort; a strategy whose key is constant keeps the rules' order)."""
        keys = list(map(self.key, rules))
        idx = list(range(len(rules)))
        if self.ties == "last":
            idx.reverse()
        idx.sort(key=keys.__getitem__, reverse=True)  # stable: equal keys keep idx's order
        return idx

    def among(self, rules: Sequence[Rule], ordered: Sequence[int], u: float | None) -> int:
        """The winner among matching rules listed in priority order (-1: none): the first,
        or for a strategy that draws the one :func:`random_pick` draws with ``u``.

        Raises:
            ValueError: the strategy draws and ``u`` is None.
        """
        if self.draws and u is None:
            raise ValueError(f"the {self.name} strategy needs a uniform number u")
        if not ordered:
            return -1
        if u is None or not self.draws:
            return ordered[0]
        return ordered[random_pick([rules[i].strength for i in ordered], u)]

    def pick(
        self, rules: Sequence[Rule], candidates: Sequence[int], winner: int, u: float | None
    ) -> Pick:
        """Why ``winner`` won among ``candidates``: its key, and the candidates sharing it
        (none for a draw, which keys do not decide)."""
        key = self.key(rules[winner])
        tied = (
            ()
            if self.draws
            else tuple(i for i in candidates if i != winner and self.key(rules[i]) == key)
        )
        return Pick(self, winner, tuple(candidates), key, tied, u if self.draws else None)


def rule_numbers(tied: Sequence[int]) -> str:
    """Tied rules by index, as the engine names them: ``rule(s) 2, 5``, at most five."""
    more = ", …" if len(tied) > 5 else ""
    return "rule(s) " + ", ".join(str(i) for i in tied[:5]) + more


@dataclass(frozen=True, slots=True)
class Pick:
    """One decision between matching rules, as data (docs/design.md §3).

    Attributes:
        strategy: the strategy that decided.
        winner: the rule that fires (an index into the rules decided among).
        candidates: the rules that competed (the matches, or partial matching's best).
        key: the winner's :attr:`Strategy.key`, what decided.
        tied: the other candidates with that key; the winner beat them by order.
        u: the uniform number of a draw (None unless the strategy draws).
    """

    strategy: Strategy
    winner: int
    candidates: tuple[int, ...]
    key: Key
    tied: tuple[int, ...] = ()
    u: float | None = None

    def describe(self, rule: Rule, name: Callable[[Sequence[int]], str] = rule_numbers) -> str:
        """The strategy's ``reason`` for winner ``rule``, then the tie, its rules named by
        ``name`` (``zeigler explain`` names them by line)."""
        c = len(rule.conditions)
        text = self.strategy.reason.format(
            n=len(self.candidates),
            strength=rule.strength,
            conditions=f"{c} condition{'' if c == 1 else 's'}",
            u=self.u,
        )
        if self.tied:
            text += f"; tie with {name(self.tied)} broken by {_TIE_ORDER[self.strategy.ties]}"
        return text


def random_pick(weights: Sequence[float], u: float) -> int:
    """Position in ``weights`` drawn proportionally to them from ``u`` in [0, 1).

    Weights below 0 count as 0 and are divided by the largest (no overflow); when they
    are all 0 every position is equally likely. The running sum is accumulated left
    to right, exactly as ``np.cumsum`` does, so the batched draw
    (:meth:`rulelang.matcher.CompiledMatcher.pick_random_batch`) picks the same.
    """
    w = [x if x > 0.0 else 0.0 for x in weights]
    if not w:
        return -1
    top = max(w)
    if top > 0.0:  # scale to at most 1 so the running sum cannot overflow
        w = [x / top for x in w]
    total = 0.0
    cum = []
    for x in w:
        total += x
        cum.append(total)
    if total > 0.0:
        target = u * total
        for k, c in enumerate(cum):
            if c > target:
                return k
        return len(w) - 1
    return min(int(u * len(w)), len(w) - 1)


# ------------------------------------------------------------------ the registry

_REGISTRY: dict[str, Strategy] = {}


def register(strategy: Strategy) -> Strategy:
    """Add ``strategy`` under its name and return it.

    Raises:
        ValueError: the name is taken.
    """
    if strategy.name in _REGISTRY:
        raise ValueError(f"a conflict-resolution strategy named {strategy.name!r} exists")
    _REGISTRY[strategy.name] = strategy
    return strategy


def unregister(name: str) -> None:
    """Remove the strategy ``name`` (one a test registered); built-in ones stay."""
    if name in (s.name for s in _BUILT_IN):
        raise ValueError(f"{name!r} is a built-in strategy")
    _REGISTRY.pop(name, None)


def lookup(strategy: Strategy | str) -> Strategy:
    """The registered strategy of this name (a :class:`Strategy` is returned as it is).

    Raises:
        ValueError: no strategy has this name.
    """
    if isinstance(strategy, Strategy):
        return strategy
    found = _REGISTRY.get(strategy)
    if found is None:
        raise ValueError(
            f"unknown conflict-resolution strategy {strategy!r}; expected one of "
            + ", ".join(_REGISTRY)
        )
    return found


def registered() -> tuple[Strategy, ...]:
    """The registered strategies, in order of registration."""
    return tuple(_REGISTRY.values())


def names() -> tuple[str, ...]:
    """The registered strategies' names, in order of registration."""
    return tuple(_REGISTRY)


def _strength(rule: Rule) -> Key:
    return rule.strength


def _specificity(rule: Rule) -> Key:
    return (len(rule.conditions), rule.strength)


def _no_key(rule: Rule) -> Key:
    return 0.0


_BUILT_IN = tuple(
    register(s)
    for s in (
        Strategy("strength", _strength, "highest strength {strength:g} of {n} matching"),
        Strategy(
            "specificity",
            _specificity,
            "most specific ({conditions}, strength {strength:g}) of {n} matching",
        ),
        Strategy(
            "random",
            _no_key,
            "drawn proportional to strength among {n} matching (u={u:.4f})",
            draws=True,
        ),
    )
)
Strategy.STRENGTH, Strategy.SPECIFICITY, Strategy.RANDOM = _BUILT_IN
