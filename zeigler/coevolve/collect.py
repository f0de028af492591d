"""Representatives on the merge problems: each alone, for its fitness in the merge, and all
together, for the states they are merged on (docs/design.md §6)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from rulelang.ast import Rule
from zeigler.coevolve.joint import JointController
from zeigler.merge import Representative
from zeigler.task import EvalRequest, Task, evaluate_requests

__all__ = [
    "RobotStateCollector",
    "StateCollector",
    "alone_fitness",
    "alone_fitness_and_steps",
]


def alone_fitness(
    task: Task, rule_sets: Sequence[Sequence[Rule]], seeds: Sequence[np.random.SeedSequence]
) -> list[float]:
    """Each rule set's fitness in a merge (``CoevolutionConfig.fitness="combined"``): its
    mean payoff alone on ``seeds`` of ``task`` (R0 = the set itself), all in one batch."""
    return alone_fitness_and_steps(task, rule_sets, seeds)[0]


def alone_fitness_and_steps(
    task: Task, rule_sets: Sequence[Sequence[Rule]], seeds: Sequence[np.random.SeedSequence]
) -> tuple[list[float], int]:
    """:func:`alone_fitness` and the robot-steps it ran."""
    evs = evaluate_requests(
        [EvalRequest(task, tuple(rs), tuple(rs), tuple(seeds), covers=False) for rs in rule_sets]
    )
    steps = sum(int(ev.steps.sum()) for ev in evs if ev.steps is not None)
    return [float(np.mean(ev.payoff)) for ev in evs], steps


class StateCollector(Protocol):
    """Runs representatives together on combined-task problems and returns the states seen."""

    def collect(
        self, representatives: Sequence[Representative], seeds: Sequence[np.random.SeedSequence]
    ) -> list[dict[str, int]]:
        """Every state (sensor name -> reading) at which the joint controller acted."""
        ...


def _collect_job(
    job: tuple[str, Any, tuple[Representative, ...], tuple[np.random.SeedSequence, ...]],
) -> list[dict[str, int]]:
    """One state-collection job (:class:`RobotStateCollector`), picklable for the workers."""
    from robotsim.batch import run_episodes
    from robotsim.config import obs_names

    task, sim, reps, seeds = job
    ctl = JointController(reps, obs_names(sim), record=True)
    run_episodes(task, ctl, list(seeds), sim)
    return ctl.recorded_states()


class RobotStateCollector:
    """Collects merge states by running representatives together in the robot simulator.

    Args:
        sim_config: the simulator configuration (``robotsim.config.SimConfig``).
        task: the task the joint episodes run (``combined``).
        executor: runs the joint episodes as one job (``zeigler.parallel.map_batches``),
            so that with workers the main process never steps the simulator; None = in
            process. The states do not depend on it.
    """

    def __init__(
        self, sim_config: Any = None, task: str = "combined", executor: Any = None
    ) -> None:
        from robotsim.config import SimConfig

        self.sim_config = sim_config or SimConfig()
        self.task = task
        self.executor = executor

    def collect(
        self, representatives: Sequence[Representative], seeds: Sequence[np.random.SeedSequence]
    ) -> list[dict[str, int]]:
        """Every state the joint controller acted in, episode by episode in lockstep order."""
        job = (self.task, self.sim_config, tuple(representatives), tuple(seeds))
        if self.executor is None:
            return _collect_job(job)
        from zeigler.parallel import map_batches

        return map_batches(self.executor, _collect_job, [job])[0]
