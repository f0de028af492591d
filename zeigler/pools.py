"""Problem pools: problems with the incumbent's recorded episodes (docs/design.md, "Racing").

A pool keeps, for each of its problems, the incumbent's credit C_p (docs/design.md D4: 100 ×
payoff), whether it succeeded, and the states it acted in. With the incumbent's
:class:`~zeigler.divergence.DecisionTable` over those states, the problems where a
candidate decides otherwise (:meth:`ProblemPool.diverging`) are known before anything
is run; on every other problem the candidate's result is the incumbent's. When a
candidate is accepted, its runs on those problems become the pool's records
(:meth:`ProblemPool.update`), and the pool is indexed again.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from rulelang.ast import Rule
from rulelang.schema import Schema
from zeigler.divergence import DecisionTable, compact_states
from zeigler.edits import Edit
from zeigler.task import Evaluation

__all__ = ["ProblemPool", "Record", "records_of"]


@dataclass(frozen=True, slots=True)
class Record:
    """One problem as the incumbent ran it: its number, seed, C_p, success and states."""

    problem: int
    seed: np.random.SeedSequence
    credit: float
    success: bool
    states: np.ndarray


def records_of(
    problems: Sequence[int], seeds: Sequence[np.random.SeedSequence], ev: Evaluation
) -> list[Record]:
    """The records of a recorded evaluation (``EvalRequest(record=True)``), in order."""
    if ev.states is None:
        raise ValueError("the evaluation was not recorded (EvalRequest(record=True))")
    success = ev.success if ev.success is not None else ev.payoff >= 1.0
    return [
        Record(int(p), s, float(c), bool(ok), st)
        for p, s, c, ok, st in zip(problems, seeds, ev.credit, success, ev.states, strict=True)
    ]


def _compact(records: Sequence[Record]) -> list[Record]:
    """The records with their states as :func:`compact_states` keeps them: a pool holds
    its records for many generations, most other records live for one race."""
    out = []
    for r in records:
        states = compact_states(r.states)
        out.append(r if states is r.states else replace(r, states=states))
    return out


class ProblemPool:
    """An ordered collection of :class:`Record` (oldest first), indexed for what-ifs."""

    def __init__(self, records: Sequence[Record] = ()) -> None:
        self._records: list[Record] = _compact(records)
        self._table: DecisionTable | None = None
        self._sync()

    def _sync(self, *, keep_index: bool = False) -> None:
        self._problems = tuple(r.problem for r in self._records)
        self.credit = np.array([r.credit for r in self._records], dtype=np.float64)
        self.success = np.array([r.success for r in self._records], dtype=bool)
        if not keep_index:
            self._table = None
        if self._table is not None:
            self._layout()

    def _layout(self) -> None:
        """Which problem and step each recorded state is (the states themselves are the
        records' and, column by column, the table's: no third copy)."""
        lengths = np.array([len(r.states) for r in self._records], dtype=np.int64)
        self.lengths = lengths
        self.problem_of_state = np.repeat(np.arange(len(self._records), dtype=np.int32), lengths)
        starts = np.cumsum(lengths) - lengths
        self.step_of_state = (
            np.arange(int(lengths.sum()), dtype=np.int64) - np.repeat(starts, lengths)
        ).astype(np.int32)

    def state(self, k: int) -> np.ndarray:
        """Recorded state ``k`` of the index (columns in the schema's sensor order)."""
        return self.table.state(k)

    def __len__(self) -> int:
        return len(self._records)

    @property
    def records(self) -> tuple[Record, ...]:
        return tuple(self._records)

    @property
    def problems(self) -> tuple[int, ...]:
        return self._problems

    @property
    def seeds(self) -> tuple[np.random.SeedSequence, ...]:
        return tuple(r.seed for r in self._records)

    def extend(self, records: Sequence[Record]) -> None:
        """Add problems at the young end (an index is kept up to date)."""
        records = _compact(records)
        self._records.extend(records)
        if self._table is not None and records:
            self._table.append(np.concatenate([r.states for r in records]))
        self._sync(keep_index=True)

    def pop_oldest(self, n: int) -> list[Record]:
        """Remove and return the ``n`` oldest problems (an index is kept up to date)."""
        out = self._records[:n]
        self.remove(range(len(out)))
        return out

    def remove(self, positions: Sequence[int]) -> None:
        """Drop the problems at ``positions`` (an index is kept up to date)."""
        gone = set(positions)
        if not gone:
            return
        if self._table is not None:
            self._table.keep(~np.isin(self.problem_of_state, np.fromiter(gone, np.int64)))
        self._records = [r for k, r in enumerate(self._records) if k not in gone]
        self._sync(keep_index=True)

    def update(self, positions: Sequence[int], records: Sequence[Record]) -> None:
        """The new incumbent's records of the problems at ``positions``."""
        for k, rec in zip(positions, _compact(records), strict=True):
            if self._records[k].problem != rec.problem:
                raise ValueError("a record replaces another problem's")
            self._records[k] = rec
        self._sync()

    # -- the incumbent's decisions

    def index(self, rules: Sequence[Rule], schema: Schema, *, exact: bool = True) -> None:
        """Build the incumbent's decision table over every recorded state."""
        parts = [r.states for r in self._records]
        n_sensors = len(schema.sensor_names)
        states = np.concatenate(parts) if parts else np.zeros((0, n_sensors), np.int32)
        self._table = DecisionTable(rules, states, schema, exact=exact)
        self._layout()

    @property
    def table(self) -> DecisionTable:
        if self._table is None:
            raise RuntimeError("the pool is not indexed (ProblemPool.index)")
        return self._table

    def diverging(self, edit: Edit) -> np.ndarray:
        """Positions (ascending) of the problems where ``edit`` changes some decision."""
        return self.first_changed(edit)[0]

    def first_changed(self, edit: Edit) -> tuple[np.ndarray, np.ndarray]:
        """The problems where ``edit`` changes some decision (positions, ascending) and the
        index of the first state it changes in each (:meth:`state`, ``table.states``)."""
        changed = np.flatnonzero(self.table.changed(edit))
        p = self.problem_of_state[changed]  # non-decreasing: states lie problem by problem
        start = np.flatnonzero(np.diff(p, prepend=-1))
        return p[start].astype(np.int64), changed[start]

    def firings(self, n_rules: int, problems: np.ndarray | None = None) -> np.ndarray:
        """(P, n_rules) how often each rule decided on each problem (f_ip, docs/design.md §5)."""
        t = self.table
        out = np.zeros((len(self._records), n_rules), dtype=np.int64)
        hit = t.first >= 0
        np.add.at(out, (self.problem_of_state[hit], t.first[hit]), 1)
        return out if problems is None else out[problems]
