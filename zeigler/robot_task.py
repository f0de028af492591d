"""The robot tasks (avoid, track, combined) as a :class:`zeigler.task.Task` (docs/design.md §4, §5).

Every problem's result depends only on its seed: the simulator draws an episode's
world, noise and controller stream from its own seed, and a covering rule serves
only the episode that made it (``rulelang.inference``). So the problems of many
evaluations — the species', their re-tests, of different tasks — can be stepped
together in one lock-step batch (:meth:`RobotTask.evaluate_batch`), and
that batch can be cut into as many equal jobs as there are workers, without
changing any result.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np

from robotsim.batch import run_episodes
from robotsim.config import SimConfig
from robotsim.controllers import BatchController, GroupedController
from robotsim.observation import observation_layout
from robotsim.tasks import TASKS
from rulelang.ast import Rule
from rulelang.engine import CoverConfig, EngineConfig
from rulelang.schema import Schema
from zeigler.controller import RuleController
from zeigler.episodes import GroupResult, run_groups
from zeigler.robot_schema import robot_schema
from zeigler.task import EvalRequest, Evaluation

__all__ = ["RobotTask", "default_engine_config", "split_evenly"]


def default_engine_config(task: str, sim: SimConfig | None = None, window: int = 2) -> EngineConfig:
    """Engine defaults for a task: covering ignores the internal sensors (a rule on
    ``time`` would fire once; ``robotsim.observation``) and, for ``avoid`` (``track``),
    the object sensors (the sonars), which that species cannot use."""
    layout = observation_layout(sim or SimConfig())
    exclude = layout.internal_names
    if task == "avoid":
        exclude += layout.object_names
    elif task == "track":
        exclude += layout.sonar_names
    return EngineConfig(cover=CoverConfig(window=window, exclude=exclude))


#: Default most problems in one simulator batch: a racing generation's ~14,000
#: combined-task episodes in one batch peak near 1 GB; in batches of this size the
#: default run stays near 0.5 GB at the same speed (docs/scaling.md).
BATCH_SIZE = 4096


@dataclass(frozen=True, slots=True)
class _Group:
    """Some consecutive problems of one request, as shipped in a job."""

    task: str
    engine_config: EngineConfig
    rules: tuple[Rule, ...]
    r0: tuple[Rule, ...]
    seeds: tuple[np.random.SeedSequence, ...]
    record: bool = False


def _run_job(job: tuple[SimConfig, Schema, tuple[_Group, ...]]) -> tuple[GroupResult, ...]:
    """Step every group's problems together in one lock-step batch (one worker's job): in
    the compiled loop (``zeigler.episodes``) when it applies, else with one
    :class:`RuleController` per group (the reference; the same results)."""
    sim, schema, groups = job
    fast = run_groups(sim, schema, groups)
    if fast is not None:
        return fast
    return _run_job_reference(sim, schema, groups)


def _run_job_reference(
    sim: SimConfig, schema: Schema, groups: Sequence[_Group]
) -> tuple[GroupResult, ...]:
    """:func:`_run_job` by ``robotsim.run_episodes`` with a ``RuleController`` per group."""
    ctls = [RuleController(g.rules, g.r0, schema, g.engine_config, record=g.record) for g in groups]
    sizes = [len(g.seeds) for g in groups]
    ctl: BatchController = ctls[0] if len(ctls) == 1 else GroupedController(ctls, sizes)
    res = run_episodes(
        [g.task for g in groups for _ in g.seeds], ctl, [s for g in groups for s in g.seeds], sim
    )
    out = []
    lo = 0
    for g, c in zip(groups, ctls, strict=True):
        hi = lo + len(g.seeds)
        st = c.stats
        n = len(g.rules)
        covers = sorted(
            (i for i, o in enumerate(st.origin) if o == "cover"), key=lambda i: (st.episode[i], i)
        )
        r0_fired = sorted({g.r0.index(st.rules[i]) for i, o in enumerate(st.origin) if o == "r0"})
        out.append(
            GroupResult(
                np.asarray(res.payoff[lo:hi], dtype=np.float64),
                np.asarray(res.success[lo:hi], dtype=bool),
                st.set_firings()[:, :n],
                tuple(st.rules[i] for i in covers),
                np.array([st.episode[i] for i in covers], dtype=np.int64),
                np.array([st.cover_count[i] for i in covers], dtype=np.int64),
                st.total,
                tuple(r0_fired),
                c.steps,
                c.recorded_states() if g.record else None,
            )
        )
        lo = hi
    return tuple(out)


def split_evenly(n_items: int, n_parts: int) -> list[range]:
    """``range(n_items)`` cut into ``n_parts`` consecutive ranges whose sizes differ by <= 1."""
    n_parts = max(1, min(n_parts, n_items)) if n_items else 1
    q, r = divmod(n_items, n_parts)
    out, lo = [], 0
    for k in range(n_parts):
        hi = lo + q + (1 if k < r else 0)
        out.append(range(lo, hi))
        lo = hi
    return out


class RobotTask:
    """A robotsim task evaluated with a rule set (implements :class:`zeigler.task.Task`).

    Args:
        name: ``avoid``, ``track`` or ``combined``.
        sim_config: the simulator configuration (default: calibrated defaults).
        engine_config: engine configuration (default: :func:`default_engine_config`).
        executor: runs the jobs (``zeigler.parallel.map_batches``); None = in process.
        jobs: jobs an evaluation (or a joint batch) is cut into; default: the
            executor's ``n_workers`` (1 in process). Results do not depend on it.
        batch_size: at most this many problems in one job: a bound on memory (a
            simulator batch holds every episode's world and state at once), not on
            results, which do not depend on it; None = no bound.
    """

    def __init__(
        self,
        name: str,
        sim_config: SimConfig | None = None,
        engine_config: EngineConfig | None = None,
        executor: Executor | None = None,
        batch_size: int | None = BATCH_SIZE,
        jobs: int | None = None,
    ) -> None:
        if name not in TASKS:
            raise ValueError(f"unknown robot task {name!r}")
        if batch_size is not None and batch_size < 1:
            raise ValueError("batch_size must be >= 1")
        if jobs is not None and jobs < 1:
            raise ValueError("jobs must be >= 1")
        self.name = name
        self.sim_config = sim_config or SimConfig()
        self.engine_config = engine_config or default_engine_config(name, self.sim_config)
        self.executor = executor
        self.batch_size = batch_size
        self.jobs = jobs if jobs is not None else int(getattr(executor, "n_workers", 1) or 1)
        self.schema = robot_schema(self.sim_config)

    @property
    def condition_sensors(self) -> tuple[str, ...]:
        """Sensors the racing learner's operators may condition on: all but the clocks
        (``time``, ``steps``), and on ``avoid`` the object sensors, which that task
        ignores."""
        layout = observation_layout(self.sim_config)
        skip = set(layout.clock_names)
        if self.name == "avoid":
            skip |= set(layout.object_names)
        return tuple(s for s in self.schema.sensor_names if s not in skip)

    @property
    def memory_sensors(self) -> dict[str, str]:
        """Sensors that remember a control variable: ``last_turn`` is the last
        ``change_in_angle`` (the racing learner's ``hold`` operator)."""
        return observation_layout(self.sim_config).memory

    @property
    def batch_key(self) -> object:
        """Robot tasks with the same simulator and executor are evaluated together."""
        return ("robot", self.sim_config, id(self.executor), self.jobs, self.batch_size)

    def evaluate(
        self,
        rules: Sequence[Rule],
        r0: Sequence[Rule],
        seeds: Sequence[np.random.SeedSequence],
        *,
        record: bool = False,
    ) -> Evaluation:
        """Run ``rules`` on one episode per seed (docs/design.md §4); f_ip, tf_p from the engine."""
        req = EvalRequest(self, tuple(rules), tuple(r0), tuple(seeds), record)
        return self.evaluate_batch([req])[0]

    def evaluate_batch(self, requests: Sequence[EvalRequest]) -> list[Evaluation]:
        """Evaluate requests of robot tasks sharing this one's ``batch_key`` in one batch.

        All their problems are laid end to end and cut into ``jobs`` near-equal
        consecutive jobs (more if ``batch_size`` bounds a job); each job is one
        lock-step simulator batch with a rule controller per request.
        """
        owners: list[tuple[int, int]] = []  # (request, problem) per problem, in order
        for k, r in enumerate(requests):
            if not isinstance(r.task, RobotTask) or r.task.batch_key != self.batch_key:
                raise ValueError("evaluate_batch takes requests of tasks with this batch_key")
            owners.extend((k, p) for p in range(len(r.seeds)))
        n_jobs = self.jobs
        if self.batch_size is not None:
            n_jobs = max(n_jobs, -(-len(owners) // self.batch_size))
        jobs = []
        job_owner: list[list[int]] = []  # the request of each group of each job
        for part in split_evenly(len(owners), n_jobs):
            groups, who = [], []
            lo = part.start
            while lo < part.stop:
                k, p = owners[lo]
                r = requests[k]
                task = r.task
                assert isinstance(task, RobotTask)
                take = min(part.stop - lo, len(r.seeds) - p)
                groups.append(
                    _Group(
                        task.name,
                        task.engine_config,
                        r.rules,
                        r.r0,
                        r.seeds[p : p + take],
                        r.record,
                    )
                )
                who.append(k)
                lo += take
            if groups:
                jobs.append((self.sim_config, self.schema, tuple(groups)))
                job_owner.append(who)
        if self.executor is None:
            results = [_run_job(j) for j in jobs]
        else:
            from zeigler.parallel import map_batches

            results = map_batches(self.executor, _run_job, jobs)
        pieces: list[list[GroupResult]] = [[] for _ in requests]
        for who, res in zip(job_owner, results, strict=True):
            for k, gr in zip(who, res, strict=True):
                pieces[k].append(gr)
        return [_merge(pieces[k], len(r.rules), r.record, r.covers) for k, r in enumerate(requests)]


def _merge(
    parts: Sequence[GroupResult], n: int, record: bool, with_covers: bool = True
) -> Evaluation:
    """Join a request's pieces (in problem order): set columns first, then the covering
    rules in (episode, creation) order, whatever the jobs were (none without
    ``with_covers``, ``EvalRequest.covers``)."""
    p = sum(len(b.payoff) for b in parts)
    k = sum(len(b.covers) for b in parts) if with_covers else 0
    firings = np.zeros((p, n + k), dtype=np.int64)
    row, col = 0, n
    covers: list[Rule] = []
    r0_fired: list[int] = []
    for b in parts:
        m = len(b.payoff)
        firings[row : row + m, :n] = b.set_firings
        if with_covers:
            kb = len(b.covers)
            firings[row + b.cover_episode, col + np.arange(kb)] = b.cover_count
            covers.extend(b.covers)
            col += kb
        r0_fired.extend(i for i in b.r0_fired if i not in r0_fired)
        row += m
    states: tuple[np.ndarray, ...] | None = None
    if record:
        states = tuple(x for b in parts for x in (b.states or ()))
    return Evaluation(
        payoff=np.concatenate([b.payoff for b in parts]) if parts else np.zeros(0),
        firings=firings,
        total=np.concatenate([b.total for b in parts]) if parts else np.zeros(0, np.int64),
        new_rules=tuple(covers),
        reintroduced=tuple(sorted(r0_fired)),
        success=np.concatenate([b.success for b in parts]) if parts else np.zeros(0, bool),
        steps=np.concatenate([b.steps for b in parts]) if parts else np.zeros(0, np.int64),
        states=states,
    )
