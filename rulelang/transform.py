"""The Lark transformer that builds the AST while the LALR parser runs (tree-less).

Private to :mod:`rulelang.parser`: it also records where each part was written
(:class:`rulelang.validate.RulePos` …) so that semantic errors carry positions.
"""

from __future__ import annotations

import contextvars
import functools
import re
from dataclasses import dataclass
from typing import Any, Protocol

from lark import Token, Transformer, Tree

from rulelang.ast import (
    Action,
    ActionDecl,
    Condition,
    Header,
    Rule,
    RuleSet,
    SensorDecl,
    Setting,
    Span,
    natural_key,
)
from rulelang.limits import (
    MAX_ACTION_VALUES,
    MAX_CONDITIONS,
    MAX_HEADER_ITEMS,
    MAX_SETTINGS,
    MAX_STEPS,
    LimitExceeded,
)
from rulelang.validate import (
    ActionPos,
    ConditionPlace,
    ConditionPos,
    Located,
    Pos,
    RulePos,
    SettingPlace,
    SettingPos,
)

#: The file name spans are built with; set around each parse (the parser is shared).
FILE: contextvars.ContextVar[str] = contextvars.ContextVar("rulelang_file", default="<string>")

__all__ = ["FILE", "SINK", "Parsed", "RuleItem", "RuleSink", "ToAst"]

#: One parsed rule: the rule, where its parts are, and its action values written as intervals.
RuleItem = tuple[Rule, RulePos, list[Located]]


class RuleSink(Protocol):
    """Takes each rule as soon as it is parsed, so a parse need not hold them all."""

    def header(self, items: list[Any]) -> None:
        """The list the header's items are parsed into (complete when the first rule
        comes, or when the parse ends)."""

    def rule(self, item: RuleItem) -> None:
        """One rule of the text, in order."""


#: Where rules go during a parse (set around it by :func:`rulelang.syntax.raw_parse`);
#: None: into the :class:`Parsed` result.
SINK: contextvars.ContextVar[RuleSink | None] = contextvars.ContextVar(
    "rulelang_sink", default=None
)


def _span(first: Token, last: Token) -> Span:
    return Span(FILE.get(), first.line, first.column, last.end_line, last.end_column)  # type: ignore[arg-type]


@dataclass(frozen=True, slots=True)
class Parsed:
    """What one parse yields: the AST and where each part of it was written."""

    rule_set: RuleSet
    rules: tuple[RulePos, ...]
    sensors: tuple[Located, ...]
    actions: tuple[Located, ...]
    problems: tuple[tuple[Located, str], ...]
    header_lines: tuple[int, ...]


#: ``natural_key`` cached: the AST orders conditions by it, and positions must follow.
_sort_key = functools.lru_cache(maxsize=4096)(natural_key)

_ATOM = re.compile(
    r"\([ \t]*(?P<name>[A-Za-z_][A-Za-z0-9_]*)[ \t]+[iI][sS][ \t]+\[?[ \t]*(?P<lo>[+-]?[0-9]+)"
    r"(?:[ \t]+(?P<hi>[+-]?[0-9]+))?"
)


def _atom_parts(t: Token) -> tuple[str, int, int]:
    """Name and bounds of an ATOM token such as ``(speed is [30 40])`` or ``(speed is 30)``."""
    parts = t.value[1:-1].replace("[", " ").replace("]", " ").split()
    lo = int(parts[2])
    return parts[0], lo, int(parts[3]) if len(parts) == 4 else lo


class _AtomPos:
    """Positions inside one ATOM token, worked out only when an error needs them."""

    __slots__ = ("tok",)

    def __init__(self, tok: Token) -> None:
        self.tok = tok

    def _at(self, group: str) -> Pos:
        m = _ATOM.match(self.tok.value)
        if m is None:  # pragma: no cover - the grammar's ATOM pattern guarantees a match
            raise RuntimeError(f"bad ATOM token {self.tok.value!r}")
        if m.start(group) < 0:
            group = "lo"
        return Pos(self.tok.line, self.tok.column + m.start(group))  # type: ignore[arg-type,operator]

    @property
    def name(self) -> Pos:
        return self._at("name")

    @property
    def lo(self) -> Pos:
        return self._at("lo")

    @property
    def hi(self) -> Pos:
        return self._at("hi")

    @property
    def value(self) -> Pos:
        return self._at("lo")


