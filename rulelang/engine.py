"""The production system (design.md §3): match → resolve conflicts → act, frozen states, statistics.

:class:`Engine` decides one state at a time (:meth:`Engine.decide`, used by
``zeigler explain`` and traces); :class:`rulelang.inference.BatchInference`
runs many episodes in lock-step with numpy, keeping per-episode action
sequences and the firing statistics f_ip / tf_p that credit assignment needs
(docs/design.md §5.2).

Semantics (the places the dissertation leaves open):

- **Frozen state** (no rule of the current set matches), policy ``recursion``
  (default; dissertation 3.2: "a subtask ... a recursive call to the inference
  process using the original starting rule set"): inference is run with R0
  from the same state at depth 1. If an R0 rule fires it acts and is reported
  as a reintroduction candidate (origin ``"r0"`` in the statistics; it is *not*
  added to the current set — that is the adaptive system's choice). If R0 is
  frozen too, covering (dissertation 4.2.2) creates a rule that matches the
  state (:class:`CoverConfig`, :func:`make_cover_rule`), strength 0, with a
  random action. Running R0 again from the same state would give the same
  answer, so depths past 1 add nothing: ``max_depth = 0`` skips the subtask
  (straight to covering), any ``max_depth >= 1`` allows the one R0 call.
- Policy ``partial`` (SAMUEL-style): the current-set rules with the most
  satisfied conditions (at least one) form the match set and the strategy
  picks among them; if no rule satisfies any condition, covering. Policy
  ``none``: nothing fires, the default action is sent (for ``explain``).
- **Covering rules join the current set of their episode** (in a
  :class:`~rulelang.inference.BatchInference`; via :meth:`Engine.add_rules` for
  an engine used directly) at the end of the step that made them, so a state
  does not cover twice. Other episodes of a batch never see them: episodes are
  independent, and a batch can be split or joined without changing any result
  (docs/fidelity.md, "Episodes independent of their batch").
- **Action sequences**: a rule with k > 1 actions performs them on k successive
  steps of its episode; while a sequence is pending the episode makes no new
  match. The rule's firing is counted once, on the step it is chosen.
- **Random numbers**: each episode draws from its own generator (or, given one
  generator, all episodes from it in ascending index). Per step, with a
  strategy that draws (``random``), one uniform per deciding episode is drawn
  first and serves the draw at whichever level fires; then a covering rule draws
  its actions (one ``rng.integers`` per action variable, schema order).

Conflict resolution is the configured :class:`~rulelang.resolution.Strategy`; a
decision keeps its :class:`~rulelang.resolution.Pick` (the competing rules, the
key that decided, the ties) and renders its reason from it.
"""

from __future__ import annotations

import enum
from bisect import bisect_left, bisect_right
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from rulelang.ast import Action, Condition, Rule, Setting
from rulelang.matcher import CompiledMatcher
from rulelang.resolution import Pick, Strategy, lookup, rule_numbers
from rulelang.schema import Schema

__all__ = [
    "CoverConfig",
    "Decision",
    "Engine",
    "EngineConfig",
    "FrozenPolicy",
    "make_cover_rule",
]


class FrozenPolicy(enum.StrEnum):
    """What to do when no rule of the current set matches (docs/design.md §3)."""

    RECURSION = "recursion"
    PARTIAL = "partial"
    NONE = "none"


@dataclass(frozen=True, slots=True)
class CoverConfig:
    """How covering builds a rule for a frozen state (docs/design.md §3, dissertation 4.2.2).

    The rule conditions on every schema sensor not in ``exclude`` whose reading is
    present and inside the domain's range. Its interval is the domain value equal
    to the reading (or the two grid values enclosing an off-grid reading), widened
    by ``window`` domain values on each side and clipped to the domain; ``window = 0``
    is the exact reading. Readings outside the domain's range get no condition, so
    the rule always matches the state it was made for. Callers usually exclude
    internal sensors such as a step counter, which would make the rule fire once.
    """

    window: int = 0
    exclude: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.window < 0:
            raise ValueError("cover window must be >= 0")
        object.__setattr__(self, "exclude", tuple(self.exclude))


