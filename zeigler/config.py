"""The configuration of one Zeigler adaptive system (docs/design.md §5, decisions D4-D8, D10)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields
from typing import Any, Literal

from rulelang.errors import ZeiglerError

__all__ = ["MODELS", "RacingConfig", "ZeiglerConfig", "check_accept_z"]

Model = Literal["racing", "original", "modified"]
#: The learners: ``racing`` (the default, docs/design.md "Racing") and the dissertation's two.
MODELS: tuple[str, ...] = ("racing", "original", "modified")
NewRuleStrength = Literal["zero", "parent"]
StrengthFrom = Literal["rating", "utility", "incumbent"]
InitialSpace = Literal["random", "seed"]
BestMode = Literal["rated", "incumbent"]


def check_accept_z(name: str, z: object) -> None:
    """A re-test margin in standard errors (D10) must be a number >= 0."""
    if isinstance(z, bool) or not isinstance(z, int | float) or not z >= 0:
        raise ZeiglerError(f"{name} must be a number >= 0, not {z!r}")


def _check_int(name: str, value: object, least: int) -> None:
    if not isinstance(value, int) or isinstance(value, bool) or value < least:
        kind = "positive" if least == 1 else "non-negative"
        raise ZeiglerError(f"{name} must be a {kind} integer, not {value!r}")


@dataclass(frozen=True, slots=True)
class RacingConfig:
    """Parameters of the racing learner (docs/design.md, "Racing"; defaults measured there).

    Attributes:
        screen_problems: most problems of the screening pool, where candidates are raced.
        confirm_problems: most problems of the confirmation pool, never used to choose a
            candidate, where the finalists' paired gain is tested.
        start_problems: problems the incumbent runs on first, shared by the two pools in
            the ratio of their sizes; None: both pools full from the start (a smaller
            start makes the first generations cheap, for runs on a small budget).
        fresh_problems: new problems per generation; they join the confirmation pool,
            whose oldest move to the screening pool to keep the ratio (the pools grow
            to their sizes), whose oldest retire.
        proposals: candidate edits made per generation (before the race).
        episodes: episodes the race may run per generation (its budget; a candidate
            runs only on the problems where it decides otherwise than the incumbent).
        entrants: None: as many candidates enter the race as the budget pays for; a
            number: at most that many once the incumbent solves at least half of the
            screening problems. A species learns faster without the bound; the
            collaboration, whose gains are rare and small, with it
            (``CoevolutionConfig.collaboration_entrants``; docs/design.md §8.5).
        stages: successive-halving stages; survivors halve after each.
        first_runs: changed problems each candidate runs on in the first stage; the
            number doubles with every stage.
        finalists: candidates of the last stage confirmed on the confirmation pool.
        accept_z: a finalist is accepted when its paired gain on the confirmation pool
            exceeds this many standard errors.
        min_changed: ... and its result differs from the incumbent's on at least this
            many confirmation problems.
        penalty: in the race's entry order, a problem the incumbent solves where the
            candidate decides otherwise counts this much against the failed ones; None:
            the pool's failures per success, so that a change that touches problems at
            random scores 0 and the score counts the failed problems it touches beyond
            that.
        max_rules: no insertion beyond this many rules.
        tabu_generations: a finalist that was not accepted is not proposed again for
            this many generations while the incumbent stays (a retry would test it
            again on mostly the same problems).
        repairs: raced insertions narrowed toward the problems they helped
            (:mod:`zeigler.repair`) that race in the next generation; 0: none.
    """

    screen_problems: int = 1000
    confirm_problems: int = 2000
    start_problems: int | None = None
    fresh_problems: int = 60
    proposals: int = 300
    episodes: int = 2500
    entrants: int | None = None
    stages: int = 6
    first_runs: int = 8
    finalists: int = 3
    accept_z: float = 2.0
    min_changed: int = 5
    penalty: float | None = None
    max_rules: int = 256
    tabu_generations: int = 10
    repairs: int = 3

    def __post_init__(self) -> None:
        for name in ("screen_problems", "confirm_problems", "proposals", "episodes"):
            _check_int(name, getattr(self, name), 1)
        for name in ("stages", "first_runs", "finalists", "max_rules"):
            _check_int(name, getattr(self, name), 1)
        if self.entrants is not None:
            _check_int("entrants", self.entrants, 1)
        for name in ("fresh_problems", "min_changed", "tabu_generations", "repairs"):
            _check_int(name, getattr(self, name), 0)
        check_accept_z("accept_z", self.accept_z)
        p = self.penalty
        if p is not None and (isinstance(p, bool) or not isinstance(p, int | float) or not p >= 0):
            raise ZeiglerError(f"penalty must be a number >= 0 or null, not {p!r}")
        if self.start_problems is not None:
            _check_int("start_problems", self.start_problems, 2)

    def to_json(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_json(cls, d: object) -> RacingConfig:
        return _from_json(cls, d, "racing configuration")


def _from_json(cls: Any, d: object, what: str) -> Any:
    """``cls(**d)`` with missing keys at their defaults; unknown keys are errors."""
    if not isinstance(d, dict):
        raise ZeiglerError(f"{what} must be a JSON object, not {type(d).__name__}")
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(d) - known)
    if unknown:
        raise ZeiglerError(
            f"unknown {what} key(s): "
            + ", ".join(unknown)
            + " (known: "
            + ", ".join(sorted(known))
            + ")"
        )
    try:
        return cls(**d)
    except TypeError as e:  # pragma: no cover - guarded by the key check
        raise ZeiglerError(f"bad {what}: {e}") from e


#: Keys older run directories' configurations hold that no longer mean anything: an
#: episode's length is the simulator's (``SimConfig.max_step``).
RETIRED_KEYS = frozenset({"max_step"})


@dataclass(frozen=True, slots=True)
class ZeiglerConfig:
    """Parameters of one species' adaptive system.

    Defaults were chosen by measured learning curves (docs/fidelity.md, D7/D8).

    Attributes:
        model: ``"racing"`` (the default: the incumbent plus targeted edits, raced on
            shared problems, docs/design.md "Racing"; :attr:`racing` holds its
            parameters), or the dissertation's loop: ``"original"`` (fixed problem
            set, and-combination, action sequences) or ``"modified"`` (fresh problems
            each generation, one action per rule), dissertation 3.2 / 3.3.
        max_population: size of the first master set (MAX_POPULATION, docs/design.md §5).
        problem_space_size: initial and maximum M, the size of the problem space
            r_g selected from the master set (docs/design.md D8).
        p_best: P, best mode takes the M+P best-rated rules, reduced to M.
        p_random: P_c, experimental mode adds P_c random master rules.
        mutation: probability that a generated rule has its action replaced (0.25).
        crossover_pairs: pairs of r_g crossed each generation (two children each).
        and_combination: probability that a crossed pair is also and-combined
            (original model only).
        weeding_period: W, weed every W generations.
        weeding_k: K, the weeding bound is ``K / generation`` (docs/design.md D4/D6).
        incubation: generations a new rule is spared from weeding (docs/design.md D6).
        problems: training problems per generation (|P|).
        retest_problems: fresh problems a candidate best-so-far is re-tested on (D10).
        accept_z: a candidate replaces the best-so-far only if its paired re-test gain
            exceeds this many standard errors of the per-problem differences (0: any
            gain; D10, docs/fidelity.md "Coevolution: a tracker that slows beside the object").
        new_rule_strength: a new rule starts at strength 0 or its parent's (D7).
        max_conditions: most conditions of a random first-population rule.
        strength_from: what a rule's strength (conflict-resolution order) is the
            normalised value of: its ``rating`` (docs/design.md D7) or its ``utility``,
            credit per unit of utilization (docs/fidelity.md D7); ``incumbent``:
            the rules of the best-so-far set keep the strengths they ran with
            there (D10: the set that was accepted is the set that runs again),
            the others get their normalised utility scaled below the lowest of
            those.
        max_span: when > 0, a random rule's interval spans at most this many
            further domain values (0: between two uniform values).
        initial_space: the first problem space is the seed rules plus random
            first-population rules up to M (``"random"``) or the seed rules alone
            (``"seed"``; M then starts at the seed's size).
        best_mode: what best mode selects: the M+P best-rated rules reduced to M
            (``"rated"``, docs/design.md §5) or the best-so-far set's rules, topped up by
            rating when weeding took some (``"incumbent"``: best mode then tries the
            new rules against the accepted set; docs/fidelity.md "First population"; a
            coevolution sets it, zeigler.coevolve.COEVOLUTION_SEARCH).
    """

    model: Model = "racing"
    max_population: int = 1024
    problem_space_size: int = 32
    p_best: int = 8
    p_random: int = 16
    mutation: float = 0.25
    crossover_pairs: int = 4
    and_combination: float = 0.5
    weeding_period: int = 1
    weeding_k: float = 100.0
    incubation: int = 5
    problems: int = 60
    retest_problems: int = 100
    accept_z: float = 0.0
    new_rule_strength: NewRuleStrength = "parent"
    max_conditions: int = 3
    strength_from: StrengthFrom = "utility"
    max_span: int = 0
    initial_space: InitialSpace = "random"
    best_mode: BestMode = "rated"
    racing: RacingConfig = field(default_factory=RacingConfig)

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ZeiglerError(
                "model must be " + ", ".join(repr(m) for m in MODELS) + f", not {self.model!r}"
            )
        if not isinstance(self.racing, RacingConfig):
            raise ZeiglerError("racing must be a RacingConfig")
        if self.strength_from not in ("rating", "utility", "incumbent"):
            raise ZeiglerError(
                "strength_from must be 'rating', 'utility' or 'incumbent', "
                f"not {self.strength_from!r}"
            )
        if self.initial_space not in ("random", "seed"):
            raise ZeiglerError(
                f"initial_space must be 'random' or 'seed', not {self.initial_space!r}"
            )
        if self.best_mode not in ("rated", "incumbent"):
            raise ZeiglerError(f"best_mode must be 'rated' or 'incumbent', not {self.best_mode!r}")
        if self.new_rule_strength not in ("zero", "parent"):
            raise ZeiglerError(
                f"new_rule_strength must be 'zero' or 'parent', not {self.new_rule_strength!r}"
            )
        positive = ("max_population", "problem_space_size", "weeding_period", "problems")
        for name in positive:
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ZeiglerError(f"{name} must be a positive integer, not {value!r}")
        non_negative = (
            "p_best",
            "p_random",
            "crossover_pairs",
            "incubation",
            "retest_problems",
            "max_conditions",
            "max_span",
        )
        for name in non_negative:
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise ZeiglerError(f"{name} must be a non-negative integer, not {value!r}")
        check_accept_z("accept_z", self.accept_z)
        for name in ("mutation", "and_combination"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not 0.0 <= float(value) <= 1.0:
                raise ZeiglerError(f"{name} must be a probability in 0..1, not {value!r}")
        if self.problem_space_size > self.max_population:
            raise ZeiglerError(
                f"problem_space_size ({self.problem_space_size}) exceeds "
                f"max_population ({self.max_population})"
            )

    def replace(self, **changes: Any) -> ZeiglerConfig:
        """A copy with ``changes`` applied (validated)."""
        return dataclasses.replace(self, **changes)

    def to_json(self) -> dict[str, Any]:
        """The configuration as a JSON-able dict (every field; ``racing`` nested)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["racing"] = self.racing.to_json()
        return out

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> ZeiglerConfig:
        """Inverse of :meth:`to_json`; missing keys take defaults, unknown keys are errors."""
        if isinstance(d, dict):
            d = {k: v for k, v in d.items() if k not in RETIRED_KEYS}
            if "racing" in d:
                d = {**d, "racing": RacingConfig.from_json(d["racing"])}
        return _from_json(cls, d, "configuration")