class ToAst(Transformer[Token, Any]):
    """Builds AST nodes, and their positions, bottom-up while Lark parses.

    Each method gets the children of one grammar rule (tokens, or what the
    methods below returned). A grammar rule without a method here is caught
    when the parser is built (:func:`_lark`); ``__default__`` raises too.
    """

    def __default__(self, data: Any, children: Any, meta: Any) -> Any:
        # Lark's own helper rules (``__start_star_0`` for ``x*``) are inlined
        # into their parent, which needs them as trees; every named rule maps.
        if str(data).startswith("_"):
            return Tree(data, children, meta)
        raise NotImplementedError(f"grammar rule {data!r} has no AST mapping")

    # value: VALUE | [lo] | [lo hi] | bare lo
    def value(self, c: list[Token]) -> tuple[int, int, Located, Located]:
        t = c[0]
        if len(c) == 1:
            if t.type == "INT":
                return int(t), int(t), t, t
            text: str = t.value
            inner = text[1:-1]
            parts = inner.split()
            col = t.column + 1 + len(inner) - len(inner.lstrip())  # type: ignore[operator]
            lo_pos = Pos(t.line, col)  # type: ignore[arg-type]
            if len(parts) == 1:
                v = int(parts[0])
                return v, v, lo_pos, lo_pos
            hi_col = t.column + 1 + inner.rindex(parts[1])  # type: ignore[operator]
            return int(parts[0]), int(parts[1]), lo_pos, Pos(t.line, hi_col)  # type: ignore[arg-type]
        if len(c) == 3:
            t = c[1]
            return int(t), int(t), t, t
        return int(c[1]), int(c[2]), c[1], c[2]

    # Lists are built by appending (left-recursive grammar rules); each has a limit
    # (rulelang.limits), checked as it grows, so no list outgrows it in memory.

    def header_items(self, c: list[Any]) -> list[Any]:
        if not c:
            items: list[Any] = []
            sink = SINK.get()
            if sink is not None:
                sink.header(items)
            return items
        if len(c[0]) >= MAX_HEADER_ITEMS:
            _over(c[1][1], f"more than {MAX_HEADER_ITEMS} header lines in one file")
        c[0].append(c[1])
        return c[0]

    def rules(self, c: list[Any]) -> list[Any]:
        if not c:
            return []
        sink = SINK.get()
        if sink is None:
            c[0].append(c[1])
        else:
            sink.rule(c[1])
        return c[0]

    def conditions(self, c: list[Any]) -> list[Any]:
        return _appended(c, MAX_CONDITIONS, MAX_CONDITIONS, "conditions in one rule")

    def settings(self, c: list[Any]) -> list[Any]:
        return _appended(c, MAX_SETTINGS, MAX_SETTINGS, "settings in one action")

    def sequels(self, c: list[Any]) -> list[Any]:
        # the sequence's first step is the rule's ``action``, not a sequel
        return _appended(c, MAX_STEPS - 1, MAX_STEPS, "steps in one action sequence")

    def condition(self, c: list[Any]) -> tuple[Condition, ConditionPlace]:
        if len(c) == 1:
            t: Token = c[0]
            name_s, lo, hi = _atom_parts(t)
            span = Span(FILE.get(), t.line, t.column, t.end_line, t.end_column)  # type: ignore[arg-type]
            return Condition(name_s, lo, hi, span), _AtomPos(t)
        name: Token = c[1]
        lo, hi, lo_t, hi_t = c[3]
        return (
            Condition(str(name), lo, hi, _span(c[0], c[4])),
            ConditionPos(name, lo_t, hi_t),
        )

    def setting(self, c: list[Any]) -> tuple[Setting, SettingPlace, Located | None]:
        if len(c) == 1:
            t: Token = c[0]
            name_s, lo, hi = _atom_parts(t)
            span = Span(FILE.get(), t.line, t.column, t.end_line, t.end_column)  # type: ignore[arg-type]
            where = _AtomPos(t)
            return Setting(name_s, lo, span), where, where.hi if hi != lo else None
        name: Token = c[1]
        lo, hi, lo_t, hi_t = c[3]
        bad = hi_t if hi != lo else None
        return Setting(str(name), lo, _span(c[0], c[4])), SettingPos(name, lo_t), bad

    def action(self, c: list[Any]) -> tuple[Action, ActionPos, list[Located]]:
        items = c[1]
        items.sort(key=lambda it: _sort_key(it[0].variable))
        bad = [it[2] for it in items if it[2] is not None]
        return (
            Action(tuple(it[0] for it in items), _span(c[0], c[-1])),
            ActionPos(c[0], tuple(it[1] for it in items)),
            bad,
        )

    def sequel(self, c: list[Any]) -> Any:
        return c[2]

    def strength(self, c: list[Token]) -> tuple[float, Token]:
        return float(c[1]), c[1]

    def rule(self, c: list[Any]) -> tuple[Rule, RulePos, list[Located]]:
        # IF LPAR conditions RPAR THEN action sequels strength?
        conds = c[2]
        then_tok: Token = c[4]
        acts = [c[5], *c[6]]
        strength = 0.0
        strength_tok: Token | None = None
        if len(c) == 8:
            strength, strength_tok = c[7]
        conds.sort(key=lambda it: _sort_key(it[0].sensor))
        bad: list[Located] = []
        for a in acts:
            bad.extend(a[2])
        first: Token = c[0]
        if strength_tok is not None:
            end_line, end_column = strength_tok.end_line, strength_tok.end_column
        else:
            end_span = acts[-1][0].span
            end_line, end_column = end_span.end_line, end_span.end_column
        span = Span(FILE.get(), first.line, first.column, end_line, end_column)  # type: ignore[arg-type]
        rule = Rule(tuple(it[0] for it in conds), tuple(a[0] for a in acts), strength, span)
        pos = RulePos(
            first,
            then_tok,
            tuple(it[1] for it in conds),
            tuple(a[1] for a in acts),
            strength_tok,
        )
        return rule, pos, bad

    def species(self, c: list[Token]) -> tuple[str, Token, Token]:
        return "species", c[0], c[1]

    def task(self, c: list[Token]) -> tuple[str, Token, Token]:
        return "task", c[0], c[1]

    def sensor_decl(self, c: list[Token]) -> tuple[str, Token, SensorDecl]:
        name = c[1]
        lo, hi = int(c[2]), int(c[4])
        step = 1
        nothing: int | None = None
        rest = c[5:]
        while rest:
            kw = rest[0].type
            if kw == "STEP":
                step = int(rest[1])
            else:
                nothing = int(rest[1])
            rest = rest[2:]
        return "sensor", name, SensorDecl(str(name), lo, hi, step, nothing, _span(c[0], c[-1]))

    # action_values: INT | action_values COMMA? INT  -> [values, last token]
    def action_values(self, c: list[Any]) -> list[Any]:
        if len(c) == 1:
            return [[int(c[0])], c[0]]
        acc, last = c[0], c[-1]
        if len(acc[0]) >= MAX_ACTION_VALUES:
            _over(last, f"more than {MAX_ACTION_VALUES} values in one action declaration")
        acc[0].append(int(last))
        acc[1] = last
        return acc

    def action_decl(self, c: list[Any]) -> tuple[str, Token, ActionDecl]:
        values, last = c[2]
        return "action", c[1], ActionDecl(str(c[1]), tuple(values), _span(c[0], last))

    def header_item(self, c: list[Any]) -> Any:
        return c[0]

    def start(self, c: list[Any]) -> Parsed:
        return _assemble([*c[0], *c[1]])

    def header_part(self, c: list[Any]) -> Parsed:
        return _assemble(c[0])

    def rules_part(self, c: list[Any]) -> Parsed:
        return _assemble(c[0])


