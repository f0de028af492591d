"""`zeigler explain`: which rules of a file match given states, and which one fires (design.md §3).

Each state is decided by :meth:`rulelang.engine.Engine.decide` — the engine
evolution runs — with frozen policy ``none``: a state no rule matches is
reported as such (no R0 subtask, no covering). A sensor missing from a state
makes every rule that conditions on it fail to match; rules that do not
mention it are unaffected. The reason printed is rendered from the decision's
:class:`~rulelang.resolution.Pick`, the rules the winner tied with named by
their lines in the file; the ``--strategy`` choices are the registered ones
(:mod:`rulelang.resolution`).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rulelang.ast import Rule, RuleSet
from rulelang.engine import Decision, Engine, EngineConfig, FrozenPolicy
from rulelang.errors import SourceError, ZeiglerError, clip
from rulelang.limits import MAX_INT_DIGITS
from rulelang.parser import parse, read_text
from rulelang.resolution import Strategy, lookup, names
from rulelang.schema import Schema
from zeigler.jsonload import JSONInputError, loads
from zeigler.robot_schema import robot_schema

__all__ = [
    "HELP",
    "add_arguments",
    "explain_states",
    "parse_state",
    "read_states",
    "reason",
    "rules_at",
    "run",
]

HELP = "show which rules match given sensor states and which one fires"


class StateError(SourceError):
    """Raised for a state that is not valid JSON, names an unknown sensor or an off-domain value."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="FILE", help="rule file")
    parser.add_argument(
        "--state",
        action="append",
        default=[],
        metavar="'NAME=V …'",
        help="a state as sensor=value pairs, e.g. 'speed=30 asonar_1=100' (repeatable)",
    )
    parser.add_argument(
        "--states",
        metavar="FILE.jsonl",
        help="states, one JSON object of sensor values per line",
    )
    parser.add_argument(
        "--strategy",
        choices=names(),
        default=Strategy.STRENGTH.name,
        help="conflict resolution (default: strength)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed for --strategy random")
    parser.add_argument("--json", action="store_true", help="one JSON object per state")


# ------------------------------------------------------------------ states


def _check_value(
    schema: Schema, name: str, value: object, where: tuple[str, int, int, int], line: str
) -> tuple[str, int]:
    """Canonical name and value; ``where`` = (file, line, column of name, column of value)."""
    file, ln, col, vcol = where
    var = schema.sensor(name)
    if var is None:
        hint = schema.suggest(name)
        raise StateError(
            f"unknown sensor {clip(name)!r}",
            file=file,
            line=ln,
            column=col,
            source_line=line,
            expected=schema.sensor_names,
            hint=f"did you mean {hint}?" if hint else None,
        )
    if isinstance(value, bool) or not isinstance(value, int):
        raise StateError(
            f"value of {var.name} must be an integer, got {clip(repr(value))}",
            file=file,
            line=ln,
            column=vcol,
            source_line=line,
        )
    if value not in var.domain:
        raise StateError(
            f"{value} is not in the domain of {var.name} ({var.domain.describe()})",
            file=file,
            line=ln,
            column=vcol,
            source_line=line,
        )
    return var.name, value


def parse_state(
    text: str, schema: Schema, *, file: str = "--state", line: int = 1
) -> dict[str, int]:
    """``'speed=30 asonar_1=100'`` (whitespace or commas between pairs) as a checked state.

    Raises:
        StateError: with the column of the offending pair.
    """
    state: dict[str, int] = {}
    col = 0
    for token in text.replace(",", " ").split():
        col = text.index(token, col) + 1
        name, eq, raw = token.partition("=")
        if not eq or not name or not raw:
            raise StateError(
                f"expected NAME=VALUE, got {clip(token)!r}",
                file=file,
                line=line,
                column=col,
                source_line=text,
            )
        try:
            value: object = int(raw) if len(raw) <= MAX_INT_DIGITS + 1 else raw
        except ValueError:
            value = raw
        where = (file, line, col, col + len(name) + 1)
        canon, v = _check_value(schema, name, value, where, text)
        if canon in state:
            raise StateError(
                f"sensor {canon} given twice", file=file, line=line, column=col, source_line=text
            )
        state[canon] = v
        col += len(token) - 1
    return state


def read_states(path: str | Path, schema: Schema) -> Iterator[dict[str, int]]:
    """The states of a JSON-lines file (blank lines skipped), each checked against ``schema``.

    Lines are read with :func:`zeigler.jsonload.loads` (bounded nesting and integers).

    Raises:
        StateError: ``file:line:col`` of bad JSON, a non-object, an unknown sensor or
            an off-domain value.
    """
    file = str(path)
    for ln, line in enumerate(read_text(path).splitlines(), start=1):
        if not line.strip():
            continue
        try:
            obj = loads(line, source=file, first_line=ln)
        except JSONInputError as e:
            raise StateError(
                f"bad JSON: {e.message.removeprefix('invalid JSON: ')}",
                file=file,
                line=ln,
                column=max(e.column, 1),
                source_line=line,
            ) from None
        if not isinstance(obj, dict):
            raise StateError(
                f"expected a JSON object of sensor values, got {type(obj).__name__}",
                file=file,
                line=ln,
                column=len(line) - len(line.lstrip()) + 1,
                source_line=line,
            )
        state: dict[str, int] = {}
        for name, value in obj.items():
            canon, v = _check_value(
                schema, name, value, (file, ln, *_json_columns(line, name)), line
            )
            state[canon] = v
        yield state


