"""The coevolution's own parameters (docs/design.md §6, §8.8) and the changes it makes to
every instance's :class:`zeigler.config.ZeiglerConfig`."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

from rulelang.errors import ZeiglerError
from zeigler.config import ZeiglerConfig, _from_json, check_accept_z

__all__ = [
    "COEVOLUTION_SEARCH",
    "CoevolutionConfig",
    "Fitness",
    "Remerge",
    "Strengths",
    "coevolution_zeigler_config",
]

#: ZeiglerConfig changes a coevolution makes for every instance (``zeigler evolve`` with two
#: or more seed files; :func:`coevolution_zeigler_config`): best mode searches around the
#: best-so-far set, which runs with the strengths it was accepted with. Held-out
#: collaboration success over 24 run seeds, 41.1% against 37.6% with design.md §5's best
#: mode (with an earlier track seed; with the current one, 56.2% both, run seeds 1-8);
#: one species alone keeps docs/design.md §5's (better from a weak seed; docs/fidelity.md,
#: "Coevolution: the track seed, and search around the incumbent").
COEVOLUTION_SEARCH: Mapping[str, str] = {"best_mode": "incumbent", "strength_from": "incumbent"}

Remerge = Literal["on-change", "every"]
Strengths = Literal["joint", "credit"]
Fitness = Literal["combined", "own"]


def coevolution_zeigler_config(base: ZeiglerConfig | None = None) -> ZeiglerConfig:
    """``base`` (default: the defaults) with :data:`COEVOLUTION_SEARCH` applied."""
    return (ZeiglerConfig() if base is None else base).replace(**COEVOLUTION_SEARCH)


@dataclass(frozen=True, slots=True)
class CoevolutionConfig:
    """Parameters of the coevolution itself (the species' are a :class:`ZeiglerConfig`).

    Attributes:
        merge_problems: combined-task episodes the representatives run together
            to collect the states they are merged on (100: the merged set then acts
            nearly as the representatives do together; held-out collaboration success
            61.3% against 56.2% with 10, docs/fidelity.md "Coevolution: a tracker that
            does not speed up into obstacles").
        feedback_weight: factor on the collaboration credit fed back to species rules.
        remerge: ``"on-change"`` (when a species' best-so-far changed) or ``"every"``
            generation.
        strengths: ``"joint"`` — merged rules get strengths that make the engine act
            as the representatives did together (:func:`zeigler.merge.joint_order`);
            ``"credit"`` — a merged rule's strength is its merge credit.
        reseed: a re-merge replaces the collaboration's next problem space by the
            fresh merged set (``True``), or only injects the merged rules it does
            not have yet, at most M, alongside the selected ones (``False``).
        fitness: a representative's fitness in the merge (which species decides
            contradicting settings, and the partial-merge credit): ``"combined"`` —
            its mean payoff alone on the merge problems of the combined task, the
            task the collaboration is for; ``"own"`` — its best-so-far CR / 100 on
            its own task.
        collaboration_scale: the collaboration's M, P and P_c are the species'
            (``ZeiglerConfig.problem_space_size``, ``p_best``, ``p_random``) times
            this factor, rounded, M capped at the population; ``1.0`` gives it the
            species' configuration. The merged set is two to three times the size
            of a representative; with the species' M its own selection keeps a
            third of it and its best-so-far stalls after the first merges (held-out
            measurements in docs/fidelity.md, "Coevolution: the measurements behind the
            collaboration's defaults").
        collaboration_budget: racing learner: the collaboration's race may run this many
            times the species' episodes a generation (``RacingConfig.episodes``): the
            collaboration is what the run is for, and it is already good, so its gains
            are small and its candidates must run on all their problems to be seen
            (docs/design.md §8.5).
        collaboration_entrants: racing learner: the collaboration's
            ``RacingConfig.entrants`` (the species race as many as their budget pays
            for): once it solves half of its problems, at most this many candidates
            enter its race, each run on all its changed problems (docs/design.md §8.5).
        collaboration_accept_z: the collaboration's ``ZeiglerConfig.accept_z``: a new
            collaboration set replaces the best-so-far only when its paired re-test
            gain is this many standard errors (2: held-out success over run seeds 1–8
            73.8% against 72.8% with 0 and no run below 72%, docs/fidelity.md
            "Coevolution: a tracker that slows beside the object").
        collaboration_confirm_z: racing learner: the collaboration's
            ``RacingConfig.accept_z``, the paired confirmation z a finalist must exceed
            to become its best-so-far (the species keep theirs). Its gains are small and
            its confirmations short of power, so it accepts at a lower z than the
            species (docs/design.md §8.6); None: the species' value.
    """

    merge_problems: int = 100
    feedback_weight: float = 1.0
    remerge: Remerge = "on-change"
    strengths: Strengths = "joint"
    reseed: bool = True
    fitness: Fitness = "combined"
    collaboration_scale: float = 3.0
    collaboration_budget: float = 8.0
    collaboration_entrants: int = 24
    collaboration_accept_z: float = 2.0
    collaboration_confirm_z: float | None = 0.5

    def __post_init__(self) -> None:
        if not isinstance(self.merge_problems, int) or self.merge_problems < 1:
            raise ZeiglerError(
                f"merge_problems must be a positive integer, not {self.merge_problems!r}"
            )
        if not isinstance(self.feedback_weight, int | float) or self.feedback_weight < 0:
            raise ZeiglerError(f"feedback_weight must be >= 0, not {self.feedback_weight!r}")
        if self.remerge not in ("on-change", "every"):
            raise ZeiglerError(f"remerge must be 'on-change' or 'every', not {self.remerge!r}")
        if self.strengths not in ("joint", "credit"):
            raise ZeiglerError(f"strengths must be 'joint' or 'credit', not {self.strengths!r}")
        if self.fitness not in ("combined", "own"):
            raise ZeiglerError(f"fitness must be 'combined' or 'own', not {self.fitness!r}")
        for name in ("collaboration_scale", "collaboration_budget"):
            scale = getattr(self, name)
            if isinstance(scale, bool) or not isinstance(scale, int | float) or not scale > 0:
                raise ZeiglerError(f"{name} must be > 0, not {scale!r}")
        check_accept_z("collaboration_accept_z", self.collaboration_accept_z)
        if self.collaboration_confirm_z is not None:
            check_accept_z("collaboration_confirm_z", self.collaboration_confirm_z)
        n = self.collaboration_entrants
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ZeiglerError(f"collaboration_entrants must be a positive integer, not {n!r}")
        if not isinstance(self.reseed, bool):
            raise ZeiglerError(f"reseed must be true or false, not {self.reseed!r}")

    def to_json(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def from_json(cls, d: object) -> CoevolutionConfig:
        """Inverse of :meth:`to_json`; missing keys take defaults, unknown keys are errors
        (``zeigler.config``'s loader). A saved configuration without
        ``collaboration_accept_z`` accepted any re-test gain: 0; one without
        ``collaboration_confirm_z`` confirmed with the species' z: None."""
        if isinstance(d, Mapping):
            d = {"collaboration_accept_z": 0.0, "collaboration_confirm_z": None, **d}
        loaded: CoevolutionConfig = _from_json(cls, d, "coevolution configuration")
        return loaded
