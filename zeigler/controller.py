"""A rule set as a robot controller: the inference engine behind robotsim's BatchController.

:class:`RuleController` runs ``rulelang.inference.BatchInference`` on the
simulator's observations (columns in ``robot_schema`` sensor order) and keeps
the run's firing statistics for credit assignment (SPEC §3, §5).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from robotsim.streams import EpisodeStreams
from rulelang.ast import Rule
from rulelang.engine import Engine, EngineConfig
from rulelang.inference import BatchInference, InferenceStats
from rulelang.schema import Schema

__all__ = ["RuleController"]


class RuleController:
    """robotsim ``BatchController`` driven by a rule set (and R0 for frozen states).

    Args:
        rules: the problem space, in firing order (the engine sorts stably by strength).
        r0: the original starting rule set for the frozen-state subtask.
        schema: the robot schema; its sensor order is the observation column order.
        engine_config: conflict resolution, frozen policy, covering.
    """

    def __init__(
        self,
        rules: Sequence[Rule],
        r0: Sequence[Rule],
        schema: Schema,
        engine_config: EngineConfig | None = None,
    ) -> None:
        self.schema = schema
        self.engine = Engine(rules, schema, r0=tuple(r0), config=engine_config)
        self._run: BatchInference | None = None

    def reset(self, streams: EpisodeStreams) -> None:
        """Start ``len(streams)`` episodes; episode i's covering and random-strategy draws
        come from ``streams[i]``, so its result does not depend on the batch."""
        self._run = BatchInference(self.engine, len(streams), streams)

    def act(self, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        """(B, A) actions in ``schema.action_names`` order for (B, S) observations."""
        if self._run is None:
            raise RuntimeError("RuleController.act before reset")
        return self._run.step(np.asarray(obs, dtype=np.int64), np.asarray(active, dtype=bool))

    @property
    def stats(self) -> InferenceStats:
        """Firing statistics of the current run (f_ip, tf_p, covering and R0 entries)."""
        if self._run is None:
            raise RuntimeError("RuleController.stats before reset")
        return self._run.stats
