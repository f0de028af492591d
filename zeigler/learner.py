"""What both learners of a species hold alike (:class:`zeigler.evolve.Zeigler`, the
dissertation's loop, and :class:`zeigler.racing.Racer`; docs/design.md §5, §6).

A coordinator and the run directory read these parts of either learner, and each
learner's saved state begins with them, in one order.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from rulelang.ast import RuleSet
from zeigler.config import ZeiglerConfig
from zeigler.generators import SeedKey, generator_from_json, generator_to_json
from zeigler.history import RuleHistory
from zeigler.master import MasterRuleSet, rule_set_from_json
from zeigler.task import Task

__all__ = ["SpeciesLearner"]


class SpeciesLearner:
    """One species' (or the collaboration's) learner: its name, seed rule set, task and
    configuration, the key its seed sequences derive from, the generator of its own
    choices, its count of completed generations, master rule set and history.

    A new learner sets these, then its own state in :meth:`_start`. Subclasses name
    the spawn key of their generator (``_RNG_KEY``, below the learner's key).
    """

    _RNG_KEY: ClassVar[tuple[int, ...]]

    def __init__(
        self,
        name: str,
        seed: RuleSet,
        task: Task,
        config: ZeiglerConfig,
        seed_seq: np.random.SeedSequence,
    ) -> None:
        self.name = name
        self.seed = seed
        self.task = task
        self.config = config
        self._key = SeedKey.of(seed_seq)
        self.rng = np.random.Generator(np.random.PCG64(self._derive(*self._RNG_KEY)))
        self.generation = 0
        self.master = MasterRuleSet()
        self.history = RuleHistory()
        self._start()

    def _derive(self, *key: int) -> np.random.SeedSequence:
        """The seed sequence at ``key`` below the learner's own."""
        return self._key.derive(*key)

    def _start(self) -> None:
        """Set the learner's own state at the start of a run."""
        raise NotImplementedError

    def _state_head(self, state_format: str, seed: object) -> dict[str, Any]:
        """The first entries of a saved state: its format, these parts (``seed``: the seed
        rule set as JSON) and the generator's state."""
        return {
            "format": state_format,
            "name": self.name,
            "config": self.config.to_json(),
            "seed": seed,
            **self._key.to_json(),
            "rng": generator_to_json(self.rng),
            "generation": self.generation,
        }

    def _load_head(self, d: dict[str, Any], task: Task) -> None:
        """Set what :meth:`_state_head` saved, for ``task``.

        Raises:
            KeyError, TypeError, ValueError: a part is missing or malformed.
        """
        self.name = str(d["name"])
        self.config = ZeiglerConfig.from_json(d["config"])
        self.seed = rule_set_from_json(d["seed"])
        self.task = task
        self._key = SeedKey.from_json(d)
        self.rng = generator_from_json(d["rng"])
        self.generation = int(d["generation"])