@dataclass(frozen=True, slots=True)
class EngineConfig:
    """Configuration of the inference engine; names are accepted for the strategy (one of
    :func:`rulelang.resolution.names`) and the frozen policy."""

    strategy: Strategy = Strategy.STRENGTH
    frozen_policy: FrozenPolicy = FrozenPolicy.RECURSION
    max_depth: int = 1
    cover: CoverConfig = field(default_factory=CoverConfig)

    def __post_init__(self) -> None:
        object.__setattr__(self, "strategy", lookup(self.strategy))
        object.__setattr__(self, "frozen_policy", FrozenPolicy(self.frozen_policy))
        if self.max_depth < 0:
            raise ValueError("max_depth must be >= 0")


@dataclass(frozen=True, slots=True)
class Decision:
    """The engine's answer for one state.

    Attributes:
        source: ``set`` (a rule of the current set matched), ``partial`` (partial
            matching picked a rule of the current set), ``r0`` (the R0 subtask fired
            a rule: a reintroduction candidate), ``cover`` (a covering rule was made
            and fired) or ``none`` (nothing fired).
        winner: index of the acting rule in the current set (``set``/``partial``) or
            in R0 (``r0``); -1 for ``cover`` and ``none``.
        rule: the acting rule (the new rule for ``cover``), or None.
        matching: indices of the current-set rules that match, ascending.
        action: every control variable's value on this step (defaults filled in).
        note: what the source adds to the reason (the frozen state's answer; empty
            for ``set``).
        strategy: the conflict-resolution strategy used.
        pick: the decision between the competing rules (``set``, ``partial``, ``r0``),
            with the rules the winner tied with; None for ``cover`` and ``none``.
        r0_matching: indices of the R0 rules that match (``r0`` only).
        new_rule: the covering rule (``cover`` only); add it with :meth:`Engine.add_rules`.
    """

    source: str
    winner: int
    rule: Rule | None
    matching: tuple[int, ...]
    action: Mapping[str, int]
    note: str
    strategy: Strategy
    pick: Pick | None = None
    r0_matching: tuple[int, ...] = ()
    new_rule: Rule | None = None

    @property
    def tie(self) -> bool:
        """Another candidate had the winner's key; the winner won by order."""
        return self.pick is not None and bool(self.pick.tied)

    @property
    def reason(self) -> str:
        """One line saying why: the note, then the pick's reason (tied rules by index)."""
        return self.describe()

    def describe(self, name: Callable[[Sequence[int]], str] = rule_numbers) -> str:
        """:attr:`reason` with the tied rules named by ``name``."""
        if self.pick is None or self.rule is None:
            return self.note
        why = self.pick.describe(self.rule, name)
        return f"{self.note}; {why}" if self.note else why


def make_cover_rule(
    state: Mapping[str, int], schema: Schema, cover: CoverConfig, rng: np.random.Generator
) -> Rule:
    """A strength-0 rule matching ``state`` with a random action (see :class:`CoverConfig`).

    The action sets every control variable to a value drawn uniformly from its
    domain, one ``rng.integers`` call per variable in schema order.
    """
    conditions = []
    for var in schema.sensors:
        if var.name in cover.exclude:
            continue
        v = state.get(var.name)
        if v is None:
            continue
        vals = var.domain.values
        if v < vals[0] or v > vals[-1]:
            continue
        lo_k = max(bisect_right(vals, v) - 1 - cover.window, 0)
        hi_k = min(bisect_left(vals, v) + cover.window, len(vals) - 1)
        conditions.append(Condition(var.name, vals[lo_k], vals[hi_k]))
    settings = []
    for act in schema.actions:
        vals = act.domain.values
        settings.append(Setting(act.name, vals[int(rng.integers(len(vals)))]))
    return Rule(tuple(conditions), (Action(tuple(settings)),), 0.0)