def _json_columns(line: str, name: str) -> tuple[int, int]:
    """1-based columns of key ``name`` and of its value in one JSON line (best effort)."""
    key = json.dumps(name)
    at = line.find(key)
    if at < 0:
        return 1, 1
    v = at + len(key)
    while v < len(line) and line[v] in " \t:":
        v += 1
    return at + 1, v + 1


# ------------------------------------------------------------------ explain


def explain_states(
    rule_set: RuleSet,
    schema: Schema,
    states: Sequence[Mapping[str, int]],
    strategy: Strategy | str = Strategy.STRENGTH,
    seed: int = 0,
) -> list[Decision]:
    """One decision per state by the evolution's engine, frozen policy ``none``.

    With a strategy that draws one uniform number is drawn per state, in order, from
    ``np.random.default_rng(seed)`` (as :class:`~rulelang.inference.BatchInference` does
    for one step over all states).
    """
    engine = Engine(
        rule_set.rules,
        schema,
        config=EngineConfig(strategy=lookup(strategy), frozen_policy=FrozenPolicy.NONE),
    )
    rng = np.random.default_rng(seed)
    return [engine.decide(s, rng) for s in states]


def _line(rule: Rule | None) -> int | None:
    return rule.span.line if rule is not None and rule.span is not None else None


def rules_at(lines: Sequence[int | None]) -> str:
    """Rules as the user finds them in the file: ``rule at line 7``, ``rules at lines 7, 9``."""
    shown = [str(n) if n is not None else "?" for n in lines[:5]]
    more = ", …" if len(lines) > 5 else ""
    if len(lines) == 1:
        return f"rule at line {shown[0]}"
    return f"rules at lines {', '.join(shown)}{more}"


def reason(d: Decision, rules: Sequence[Rule]) -> str:
    """The engine's reason for ``d`` (:meth:`~rulelang.engine.Decision.describe`), the
    rules the winner tied with named by line number."""
    return d.describe(lambda tied: rules_at([_line(rules[i]) for i in tied]))


def _rule_text(rule: Rule, lines: Sequence[str]) -> str:
    """The rule's source, comments removed, on one line."""
    if rule.span is None:
        return ""
    chunk = lines[rule.span.line - 1 : rule.span.end_line]
    return " ".join(" ".join(part.split("#", 1)[0].split()) for part in chunk).strip()


def _as_json(
    k: int, state: Mapping[str, int], d: Decision, rules: Sequence[Rule]
) -> dict[str, Any]:
    return {
        "n": k,
        "state": dict(state),
        "strategy": d.strategy.name,
        "winner": d.winner if d.winner >= 0 else None,
        "winner_line": _line(d.rule),
        "strength": d.rule.strength if d.rule is not None else None,
        "tie": d.tie,
        "matching": list(d.matching),
        "matching_lines": [_line(rules[i]) for i in d.matching],
        "action": dict(d.action) if d.rule is not None else None,
        "reason": reason(d, rules),
    }


def _render(
    file: str,
    k: int,
    state: Mapping[str, int],
    d: Decision,
    rules: Sequence[Rule],
    lines: Sequence[str],
) -> Any:
    from rich.console import Group
    from rich.table import Table
    from rich.text import Text

    title = Text(f"state {k}: ", style="bold")
    title.append(" ".join(f"{n}={v}" for n, v in state.items()) or "(no readings)")
    if d.rule is None:
        return Group(
            title,
            Text(
                f"  no rule matches this state ({len(rules)} rule{'s' if len(rules) != 1 else ''}"
                f" in {file})",
                style="red",
            ),
            Text(""),
        )
    table = Table(box=None, pad_edge=False, show_header=True, header_style="bold")
    table.add_column("", width=1)
    table.add_column("line", justify="right")
    table.add_column("strength", justify="right")
    table.add_column("conds", justify="right")
    table.add_column("rule", overflow="fold")
    for i in d.matching:
        r = rules[i]
        win = i == d.winner
        table.add_row(
            Text("→" if win else ""),
            Text(str(_line(r))),
            Text(f"{r.strength:g}"),
            Text(str(len(r.conditions))),
            Text(_rule_text(r, lines)),
            style="bold green" if win else None,
        )
    action = " ".join(f"{n}={v}" for n, v in d.action.items())
    if len(d.rule.actions) > 1:
        action += f" (first of a {len(d.rule.actions)}-step sequence)"
    summary = Text(f"  fires {file}:{_line(d.rule)}: ", style="green")
    summary.append(f"{reason(d, rules)}; action {action}", style="")
    return Group(title, table, summary, Text(""))


def run(args: argparse.Namespace) -> int:
    base = robot_schema()
    text = read_text(args.file)
    rule_set = parse(text, file=str(args.file), schema=base)
    schema = base.for_rule_set(rule_set)
    states: list[dict[str, int]] = [
        parse_state(s, schema, line=k) for k, s in enumerate(args.state, start=1)
    ]
    if args.states:
        states.extend(read_states(args.states, schema))
    if not states:
        raise ZeiglerError("explain needs at least one --state 'NAME=V …' or --states FILE.jsonl")
    decisions = explain_states(rule_set, schema, states, args.strategy, args.seed)
    rules = rule_set.rules
    if args.json:
        for k, (s, d) in enumerate(zip(states, decisions, strict=True), start=1):
            print(json.dumps(_as_json(k, s, d, rules)))
        return 0
    from rich.console import Console

    console = Console(file=sys.stdout, highlight=False)
    lines = text.splitlines()
    for k, (s, d) in enumerate(zip(states, decisions, strict=True), start=1):
        console.print(_render(str(args.file), k, s, d, rules, lines))
    return 0
