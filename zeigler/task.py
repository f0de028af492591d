"""What a species is evaluated on: the Task protocol, its Evaluation, and a small toy task.

A task runs one rule set (plus the original starting set R0 for frozen states,
docs/design.md §3) on a list of problems, each fully determined by its own
``SeedSequence``, and reports payoffs and per-rule firing counts (f_ip, tf_p).
:class:`PursuitTask` is a tiny 1-D task with a known optimal rule set; it
exercises the adaptive system quickly in tests without the robot simulator.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from rulelang.ast import Action, Condition, Rule, Setting
from rulelang.schema import Domain, Schema, Variable

__all__ = [
    "EvalRequest",
    "Evaluation",
    "PursuitTask",
    "Task",
    "episode_payoff",
    "evaluate_requests",
    "pursuit_schema",
]


@dataclass(frozen=True, slots=True)
class Evaluation:
    """One rule set on P problems.

    Attributes:
        payoff: (P,) payoff per problem in 0..1 (docs/design.md §4).
        firings: (P, n_rules) f_ip, n_rules = len(rules) + len(new_rules).
        total: (P,) tf_p, every firing during the problem (R0's included).
        new_rules: covering rules (strength 0) created during the run, in order.
        reintroduced: indices into r0 of R0 rules that fired in frozen states.
        success: (P,) bool, optional success flags (None when the task has none).
        steps: (P,) steps each problem ran (its robot-steps), None when not counted.
        states: per problem, the ``(steps, sensors)`` states the rule set acted in, in
            step order and schema sensor order (requests with ``record=True``; else None).
    """

    payoff: np.ndarray
    firings: np.ndarray
    total: np.ndarray
    new_rules: tuple[Rule, ...] = ()
    reintroduced: tuple[int, ...] = ()
    success: np.ndarray | None = None
    steps: np.ndarray | None = None
    states: tuple[np.ndarray, ...] | None = None

    @property
    def credit(self) -> np.ndarray:
        """C_p = 100 * payoff (docs/design.md D4)."""
        return 100.0 * np.asarray(self.payoff, dtype=np.float64)


@runtime_checkable
class Task(Protocol):
    """A problem generator and evaluator for one species (docs/design.md §5 step 1)."""

    name: str
    schema: Schema

    def evaluate(
        self,
        rules: Sequence[Rule],
        r0: Sequence[Rule],
        seeds: Sequence[np.random.SeedSequence],
        *,
        record: bool = False,
    ) -> Evaluation:
        """Run ``rules`` on one problem per seed; results depend only on the seeds.
        With ``record`` the evaluation carries the states acted in (``Evaluation.states``)."""
        ...


@dataclass(frozen=True, slots=True)
class EvalRequest:
    """One evaluation to run: ``task.evaluate(rules, r0, seeds, record=record)``."""

    task: Task
    rules: tuple[Rule, ...]
    r0: tuple[Rule, ...]
    seeds: tuple[np.random.SeedSequence, ...]
    record: bool = False


def evaluate_requests(requests: Sequence[EvalRequest]) -> list[Evaluation]:
    """Run every request; the result list is in request order.

    A task with a ``batch_key`` attribute and an ``evaluate_batch(requests)``
    method runs all requests whose tasks share that key together (e.g. the robot
    tasks of one generation in one lock-step simulator batch); any
    other task evaluates its requests one by one. Since every problem's result
    depends only on its seed, this gives the same evaluations as one by one.
    """
    out: list[Evaluation | None] = [None] * len(requests)
    groups: dict[object, list[int]] = {}
    for i, r in enumerate(requests):
        key = getattr(r.task, "batch_key", None)
        groups.setdefault(("single", i) if key is None else key, []).append(i)
    for idx in groups.values():
        task = requests[idx[0]].task
        batch = getattr(task, "evaluate_batch", None)
        if batch is not None and getattr(task, "batch_key", None) is not None:
            evs = batch([requests[i] for i in idx])
        else:
            # ``record`` is passed only when asked for: tasks that never record need not
            # know the keyword
            evs = [
                task.evaluate(r.rules, r.r0, r.seeds, record=True)
                if r.record
                else task.evaluate(r.rules, r.r0, r.seeds)
                for r in (requests[i] for i in idx)
            ]
        for i, ev in zip(idx, evs, strict=True):
            out[i] = ev
    return [ev for ev in out if ev is not None]


def episode_payoff(success: bool, steps: int, max_step: int) -> float:
    """1.0 on success, else 0.5 * n / (MAX_STEP - 1) (docs/design.md §4)."""
    return 1.0 if success else 0.5 * steps / (max_step - 1)


def pursuit_schema() -> Schema:
    """Sensors ``offset`` (-2..2) and ``noise`` (0..3, irrelevant); action ``move`` (-1, 0, 1)."""
    return Schema(
        (Variable("offset", Domain(-2, 2, 1)), Variable("noise", Domain(0, 3, 1))),
        (Variable("move", Domain(-1, 1, 1)),),
    )


class PursuitTask:
    """Keep within 2 cells of a target that drifts by -1, 0 or +1 each step.

    The state is the target's offset (-2..2) and an irrelevant noise reading.
    The optimal rules move towards the target (``move = sign(offset)``) and never
    fail; a random rule set fails within a few steps. Rules fire by strength
    (highest first, ties by list order); a frozen state first tries R0, then
    covers with a random matching rule of strength 0 that joins the rule list
    for the rest of that problem (as the robot tasks' covering rules do, so that
    a problem's result depends on its seed alone). An action sequence is performed one step at a
    time (original model).
    """

    name = "pursuit"

    def __init__(self, max_step: int = 20) -> None:
        if max_step < 2:
            raise ValueError("max_step must be >= 2")
        self.max_step = max_step
        self.schema = pursuit_schema()

    def optimal_rules(self) -> tuple[Rule, ...]:
        """The hand-written solution: move towards the target."""

        def rule(lo: int, hi: int, move: int) -> Rule:
            return Rule((Condition("offset", lo, hi),), (Action((Setting("move", move),)),))

        return (rule(-2, -1, -1), rule(0, 0, 0), rule(1, 2, 1))

    def evaluate(
        self,
        rules: Sequence[Rule],
        r0: Sequence[Rule],
        seeds: Sequence[np.random.SeedSequence],
        *,
        record: bool = False,
    ) -> Evaluation:
        order = sorted(range(len(rules)), key=lambda i: -rules[i].strength)
        r0_order = sorted(range(len(r0)), key=lambda i: -r0[i].strength)
        all_rules: list[Rule] = list(rules)
        new_rules: list[Rule] = []
        reintroduced: list[int] = []
        counts: list[dict[int, int]] = []
        totals, payoffs, successes = [], [], []
        names = self.schema.sensor_names
        states: list[np.ndarray] = []
        steps_run: list[int] = []
        for seed in seeds:
            rng = np.random.Generator(np.random.PCG64(seed))
            order = order[: len(rules)]  # a problem's covering rules serve it alone
            fired: dict[int, int] = {}
            total = 0
            offset = int(rng.integers(-2, 3))
            queue: list[Action] = []
            steps = 0
            ok = True
            seen: list[list[int]] = []
            for _ in range(self.max_step):
                state = {"offset": offset, "noise": int(rng.integers(0, 4))}
                seen.append([state[n] for n in names])
                if not queue:
                    winner = next((i for i in order if all_rules[i].matches(state)), None)
                    if winner is None:
                        k = next((i for i in r0_order if r0[i].matches(state)), None)
                        if k is not None:
                            if k not in reintroduced:
                                reintroduced.append(k)
                            queue = list(r0[k].actions)
                        else:
                            cover = self._cover(state, rng)
                            new_rules.append(cover)
                            all_rules.append(cover)
                            winner = len(all_rules) - 1
                            order.append(winner)
                    if winner is not None:
                        fired[winner] = fired.get(winner, 0) + 1
                        queue = list(all_rules[winner].actions)
                    total += 1
                move = queue.pop(0).as_dict().get("move", 0)
                offset = offset - move + int(rng.integers(-1, 2))
                if abs(offset) > 2:
                    ok = False
                    break
                steps += 1
            counts.append(fired)
            states.append(np.array(seen, dtype=np.int32).reshape(len(seen), len(names)))
            steps_run.append(len(seen))
            totals.append(total)
            payoffs.append(episode_payoff(ok, steps, self.max_step))
            successes.append(ok)
        firings = np.zeros((len(seeds), len(all_rules)), dtype=np.int64)
        for p, fired in enumerate(counts):
            for i, f in fired.items():
                firings[p, i] = f
        return Evaluation(
            np.array(payoffs, dtype=np.float64),
            firings,
            np.array(totals, dtype=np.int64),
            tuple(new_rules),
            tuple(reintroduced),
            np.array(successes, dtype=bool),
            np.array(steps_run, dtype=np.int64),
            tuple(states) if record else None,
        )

    def _cover(self, state: dict[str, int], rng: np.random.Generator) -> Rule:
        """A random rule whose condition matches ``state`` (covering, section 4.2.2)."""
        names = list(self.schema.sensor_names)
        k = int(rng.integers(1, len(names) + 1))
        chosen = sorted(int(x) for x in rng.choice(len(names), size=k, replace=False))
        conds = []
        for j in chosen:
            var = self.schema.sensors[j]
            values = var.domain.values
            v = state[var.name]
            idx = values.index(v)
            lo = int(rng.integers(0, idx + 1))
            hi = int(rng.integers(idx, len(values)))
            conds.append(Condition(var.name, values[lo], values[hi]))
        move = int(rng.integers(-1, 2))
        return Rule(tuple(conds), (Action((Setting("move", move),)),), 0.0)
