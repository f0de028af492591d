"""A rule set as a robot controller: the inference engine behind robotsim's BatchController.

:class:`RuleController` runs ``rulelang.inference.BatchInference`` on the
simulator's observations (columns in ``robot_schema`` sensor order) and keeps
the run's firing statistics for credit assignment (docs/design.md §3, §5).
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
        record: keep every state the controller acted in (:meth:`recorded_states`).
    """

    def __init__(
        self,
        rules: Sequence[Rule],
        r0: Sequence[Rule],
        schema: Schema,
        engine_config: EngineConfig | None = None,
        *,
        record: bool = False,
    ) -> None:
        self.schema = schema
        self.engine = Engine(rules, schema, r0=tuple(r0), config=engine_config)
        self.record = record
        self._run: BatchInference | None = None
        self._rows: list[np.ndarray] = []
        self._who: list[np.ndarray] = []
        self._steps = np.zeros(0, dtype=np.int64)

    def reset(self, streams: EpisodeStreams) -> None:
        """Start ``len(streams)`` episodes; episode i's covering and random-strategy draws
        come from ``streams[i]``, so its result does not depend on the batch."""
        self._run = BatchInference(self.engine, len(streams), streams)
        self._rows, self._who = [], []
        self._steps = np.zeros(len(streams), dtype=np.int64)

    def act(self, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        """(B, A) actions in ``schema.action_names`` order for (B, S) observations."""
        if self._run is None:
            raise RuntimeError("RuleController.act before reset")
        x = np.asarray(obs, dtype=np.int64)
        on = np.asarray(active, dtype=bool)
        self._steps += on
        if self.record:
            rows = np.flatnonzero(on)
            self._who.append(rows)
            self._rows.append(x[rows].astype(np.int32))
        return self._run.step(x, on)

    @property
    def steps(self) -> np.ndarray:
        """(B,) steps each episode acted in so far (its robot-steps)."""
        return self._steps.copy()

    def recorded_states(self) -> tuple[np.ndarray, ...]:
        """Per episode, the ``(steps, sensors)`` int32 states it acted in, in step order
        (``record=True``)."""
        if not self.record:
            raise RuntimeError("this controller does not record (RuleController(record=True))")
        n = self._steps.size
        if not self._rows:
            return tuple(np.zeros((0, len(self.schema.sensor_names)), np.int32) for _ in range(n))
        rows = np.concatenate(self._rows)
        who = np.concatenate(self._who)
        order = np.argsort(who, kind="stable")  # step order kept within an episode
        rows, who = rows[order], who[order]
        cut = np.searchsorted(who, np.arange(n + 1))
        return tuple(rows[cut[i] : cut[i + 1]] for i in range(n))

    @property
    def stats(self) -> InferenceStats:
        """Firing statistics of the current run (f_ip, tf_p, covering and R0 entries)."""
        if self._run is None:
            raise RuntimeError("RuleController.stats before reset")
        return self._run.stats
