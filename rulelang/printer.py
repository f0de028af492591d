"""The canonical text form of rules and rule sets (docs/design.md §1): ``parse(format(x)) == x``.

One form only: conditions one per line in AST order, all settings of an action
on one line, each further step of a sequence on an ``and then`` line, the
strength always written with ``repr(float)`` so it reads back exactly::

    if ((asonar_1 is [100 150])
        (asonar_3 is [220])
        (speed is [30]))
    then ((change_in_angle is [10]) (change_in_speed is [-5]))
    strength 0.75

Comments are not part of the AST; the printer writes those it is given
(:class:`FileComments`) as ``# …`` lines: a preamble at the top, a block above
each rule, a trailer at the end.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from rulelang.ast import (
    Action,
    ActionDecl,
    Condition,
    Header,
    Rule,
    RuleSet,
    SensorDecl,
    Setting,
)

__all__ = [
    "FileComments",
    "format_action",
    "format_condition",
    "format_header",
    "format_rule",
    "format_rule_set",
    "format_setting",
]


@dataclass(frozen=True, slots=True)
class FileComments:
    """A file's comments, by place: the text after ``#`` (one leading space dropped)."""

    preamble: tuple[str, ...] = ()
    rules: Mapping[int, tuple[str, ...]] = field(default_factory=dict)
    trailer: tuple[str, ...] = ()

    def __bool__(self) -> bool:
        return bool(self.preamble or self.trailer or any(self.rules.values()))


def _interval(lo: int, hi: int) -> str:
    return f"[{lo}]" if lo == hi else f"[{lo} {hi}]"


def format_condition(condition: Condition) -> str:
    """``(sensor is [lo hi])``, or ``(sensor is [v])`` when ``lo == hi``."""
    return f"({condition.sensor} is {_interval(condition.lo, condition.hi)})"


def format_setting(setting: Setting) -> str:
    """``(variable is [value])``."""
    return f"({setting.variable} is [{setting.value}])"


def format_action(action: Action) -> str:
    """``((a is [1]) (b is [2]))``: all settings of one step on one line."""
    return "(" + " ".join(format_setting(s) for s in action.settings) + ")"


def format_rule(rule: Rule) -> str:
    """One rule in canonical form, without a trailing newline."""
    conds = [format_condition(c) for c in rule.conditions]
    if not conds:
        lines = ["if ()"]
    else:
        lines = ["if (" + conds[0]]
        lines.extend("    " + c for c in conds[1:])
        lines[-1] += ")"
    if rule.actions:
        lines.append("then " + format_action(rule.actions[0]))
        lines.extend("and then " + format_action(a) for a in rule.actions[1:])
    else:
        lines.append("then ()")
    lines.append(f"strength {rule.strength!r}")
    return "\n".join(lines)


def _sensor_decl(d: SensorDecl) -> str:
    out = f"sensor {d.name} {d.lo}..{d.hi} step {d.step}"
    if d.nothing is not None:
        out += f" nothing {d.nothing}"
    return out


def _action_decl(d: ActionDecl) -> str:
    return f"action {d.name} " + " ".join(str(v) for v in d.values)


def format_header(
    header: Header, sensors: Sequence[SensorDecl] = (), actions: Sequence[ActionDecl] = ()
) -> str:
    """The ``species``/``task`` lines and declarations, one per line (may be empty)."""
    lines = []
    if header.species is not None:
        lines.append(f"species {header.species}")
    if header.task is not None:
        lines.append(f"task {header.task}")
    lines.extend(_sensor_decl(d) for d in sensors)
    lines.extend(_action_decl(d) for d in actions)
    return "\n".join(lines)


def _comment_lines(texts: Sequence[str]) -> list[str]:
    out = []
    for text in texts:
        for piece in str(text).replace("\r", "\n").split("\n"):
            piece = piece.rstrip()
            out.append(f"# {piece}" if piece else "#")
    return out


def format_rule_set(
    rule_set: RuleSet,
    *,
    comments: Mapping[int, Sequence[str]] | FileComments | None = None,
) -> str:
    """A whole rule file in canonical form, ending in a newline (``""`` when empty).

    Args:
        rule_set: the rules, header and declarations to print.
        comments: comment lines per rule index (printed as ``# …`` above the
            rule, e.g. ``{0: ["rating 12.5", "fired 40"]}``), or a
            :class:`FileComments` with a preamble and trailer too.
    """
    if isinstance(comments, FileComments):
        fc = comments
    else:
        fc = FileComments(rules={k: tuple(v) for k, v in (comments or {}).items()})
    blocks: list[str] = []
    top = _comment_lines(fc.preamble)
    head = format_header(rule_set.header, rule_set.sensors, rule_set.actions)
    if head:
        top.append(head)
    if top:
        blocks.append("\n".join(top))
    for i, rule in enumerate(rule_set.rules):
        lines = _comment_lines(fc.rules.get(i, ()))
        lines.append(format_rule(rule))
        blocks.append("\n".join(lines))
    n = len(rule_set.rules)
    orphans = [c for k, cs in fc.rules.items() if not 0 <= k < n for c in cs]
    tail = _comment_lines([*orphans, *fc.trailer])
    if tail:
        blocks.append("\n".join(tail))
    return "\n\n".join(blocks) + "\n" if blocks else ""