class Engine:
    """A rule set ready to run: the current set, R0, their matchers and the configuration.

    Args:
        rules: the current rule set (the problem space r_g).
        schema: sensors and control variables the rules are written against.
        r0: the original starting rule set for the frozen-state subtask; defaults
            to ``rules``.
        config: the engine configuration.
        default_action: value of each control variable a rule does not set
            (missing names: 0, meaning "no change").

    Raises:
        ValueError: a rule names a sensor or control variable the schema lacks.
    """

    def __init__(
        self,
        rules: Sequence[Rule],
        schema: Schema,
        *,
        r0: Sequence[Rule] | None = None,
        config: EngineConfig | None = None,
        default_action: Mapping[str, int] | None = None,
    ) -> None:
        self.schema = schema
        self.config = config if config is not None else EngineConfig()
        defaults = dict(default_action or {})
        unknown = set(defaults) - set(schema.action_names)
        if unknown:
            raise ValueError(f"default_action names unknown control variables {sorted(unknown)}")
        self.default_action: dict[str, int] = {
            a: int(defaults.get(a, 0)) for a in schema.action_names
        }
        self._rules: tuple[Rule, ...] = tuple(rules)
        self.r0: tuple[Rule, ...] = self._rules if r0 is None else tuple(r0)
        for r in self._rules + self.r0:
            self._check_actions(r)
        self._matcher = CompiledMatcher(self._rules, schema, order=self.config.strategy)
        same = len(self.r0) == len(self._rules) and all(
            a is b for a, b in zip(self.r0, self._rules, strict=True)
        )
        self._r0_matcher = (
            self._matcher if same else CompiledMatcher(self.r0, schema, order=self.config.strategy)
        )

    def _check_actions(self, rule: Rule) -> None:
        names = set(self.schema.action_names)
        for a in rule.actions:
            for s in a.settings:
                if s.variable not in names:
                    raise ValueError(f"rule sets unknown control variable {s.variable!r}")

    @property
    def rules(self) -> tuple[Rule, ...]:
        """The current rule set (grows when covering rules are added)."""
        return self._rules

    @property
    def matcher(self) -> CompiledMatcher:
        """Compiled matcher of the current set, bits in the strategy's priority order."""
        return self._matcher

    @property
    def r0_matcher(self) -> CompiledMatcher:
        return self._r0_matcher

    def copy(self) -> Engine:
        """An engine with the same current set, R0 and configuration (matchers shared)."""
        other = Engine.__new__(Engine)
        other.schema = self.schema
        other.config = self.config
        other.default_action = dict(self.default_action)
        other._rules = self._rules
        other.r0 = self.r0
        other._matcher = self._matcher
        other._r0_matcher = self._r0_matcher
        return other

    def add_rules(self, rules: Sequence[Rule]) -> None:
        """Append rules (e.g. covering rules) to the current set and recompile its matcher."""
        if not rules:
            return
        for r in rules:
            self._check_actions(r)
        self._rules = self._rules + tuple(rules)
        self._matcher = CompiledMatcher(self._rules, self.schema, order=self.config.strategy)

    def action_of(self, rule: Rule | None, step: int = 0) -> dict[str, int]:
        """Every control variable's value when ``rule`` performs action ``step`` of its sequence."""
        out = dict(self.default_action)
        if rule is not None and step < len(rule.actions):
            out.update(rule.actions[step].as_dict())
        return out

    # --------------------------------------------------------------- deciding

    def decide(
        self,
        state: Mapping[str, int],
        rng: np.random.Generator | None = None,
        *,
        u: float | None = None,
    ) -> Decision:
        """Match, resolve conflicts and handle a frozen state for one state (docs/design.md §3).

        Args:
            state: sensor readings by name (missing sensor: rules on it do not match).
            rng: draws ``u`` for a strategy that draws and covering rules' actions.
            u: the uniform number of a strategy that draws (from ``rng`` if None).

        Returns:
            The decision. A covering rule is returned in ``new_rule`` and is not
            added to the current set (:meth:`add_rules` does that).

        Raises:
            ValueError: a random draw or covering is needed and no ``rng`` was given.
        """
        u = self._uniform(rng, u)
        matching = tuple(self._matcher.matching(state))
        if matching:
            pick = self._pick(self._rules, self._matcher, matching, state, u)
            rule = self._rules[pick.winner]
            return Decision(
                "set",
                pick.winner,
                rule,
                matching,
                self.action_of(rule),
                "",
                self.config.strategy,
                pick,
            )
        return self.frozen_decision(state, rng, u=u)

    def frozen_decision(
        self,
        state: Mapping[str, int],
        rng: np.random.Generator | None = None,
        *,
        u: float | None = None,
    ) -> Decision:
        """The decision for a state no current-set rule matches (docs/design.md §3 frozen state):
        the policy's answer — nothing, partial matching, the R0 subtask or covering.

        :meth:`decide` calls it after matching; a caller that already knows no rule
        matches (a batched matcher said so) may call it directly.
        """
        strategy = self.config.strategy
        u = self._uniform(rng, u)
        policy = self.config.frozen_policy
        if policy is FrozenPolicy.NONE:
            return Decision(
                "none",
                -1,
                None,
                (),
                self.action_of(None),
                "no rule matches (frozen state); nothing fires",
                strategy,
            )
        if policy is FrozenPolicy.PARTIAL:
            d = self._partial(state, u)
            if d is not None:
                return d
            frozen_why = "no rule satisfies any condition"
        else:
            frozen_why = "no rule matches"
            if self.config.max_depth >= 1 and self.r0:
                r0_matching = tuple(self._r0_matcher.matching(state))
                if r0_matching:
                    pick = self._pick(self.r0, self._r0_matcher, r0_matching, state, u)
                    w = pick.winner
                    return Decision(
                        "r0",
                        w,
                        self.r0[w],
                        (),
                        self.action_of(self.r0[w]),
                        f"frozen state: subtask with R0 fired R0 rule {w} "
                        "(reintroduction candidate)",
                        strategy,
                        pick,
                        r0_matching,
                    )
                frozen_why += "; R0 is frozen too"
            else:
                frozen_why += "; no R0 subtask (depth bound)"
        if rng is None:
            raise ValueError("covering a frozen state needs an rng")
        new = make_cover_rule(state, self.schema, self.config.cover, rng)
        return Decision(
            "cover",
            -1,
            new,
            (),
            self.action_of(new),
            f"frozen state ({frozen_why}): covering rule made, strength 0",
            strategy,
            new_rule=new,
        )

    def _uniform(self, rng: np.random.Generator | None, u: float | None) -> float | None:
        """``u``, or for a strategy that draws and no ``u`` one drawn from ``rng``."""
        if u is not None or not self.config.strategy.draws:
            return u
        if rng is None:
            raise ValueError(f"the {self.config.strategy} strategy needs an rng or u")
        return float(rng.random())

    def _pick(
        self,
        rules: Sequence[Rule],
        matcher: CompiledMatcher,
        matching: Sequence[int],
        state: Mapping[str, int],
        u: float | None,
    ) -> Pick:
        """The strategy's decision among ``matching`` (``rules`` compiled in ``matcher``)."""
        strategy = self.config.strategy
        if strategy.draws:
            assert u is not None
            w = matcher.pick_random(state, u)
        else:
            w = matcher.winner(state)
        return strategy.pick(rules, matching, w, u)

    def _partial(self, state: Mapping[str, int], u: float | None) -> Decision | None:
        """SAMUEL-style partial match: the rules with the most satisfied conditions."""
        counts = [
            sum(
                1
                for c in r.conditions
                if (v := state.get(c.sensor)) is not None and c.lo <= v <= c.hi
            )
            for r in self._rules
        ]
        best = max(counts, default=0)
        if best < 1:
            return None
        cands = [i for i, k in enumerate(counts) if k == best]
        rank = np.empty(len(self._rules), dtype=np.int64)
        rank[self._matcher.order] = np.arange(len(self._rules))
        cands.sort(key=lambda i: int(rank[i]))
        strategy = self.config.strategy
        w = strategy.among(self._rules, cands, u)
        r = self._rules[w]
        return Decision(
            "partial",
            w,
            r,
            (),
            self.action_of(r),
            f"frozen state: partial match ({best} of {len(r.conditions)} conditions)",
            strategy,
            strategy.pick(self._rules, cands, w, u),
        )
