"""Traces of single-episode runs (design.md §3): one record per step, rendered as a rich table."""

from __future__ import annotations

import io

import numpy as np
import pytest
from rich.console import Console
from rich.table import Table

from rulelang.ast import Action, Condition, Rule, Setting, Span
from rulelang.engine import Engine, EngineConfig
from rulelang.inference import BatchInference
from rulelang.schema import Domain, Schema, Variable
from rulelang.trace import TraceStep, render_trace

SCHEMA = Schema(
    (Variable("a", Domain(0, 100, 10)), Variable("b", Domain(0, 4, 1))),
    (Variable("turn", Domain(-10, 10, 10)),),
)


def rule(strength: float, *turns: int, line: int = 1, **conds: tuple[int, int]) -> Rule:
    return Rule(
        tuple(Condition(k, lo, hi) for k, (lo, hi) in conds.items()),
        tuple(Action((Setting("turn", t),)) for t in turns),
        strength,
        Span("f.rule", line, 1, line, 10),
    )


def traced_run() -> BatchInference:
    rules = [
        rule(0.5, 10, line=3, a=(0, 20)),
        rule(0.5, -10, line=7, a=(0, 50)),
        rule(0.2, 10, -10, line=9, b=(4, 4)),
    ]
    r0 = [rule(0.1, 0, line=20, a=(60, 70))]
    run = BatchInference(Engine(rules, SCHEMA, r0=r0), 1, np.random.default_rng(0), trace=True)
    for a, b in [(10, 0), (90, 4), (10, 0), (60, 0), (90, 0), (90, 0)]:
        run.step(np.array([[a, b]]))
    run.step(np.array([[10, 0]]), np.array([False]))  # inactive: no record
    return run


def test_one_record_per_active_step_with_sources_and_ties() -> None:
    run = traced_run()
    trace = run.trace
    assert [t.step for t in trace] == [0, 1, 2, 3, 4, 5]
    assert [t.source for t in trace] == ["set", "set", "sequence", "r0", "cover", "set"]
    first = trace[0]
    assert first.state == (("a", 10), ("b", 0)) and first.matching == (0, 1)
    assert (first.winner, first.tie, first.strength) == (0, True, 0.5)
    assert "broken by order" in first.reason and first.strategy == "strength"
    assert first.action == (("turn", 10),)
    assert (trace[1].source, trace[1].winner, trace[1].sequence) == ("set", 2, (1, 2))
    assert (trace[2].winner, trace[2].sequence, trace[2].matching) == (2, (2, 2), ())
    assert trace[2].action == (("turn", -10),)
    stats = run.stats
    assert stats.origin == ("set", "set", "set", "r0", "cover")
    assert trace[3].winner == 3 and "reintroduction" in trace[3].reason
    assert trace[4].winner == 4 and trace[5].winner == 4 and trace[5].matching == (4,)


def test_sequence_steps_are_recorded_without_matching() -> None:
    rules = [rule(0.9, 10, -10, 0, line=2, a=(0, 100))]
    run = BatchInference(Engine(rules, SCHEMA), 1, np.random.default_rng(0), trace=True)
    for _ in range(4):
        run.step(np.array([[0, 0]]))
    t = run.trace
    assert [s.source for s in t] == ["set", "sequence", "sequence", "set"]
    assert [s.sequence for s in t] == [(1, 3), (2, 3), (3, 3), (1, 3)]
    assert [s.action for s in t] == [(("turn", v),) for v in (10, -10, 0, 10)]
    assert t[1].matching == () and t[1].winner == 0 and "2 of 3" in t[1].reason


def test_render_trace_is_a_table_with_a_row_per_step() -> None:
    run = traced_run()
    table = render_trace(run.trace, run.stats.rules)
    assert isinstance(table, Table) and table.row_count == len(run.trace)
    buf = io.StringIO()
    Console(file=buf, width=200, color_system=None).print(table)
    text = buf.getvalue()
    assert "#0 (line 3)" in text and "#3 (line 20)" in text
    assert "cover" in text and "r0" in text and "sequence" in text
    assert "a=10 b=0" in text and "turn=10" in text
    assert "\x1b[" not in text


def test_render_trace_keeps_brackets_literal() -> None:
    step = TraceStep(0, (("a", 1),), (0,), 0, "set", "strength", 1.0, False, "[bold]x[/]", ())
    buf = io.StringIO()
    Console(file=buf, width=120, color_system=None).print(render_trace([step], []))
    assert "[bold]x[/]" in buf.getvalue() and "—" in buf.getvalue()


def test_untraced_run_has_no_trace() -> None:
    run = BatchInference(Engine([], SCHEMA, config=EngineConfig()), 1, np.random.default_rng(0))
    with pytest.raises(ValueError, match="not traced"):
        _ = run.trace
