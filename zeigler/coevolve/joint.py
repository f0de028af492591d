"""Several rule sets driving one robot together (docs/design.md §6): the controller the
merge states are collected with and ``zeigler run`` runs a collaboration of files with."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from robotsim.streams import EpisodeStreams
from zeigler.merge import Representative, acting_rules, fold_rules

__all__ = ["JointController"]


class JointController:
    """A robot controller (``reset``/``act``) for several rule sets acting together.

    At each step every rule set's firing rule is found (highest strength, ties by
    order); the acting rule is their left-folded merge (:mod:`zeigler.merge`), and
    its first action is performed (an action sequence is not continued over later
    steps). Where no rule set fires the robot holds its course (no change).
    With ``record=True`` every active observation row is kept in :attr:`states`.
    """

    def __init__(
        self,
        representatives: Sequence[Representative],
        sensors: Sequence[str],
        actions: Sequence[str] = ("change_in_speed", "change_in_angle"),
        *,
        record: bool = False,
    ) -> None:
        self.representatives = tuple(representatives)
        self.sensors = tuple(sensors)
        self.action_names = tuple(actions)
        self.record = record
        self.states: list[np.ndarray] = []
        self.silent = 0
        self._cache: dict[tuple[int, ...], np.ndarray | None] = {}

    def reset(self, streams: EpisodeStreams) -> None:
        """Nothing to reset (the controller is stateless between steps)."""

    def _action(self, idx: tuple[int, ...]) -> np.ndarray | None:
        if idx not in self._cache:
            merged = fold_rules(self.representatives, idx)
            if merged is None:
                self._cache[idx] = None
            else:
                first = merged.rule.actions[0].as_dict() if merged.rule.actions else {}
                self._cache[idx] = np.array(
                    [first.get(a, 0) for a in self.action_names], dtype=np.int64
                )
        return self._cache[idx]

    def act(self, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        """The merged actions for a batch of observations (rows in sensor order)."""
        obs = np.asarray(obs)
        out = np.zeros((obs.shape[0], len(self.action_names)), dtype=np.int64)
        rows = np.flatnonzero(np.asarray(active, dtype=bool))
        if rows.size == 0:
            return out
        sub = obs[rows][:, : len(self.sensors)]
        fired = np.stack(
            [acting_rules(r.rules, sub, self.sensors) for r in self.representatives], axis=1
        )
        for k, row in enumerate(rows):
            a = self._action(tuple(int(i) for i in fired[k]))
            if a is None:
                self.silent += 1
            else:
                out[row] = a
        if self.record:
            self.states.append(sub.copy())
        return out

    def recorded_states(self) -> list[dict[str, int]]:
        """The recorded observation rows as sensor-name dicts, in the order seen."""
        if not self.states:
            return []
        allrows = np.concatenate(self.states, axis=0)
        return [dict(zip(self.sensors, (int(v) for v in row), strict=True)) for row in allrows]
