"""Per-step records of a single-episode inference run (design.md §3) and their rich rendering."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from rich.table import Table
from rich.text import Text

from rulelang.ast import Rule

__all__ = ["Trace", "TraceStep", "render_trace"]


@dataclass(frozen=True, slots=True)
class TraceStep:
    """What the engine saw and did at one step of one episode.

    Rule numbers (``matching``, ``winner``) index :attr:`InferenceStats.rules` of the
    run, so R0 reintroductions and covering rules have numbers too.

    Attributes:
        step: 0-based step of the episode.
        state: the sensor readings, in schema order.
        matching: rules of the current set that matched (empty on sequence steps).
        winner: the rule that acted, or -1 (frozen state with policy ``none``).
        source: ``set``, ``partial``, ``r0``, ``cover``, ``none``, or ``sequence``
            (a later step of an action sequence, no matching done).
        strategy: the conflict-resolution strategy in force.
        strength: the acting rule's strength.
        tie: the winner tied with another match on the strategy's key and won by order.
        reason: one line saying why (the engine's :attr:`~rulelang.engine.Decision.reason`,
            which names the tie).
        action: the control values sent, in schema order.
        sequence: ``(k, n)`` when this step performs action k (1-based) of an n-step sequence.
    """

    step: int
    state: tuple[tuple[str, int], ...]
    matching: tuple[int, ...]
    winner: int
    source: str
    strategy: str
    strength: float | None
    tie: bool
    reason: str
    action: tuple[tuple[str, int], ...]
    sequence: tuple[int, int] | None = None


#: A run's trace: one :class:`TraceStep` per step, in order.
Trace = list[TraceStep]

_SOURCE_STYLE = {
    "set": "green",
    "partial": "yellow",
    "r0": "cyan",
    "cover": "magenta",
    "none": "red",
    "sequence": "dim",
}


def _rule_label(rules: Sequence[Rule], i: int) -> str:
    if i < 0 or i >= len(rules):
        return "—"
    span = rules[i].span
    return f"#{i}" + (f" (line {span.line})" if span is not None else "")


def render_trace(trace: Sequence[TraceStep], rules: Sequence[Rule]) -> Table:
    """A rich table of ``trace``: one row per step; ``rules`` are the run's ``stats.rules``."""
    table = Table(title="inference trace", show_lines=False)
    table.add_column("step", justify="right")
    table.add_column("state")
    table.add_column("matching", justify="right")
    table.add_column("winner")
    table.add_column("source")
    table.add_column("strength", justify="right")
    table.add_column("why")
    table.add_column("action")
    for t in trace:
        state = " ".join(f"{k}={v}" for k, v in t.state)
        matching = str(len(t.matching)) if t.source != "sequence" else ""
        if t.matching and len(t.matching) <= 5:
            matching += " [" + ",".join(str(i) for i in t.matching) + "]"
        source = Text(t.source, style=_SOURCE_STYLE.get(t.source, ""))
        strength = "" if t.strength is None else f"{t.strength:g}"
        action = " ".join(f"{k}={v}" for k, v in t.action)
        table.add_row(
            Text(str(t.step)),
            Text(state),
            Text(matching),
            Text(_rule_label(rules, t.winner)),
            source,
            Text(strength),
            Text(t.reason),
            Text(action),
        )
    return table
