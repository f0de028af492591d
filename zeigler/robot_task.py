"""The robot tasks (avoid, track, combined) as a :class:`zeigler.task.Task` (SPEC §4, §5).

Problems are split into fixed batches of ``batch_size`` consecutive seeds; each
batch runs in lock-step with its own :class:`~zeigler.controller.RuleController`
(covering rules made in a batch join that batch's rule set), so results depend
only on the seeds and the batch size, never on the executor or worker count.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np

from robotsim.batch import run_episodes
from robotsim.config import SimConfig
from rulelang.ast import Rule
from rulelang.engine import CoverConfig, EngineConfig
from rulelang.schema import Schema
from zeigler.controller import RuleController
from zeigler.robot_schema import robot_schema
from zeigler.task import Evaluation

__all__ = ["RobotTask", "default_engine_config"]

#: Internal sensors covering never conditions on (a rule on ``time`` would fire once).
INTERNAL_SENSORS = ("last_turn", "time", "steps")


def default_engine_config(task: str, sim: SimConfig | None = None, window: int = 2) -> EngineConfig:
    """Engine defaults for a task: covering ignores internal sensors and, for ``avoid``
    (``track``), the object sensors (the sonars), which that species cannot use."""
    c = sim or SimConfig()
    sonar = tuple(f"asonar_{i}" for i in range(1, c.no_of_sensors + 1))
    objs = tuple(f"o_s_{i}" for i in range(1, c.no_of_object_sensors + 1))
    exclude: tuple[str, ...] = INTERNAL_SENSORS
    if task == "avoid":
        exclude += objs
    elif task == "track":
        exclude += sonar
    return EngineConfig(cover=CoverConfig(window=window, exclude=exclude))


@dataclass(frozen=True, slots=True)
class _BatchResult:
    payoff: np.ndarray
    success: np.ndarray
    set_firings: np.ndarray  # (b, n)
    covers: tuple[Rule, ...]
    cover_firings: np.ndarray  # (b, k)
    total: np.ndarray
    r0_fired: tuple[int, ...]


def _run_batch(
    job: tuple[
        str,
        SimConfig,
        EngineConfig,
        Schema,
        tuple[Rule, ...],
        tuple[Rule, ...],
        tuple[np.random.SeedSequence, ...],
    ],
) -> _BatchResult:
    task, sim, engine_config, schema, rules, r0, seeds = job
    ctl = RuleController(rules, r0, schema, engine_config)
    res = run_episodes(task, ctl, list(seeds), sim)
    st = ctl.stats
    n = len(rules)
    cover_idx = [i for i, o in enumerate(st.origin) if o == "cover"]
    r0_fired = []
    for i, o in enumerate(st.origin):
        if o == "r0":
            r0_fired.append(r0.index(st.rules[i]))
    return _BatchResult(
        np.asarray(res.payoff, dtype=np.float64),
        np.asarray(res.success, dtype=bool),
        st.firings[:, :n],
        tuple(st.rules[i] for i in cover_idx),
        st.firings[:, cover_idx],
        st.total,
        tuple(r0_fired),
    )


class RobotTask:
    """A robotsim task evaluated with a rule set (implements :class:`zeigler.task.Task`).

    Args:
        name: ``avoid``, ``track`` or ``combined``.
        sim_config: the simulator configuration (default: calibrated defaults).
        engine_config: engine configuration (default: :func:`default_engine_config`).
        executor: runs the batches (``zeigler.parallel.map_batches``); None = in process.
        batch_size: problems per batch (fixed, so results do not depend on the workers).
    """

    def __init__(
        self,
        name: str,
        sim_config: SimConfig | None = None,
        engine_config: EngineConfig | None = None,
        executor: Executor | None = None,
        batch_size: int = 50,
    ) -> None:
        if name not in ("avoid", "track", "combined"):
            raise ValueError(f"unknown robot task {name!r}")
        if batch_size < 1:
            raise ValueError("batch_size must be >= 1")
        self.name = name
        self.sim_config = sim_config or SimConfig()
        self.engine_config = engine_config or default_engine_config(name, self.sim_config)
        self.executor = executor
        self.batch_size = batch_size
        self.schema = robot_schema(self.sim_config)

    def evaluate(
        self,
        rules: Sequence[Rule],
        r0: Sequence[Rule],
        seeds: Sequence[np.random.SeedSequence],
    ) -> Evaluation:
        """Run ``rules`` on one episode per seed (SPEC §4); f_ip, tf_p from the engine."""
        rules_t, r0_t = tuple(rules), tuple(r0)
        jobs = [
            (
                self.name,
                self.sim_config,
                self.engine_config,
                self.schema,
                rules_t,
                r0_t,
                tuple(seeds[lo : lo + self.batch_size]),
            )
            for lo in range(0, len(seeds), self.batch_size)
        ]
        if self.executor is None:
            parts = [_run_batch(j) for j in jobs]
        else:
            from zeigler.parallel import map_batches

            parts = map_batches(self.executor, _run_batch, jobs)
        return _merge(parts, len(rules_t))


def _merge(parts: Sequence[_BatchResult], n: int) -> Evaluation:
    """Join batch results: set columns first, then each batch's covering rules in batch order."""
    p = sum(len(b.payoff) for b in parts)
    k = sum(len(b.covers) for b in parts)
    firings = np.zeros((p, n + k), dtype=np.int64)
    row, col = 0, n
    covers: list[Rule] = []
    r0_fired: list[int] = []
    for b in parts:
        m = len(b.payoff)
        firings[row : row + m, :n] = b.set_firings
        firings[row : row + m, col : col + len(b.covers)] = b.cover_firings
        covers.extend(b.covers)
        for i in b.r0_fired:
            if i not in r0_fired:
                r0_fired.append(i)
        row += m
        col += len(b.covers)
    return Evaluation(
        payoff=np.concatenate([b.payoff for b in parts]) if parts else np.zeros(0),
        firings=firings,
        total=np.concatenate([b.total for b in parts]) if parts else np.zeros(0, np.int64),
        new_rules=tuple(covers),
        reintroduced=tuple(r0_fired),
        success=np.concatenate([b.success for b in parts]) if parts else np.zeros(0, bool),
    )
