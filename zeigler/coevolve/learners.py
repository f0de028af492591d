"""The learners the coordinator drives (docs/design.md §6, §8.8): the protocol both
learners answer, the class a model names, and the rounds of one generation."""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from rulelang.ast import Rule, RuleSet
from zeigler.config import ZeiglerConfig
from zeigler.history import RuleHistory
from zeigler.master import MasterRuleSet
from zeigler.report import GenerationReport
from zeigler.task import EvalRequest, Evaluation, Task, evaluate_requests

__all__ = [
    "Learner",
    "Offerable",
    "ZeiglerFactory",
    "ZeiglerLoader",
    "learner_factory",
    "run_rounds",
]


@runtime_checkable
class Offerable(Protocol):
    """A learner that races a whole offered rule set (:meth:`zeigler.racing.Racer.offer`)."""

    master: MasterRuleSet

    def offer(self, rules: Sequence[Rule], label: str = "merge") -> tuple[int, ...]: ...


class Learner(Protocol):
    """What the coordinator drives: one species' (or the collaboration's) learner,
    :class:`zeigler.evolve.Zeigler` or :class:`zeigler.racing.Racer`."""

    name: str
    generation: int
    master: MasterRuleSet
    history: RuleHistory
    best: RuleSet
    best_cr: float

    @property
    def r0(self) -> tuple[Rule, ...]: ...

    def ask(self) -> list[EvalRequest]: ...
    def tell(self, evs: Sequence[Evaluation]) -> None: ...
    def end_generation(self) -> GenerationReport: ...
    def step(self) -> GenerationReport: ...
    def feedback(self, rule_ids: Sequence[int], credit: Sequence[float]) -> None: ...
    def best_rule_ids(self) -> tuple[int, ...]: ...
    def state_dict(self, *, fragments: bool = False) -> dict[str, Any]: ...


ZeiglerFactory = Callable[[str, RuleSet, Task, ZeiglerConfig, np.random.SeedSequence], Any]
ZeiglerLoader = Callable[[dict[str, Any], Task], Any]


def learner_factory(model: str) -> tuple[ZeiglerFactory, ZeiglerLoader]:
    """The learner class of a model: :class:`zeigler.racing.Racer` for ``racing``,
    :class:`zeigler.evolve.Zeigler` (the dissertation's loop) for the others; a saved
    state is loaded by the class its format names."""
    from zeigler.evolve import Zeigler
    from zeigler.racing import Racer

    def load(d: dict[str, Any], task: Task) -> Learner:
        from zeigler.racing import STATE_FORMAT as RACER

        if isinstance(d, dict) and d.get("format") == RACER:
            return Racer.from_state_dict(d, task)
        return Zeigler.from_state_dict(d, task)

    if model == "racing":
        return Racer, load
    return Zeigler, load


def run_rounds(instances: Sequence[Learner], *, concurrent: bool = False) -> None:
    """Run the open generation's rounds of every instance.

    By default each round's requests of all of them are evaluated in one
    :func:`evaluate_requests` call (one batch, cut into equal jobs for the workers). With
    ``concurrent`` every instance runs its own rounds on its own thread, so that one
    instance's proposals and bookkeeping (Python, under the GIL) overlap another's
    episodes (the compiled loop, without it); the tasks' executor should then be a thread
    pool (``make_executor(threads=True)``). The instances share nothing but the tasks and
    the world cache (thread-safe), and every problem depends only on its seed, so either
    way the results are those of running the instances one after the other.
    """
    if concurrent and len(instances) > 1:
        _run_concurrently(instances)
        return
    active = list(instances)
    while active:
        asks = [(z, z.ask()) for z in active]
        asks = [(z, reqs) for z, reqs in asks if reqs]
        if not asks:
            return
        flat = evaluate_requests([q for _, reqs in asks for q in reqs])
        k = 0
        for z, reqs in asks:
            z.tell(flat[k : k + len(reqs)])
            k += len(reqs)
        active = [z for z, _ in asks]


def _run_concurrently(instances: Sequence[Learner]) -> None:
    """Each instance's rounds on a thread of its own; once all have stopped, the error of
    the first instance (in order) that raised one is raised. The threads are daemons: an
    aborted run (a second Ctrl-C) exits without waiting for them, and nothing is saved
    from a generation that did not end."""
    errors: dict[int, BaseException] = {}

    def rounds(k: int, z: Learner) -> None:
        try:
            while reqs := z.ask():
                z.tell(evaluate_requests(reqs))
        except BaseException as exc:  # re-raised in the calling thread
            errors[k] = exc

    threads = [
        threading.Thread(target=rounds, args=(k, z), name=f"zeigler-{z.name}", daemon=True)
        for k, z in enumerate(instances)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        raise errors[min(errors)]