def _appended(c: list[Any], room: int, limit: int, what: str) -> list[Any]:
    """A left-recursive list of the grammar (``items: (items item)?``): ``c[0]`` with the
    item ``c[1]`` (a pair whose first part has a ``span``) appended; an item past
    ``room`` stops the parse, saying there are more than ``limit`` ``what``."""
    if not c:
        return []
    if len(c[0]) >= room:
        _over(c[1][0].span, f"more than {limit} {what}")
    c[0].append(c[1])
    return c[0]


def _over(where: Any, message: str) -> None:
    """Stop the parse: ``message`` at ``where`` (a token or a span)."""
    raise LimitExceeded(
        message,
        int(where.line or 1),
        int(where.column or 1),
        hint="the limits are listed in docs/language.md §1 (Limits)",
    )


def _assemble(items: list[Any]) -> Parsed:
    species: str | None = None
    task: str | None = None
    header_first: Token | None = None
    header_last: Token | None = None
    sensors: list[SensorDecl] = []
    sensor_pos: list[Located] = []
    actions: list[ActionDecl] = []
    action_pos: list[Located] = []
    problems: list[tuple[Located, str]] = []
    rules: list[Rule] = []
    rule_pos: list[RulePos] = []
    header_lines: list[int] = []
    for it in items:
        kind = it[0]
        if type(kind) is str:
            kw: Token = it[1]
            header_lines.append(kw.line)  # type: ignore[arg-type]
            if kind in ("species", "task"):
                name_tok: Token = it[2]
                if header_first is None:
                    header_first = kw
                header_last = name_tok
                if kind == "species":
                    if species is not None:
                        problems.append((kw, "species is given twice"))
                    species = str(name_tok)
                else:
                    if task is not None:
                        problems.append((kw, "task is given twice"))
                    task = str(name_tok)
            elif kind == "sensor":
                sensors.append(it[2])
                sensor_pos.append(it[1])
            else:
                actions.append(it[2])
                action_pos.append(it[1])
        else:
            rule, pos, bad = it
            rules.append(rule)
            rule_pos.append(pos)
            for t in bad:
                problems.append((t, "an action sets one value, not an interval"))
    hspan = _span(header_first, header_last) if header_first and header_last else None
    rs = RuleSet(
        tuple(rules),
        Header(species, task, hspan),
        tuple(sensors),
        tuple(actions),
    )
    return Parsed(
        rs,
        tuple(rule_pos),
        tuple(sensor_pos),
        tuple(action_pos),
        tuple(problems),
        tuple(header_lines),
    )
