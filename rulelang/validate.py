"""Checks of a parsed rule set: its structure, its names and values against a schema (D1, D2).

Two kinds of check, both reporting *every* error with its position:

* structural checks need no schema: a rule with no action, the same sensor twice
  in one rule, the same variable twice in one action, an empty interval
  ``[hi lo]``, an action value written as an interval, a non-finite strength,
  a header line given twice, bad ``sensor``/``action`` declarations;
* schema checks: unknown sensor or action (with a "did you mean" hint), values
  off the domain's grid or out of its range (D1: reported, never clamped).
  Aliases are resolved to canonical names (D2: ``change_in_direction`` →
  ``change_in_angle``).

Positions come from a :class:`SourceMap` the parser builds alongside the AST;
a rule set built in code has none, and its errors name the rule by number.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple, Protocol

from rulelang.ast import Action, ActionDecl, Condition, Rule, RuleSet, SensorDecl, Setting
from rulelang.errors import ErrorList, RuleSemanticError, SourceError, clip
from rulelang.limits import MAX_ACTION_VALUES, MAX_DOMAIN_VALUES
from rulelang.schema import Domain, Schema, Variable
from rulelang.source import PendingErrors, line_excerpt

__all__ = [
    "SourceMap",
    "describe_domain",
    "find_errors",
    "raise_errors",
    "schema_for",
    "validate",
]


class Located(Protocol):
    """Anything with a 1-based line and column (a Lark token, a :class:`Pos`)."""

    @property
    def line(self) -> int | None: ...

    @property
    def column(self) -> int | None: ...


class Pos(NamedTuple):
    """A 1-based position."""

    line: int
    column: int


class ConditionPos(NamedTuple):
    """Where a condition's sensor name and its interval bounds are written."""

    name: Located
    lo: Located
    hi: Located


class SettingPos(NamedTuple):
    """Where a setting's variable name and value are written."""

    name: Located
    value: Located


class ActionPos(NamedTuple):
    """Where an action opens, and its settings' positions in AST order."""

    start: Located
    settings: tuple[SettingPlace, ...]


class ConditionPlace(Protocol):
    """Where a condition's parts are (a :class:`ConditionPos`, or the parser's lazy form)."""

    @property
    def name(self) -> Located: ...

    @property
    def lo(self) -> Located: ...

    @property
    def hi(self) -> Located: ...


class SettingPlace(Protocol):
    """Where a setting's parts are (a :class:`SettingPos`, or the parser's lazy form)."""

    @property
    def name(self) -> Located: ...

    @property
    def value(self) -> Located: ...


class RulePos(NamedTuple):
    """Positions inside one rule; conditions and settings in AST (canonical) order."""

    start: Located
    then: Located
    conditions: tuple[ConditionPlace, ...]
    actions: tuple[ActionPos, ...]
    strength: Located | None


@dataclass(frozen=True, slots=True)
class SourceMap:
    """Where each part of a parsed rule set was written, for error messages.

    ``problems`` are structural errors the parser noticed while building the
    AST (things the AST cannot hold, such as an action value ``[5 10]``).
    """

    file: str
    lines: Sequence[str]
    rules: tuple[RulePos, ...]
    sensors: tuple[Located, ...] = ()
    actions: tuple[Located, ...] = ()
    problems: tuple[tuple[Located, str], ...] = ()

    def line_text(self, line: int) -> str | None:
        if 1 <= line <= len(self.lines):
            return self.lines[line - 1]
        return None

    def excerpt(self, line: int, column: int) -> tuple[str, int] | None:
        """The line as an error shows it, and the caret's column (rulelang.errors.excerpt)."""
        return line_excerpt(self.lines, line, column)


def domain_size(domain: Domain) -> int:
    """How many values ``domain`` has, counted without listing them."""
    grid = (domain.hi - domain.lo) // domain.step + 1
    return grid + sum(
        1 for v in set(domain.extra) if v not in range(domain.lo, domain.hi + 1, domain.step)
    )


def describe_domain(domain: Domain) -> str:
    """The domain for a message: all values when few (``-5, 0, 5``), else its range."""
    if domain_size(domain) <= 12:
        return ", ".join(str(v) for v in domain.values)
    return domain.describe()


def _nearest(domain: Domain, value: int) -> str:
    """The allowed values nearest ``value`` (two when it lies halfway), found without
    listing the domain."""
    lo, hi, step = domain.lo, domain.hi, domain.step
    k = min(max((value - lo) // step, 0), (hi - lo) // step)
    candidates = {lo + k * step, min(lo + (k + 1) * step, hi - (hi - lo) % step), *domain.extra}
    best = min(abs(v - value) for v in candidates)
    return " or ".join(str(v) for v in sorted(v for v in candidates if abs(v - value) == best))


#: A hint, or what computes it (only for an error that is kept: "did you mean" is dear).
Hint = str | Callable[[], str | None] | None
#: Where an error is, or what finds it (a position inside a token is worked out by a regex,
#: wanted only when there is an error).
Where = Located | Callable[[], Located | None] | None


class _Reporter:
    """Collects errors for one rule set, locating them through the source map.

    With a ``log`` (:class:`~rulelang.source.PendingErrors`) the errors go there,
    and one the log would not hold is only counted, never built.
    """

    def __init__(self, source: SourceMap | None, log: PendingErrors | None = None) -> None:
        self.source = source
        self.log = log
        self.errors: list[SourceError] = []

    def add(
        self,
        where: Where,
        message: str | Callable[[], str],
        *,
        rule_index: int | None = None,
        hint: Hint = None,
    ) -> None:
        src = self.source
        log = self.log
        if log is not None and log.full:  # counted only: no position, message or hint
            log.count()
            return
        if callable(where):
            where = where()
        if callable(message):
            message = message()
        if where is not None and src is not None:
            line, column = where.line or 0, where.column or 0
            if log is not None and not log.wants(line, column):
                log.count()
                return
            err = RuleSemanticError.at_excerpt(
                message,
                src.excerpt(line, column),
                file=src.file,
                line=line,
                column=column,
                hint=hint() if callable(hint) else hint,
            )
        else:
            prefix = f"rule {rule_index + 1}: " if rule_index is not None else ""
            err = RuleSemanticError(
                prefix + message,
                file="<rules>",
                line=0,
                column=0,
                hint=hint() if callable(hint) else hint,
            )
        if log is None:
            self.errors.append(err)
        else:
            log.add(err)


def _at(place: object, part: str) -> Where:
    """Where ``part`` of ``place`` is, worked out only if an error needs it."""
    return None if place is None else functools.partial(getattr, place, part)


def _rule_located(rule: Rule, src_rule: RulePos | None) -> Located | None:
    if src_rule is not None:
        return src_rule.start
    if rule.span is not None:
        return Pos(rule.span.line, rule.span.column)
    return None


def _sensor_problems(d: SensorDecl, name: str) -> list[tuple[str, str | None]]:
    """What is wrong with a ``sensor`` declaration: (message, hint) pairs."""
    out: list[tuple[str, str | None]] = []
    if d.lo > d.hi:
        out.append((f"sensor {name}: empty range {d.lo}..{d.hi} (low end above high end)", None))
    if d.step <= 0:
        out.append((f"sensor {name}: step must be positive, not {d.step}", None))
    elif d.lo <= d.hi and (d.hi - d.lo) // d.step + 1 > MAX_DOMAIN_VALUES:
        out.append(
            (
                f"sensor {name}: {(d.hi - d.lo) // d.step + 1} values "
                f"({d.lo}..{d.hi} step {d.step}); a sensor has at most {MAX_DOMAIN_VALUES}",
                "use a coarser step",
            )
        )
    return out


def _action_problems(a: ActionDecl, name: str) -> list[tuple[str, str | None]]:
    """What is wrong with an ``action`` declaration: (message, hint) pairs."""
    if not a.values:
        return [(f"action {name}: no values given", None)]
    if len(a.values) > MAX_ACTION_VALUES:
        return [(f"action {name}: more than {MAX_ACTION_VALUES} values", None)]
    if len(set(a.values)) != len(a.values):
        return [(f"action {name}: a value is listed twice", None)]
    return []


def _check_declarations(rule_set: RuleSet, rep: _Reporter) -> bool:
    """Report bad ``sensor``/``action`` declarations; True when they are usable."""
    ok = True
    src = rep.source
    seen: set[str] = set()
    kinds: tuple[tuple[Sequence[SensorDecl | ActionDecl], Sequence[Located]], ...] = (
        (rule_set.sensors, src.sensors if src is not None else ()),
        (rule_set.actions, src.actions if src is not None else ()),
    )
    for decls, places in kinds:
        for i, d in enumerate(decls):
            at = places[i] if i < len(places) else None
            name = clip(d.name)
            if d.name in seen:
                rep.add(at, f"{name} is declared twice")
                ok = False
            seen.add(d.name)
            problems = (
                _sensor_problems(d, name)
                if isinstance(d, SensorDecl)
                else _action_problems(d, name)
            )
            for message, hint in problems:
                rep.add(at, message, hint=hint)
                ok = False
    return ok


class _Names:
    """Name lookup tables for one schema (faster than Schema's linear scans)."""

    def __init__(self, schema: Schema) -> None:
        self.schema = schema
        self.sensors: dict[str, Variable] = {v.name: v for v in schema.sensors}
        self.actions: dict[str, Variable] = {v.name: v for v in schema.actions}
        self.aliases = dict(schema.aliases)

    def resolve(
        self, name: str, *, action: bool, rep: _Reporter, place: object, index: int
    ) -> tuple[str, Variable | None]:
        """The canonical name (design.md D2 aliases) and its variable; an unknown name is reported
        at ``place.name``."""
        canon = self.aliases.get(name, name)
        var = (self.actions if action else self.sensors).get(canon)
        if var is None:
            schema = self.schema

            def hint() -> str | None:
                best = schema.suggest(name, actions=action)
                return f"did you mean {best}?" if best else None

            kind = "action variable" if action else "sensor"
            rep.add(
                _at(place, "name"),
                lambda: f"unknown {kind} {clip(name)}",
                rule_index=index,
                hint=hint,
            )
            return name, None
        return canon, var


def _check_value(
    rep: _Reporter,
    place: object,
    part: str,
    var: Variable,
    value: int,
    rule_index: int,
) -> None:
    """Report ``value`` (written at ``place.<part>``) when ``var`` cannot take it."""
    dom = var.domain
    if value in dom:
        return

    def message() -> str:
        what = "out of range" if value < dom.min or value > dom.max else "not on the grid"
        return f"{value} is {what} for {clip(var.name)} (allowed: {describe_domain(dom)})"

    rep.add(
        _at(place, part),
        message,
        rule_index=rule_index,
        hint=lambda: f"nearest allowed value: {_nearest(dom, value)}",
    )


def _check_rule(
    index: int,
    rule: Rule,
    src_rule: RulePos | None,
    names: _Names | None,
    rep: _Reporter,
) -> Rule:
    """Check one rule; returns it with aliases resolved."""
    seen: set[str] = set()
    conditions = [
        _check_condition(
            index, cond, src_rule.conditions[k] if src_rule else None, names, rep, seen
        )
        for k, cond in enumerate(rule.conditions)
    ]
    actions = [
        _check_action(index, j, act, rule, src_rule, names, rep)
        for j, act in enumerate(rule.actions)
    ]
    if not rule.actions:
        rep.add(_rule_located(rule, src_rule), "rule has no action", rule_index=index)

    if not math.isfinite(rule.strength):
        where = src_rule.strength if src_rule is not None else None
        rep.add(where, f"strength must be a finite number, not {rule.strength}", rule_index=index)

    same = all(a is b for a, b in zip(conditions, rule.conditions, strict=True)) and all(
        a is b for a, b in zip(actions, rule.actions, strict=True)
    )
    if same:
        return rule
    return Rule(tuple(conditions), tuple(actions), rule.strength, rule.span)


def _check_condition(
    index: int,
    cond: Condition,
    cpos: ConditionPlace | None,
    names: _Names | None,
    rep: _Reporter,
    seen: set[str],
) -> Condition:
    """Check one condition (``seen``: the sensors of the rule's earlier conditions);
    returns it with its sensor's alias resolved."""
    name = cond.sensor
    var: Variable | None = None
    if names is not None:
        canon, var = names.resolve(name, action=False, rep=rep, place=cpos, index=index)
        if canon != name:
            name = canon
            cond = Condition(canon, cond.lo, cond.hi, cond.span)
    if name in seen:
        rep.add(
            _at(cpos, "name"),
            f"sensor {clip(name)} appears twice in this rule",
            rule_index=index,
        )
    seen.add(name)
    if cond.lo > cond.hi:
        rep.add(
            _at(cpos, "lo"),
            f"empty interval [{cond.lo} {cond.hi}] for {clip(name)}: "
            "the low end exceeds the high end",
            rule_index=index,
        )
    if var is not None:
        _check_value(rep, cpos, "lo", var, cond.lo, index)
        if cond.hi != cond.lo:
            _check_value(rep, cpos, "hi", var, cond.hi, index)
    return cond


def _check_action(
    index: int,
    j: int,
    act: Action,
    rule: Rule,
    src_rule: RulePos | None,
    names: _Names | None,
    rep: _Reporter,
) -> Action:
    """Check step ``j`` of the rule's action sequence; returns it with aliases resolved."""
    apos = src_rule.actions[j] if src_rule is not None else None
    if not act.settings:
        what = "sets no variable" if len(rule.actions) == 1 else f"step {j + 1} sets no variable"
        rep.add(
            apos.start if apos else _rule_located(rule, src_rule),
            f"rule has no action: its action {what}",
            rule_index=index,
        )
    settings: list[Setting] = []
    used: set[str] = set()
    changed = False
    for k, st in enumerate(act.settings):
        spos = apos.settings[k] if apos is not None else None
        vname = st.variable
        avar: Variable | None = None
        if names is not None:
            canon, avar = names.resolve(vname, action=True, rep=rep, place=spos, index=index)
            if canon != vname:
                vname = canon
                st = Setting(canon, st.value, st.span)
                changed = True
        if vname in used:
            rep.add(
                _at(spos, "name"),
                f"variable {clip(vname)} is set twice in one action",
                rule_index=index,
            )
        used.add(vname)
        if avar is not None:
            _check_value(rep, spos, "value", avar, st.value, index)
        settings.append(st)
    return Action(tuple(settings), act.span) if changed else act


def check_header(rule_set: RuleSet, schema: Schema | None, rep: _Reporter) -> _Names | None:
    """Report the source map's problems and bad declarations; the names rules are
    checked against (None: structure only, without a schema or with bad declarations)."""
    source = rep.source
    if source is not None:
        for where, message in source.problems:
            rep.add(where, message)
    decls_ok = _check_declarations(rule_set, rep)
    if schema is None or not decls_ok:
        return None
    try:
        return _Names(schema_for(rule_set, schema))
    except RuleSemanticError as e:
        rep.add(_decl_position(rule_set, source, e), e.message, hint=e.hint)
        return None


def check_rule(
    index: int, rule: Rule, src_rule: RulePos | None, names: _Names | None, rep: _Reporter
) -> Rule:
    """Check one rule (``index``: its place in the file, for messages without a position);
    returns it with aliases resolved."""
    return _check_rule(index, rule, src_rule, names, rep)


def _check_all(
    rule_set: RuleSet, schema: Schema | None, source: SourceMap | None
) -> tuple[RuleSet, list[SourceError]]:
    rep = _Reporter(source)
    names = check_header(rule_set, schema, rep)
    rules: list[Rule] = []
    changed = False
    src_rules = source.rules if source is not None else None
    for i, rule in enumerate(rule_set.rules):
        src_rule = src_rules[i] if src_rules is not None else None
        new = _check_rule(i, rule, src_rule, names, rep)
        changed = changed or new is not rule
        rules.append(new)
    errors = sorted(rep.errors, key=lambda e: (e.line, e.column))
    out = rule_set.with_rules(rules) if changed else rule_set
    return out, errors


def schema_for(rule_set: RuleSet, schema: Schema) -> Schema:
    """``schema.for_rule_set(rule_set)``, with a name clash reported as an error.

    A file that declares only sensors keeps the schema's actions (and the other
    way round); a declared name that is also one of those is an error.

    Raises:
        RuleSemanticError: naming the clashing declaration.
    """
    kept: set[str] = set()
    kind = ""
    if rule_set.sensors and not rule_set.actions:
        kept, kind = set(schema.action_names), "an action"
    elif rule_set.actions and not rule_set.sensors:
        kept, kind = set(schema.sensor_names), "a sensor"
    decls: list[SensorDecl | ActionDecl] = [*rule_set.sensors, *rule_set.actions]
    for d in decls:
        if d.name in kept:
            raise RuleSemanticError.at_span(
                f"{d.name} is already {kind} of the schema, which this file does not redeclare",
                d.span,
                hint="declare both the sensors and the actions, or rename it",
            )
    try:
        return schema.for_rule_set(rule_set)
    except ValueError as e:  # pragma: no cover - declarations are checked before
        raise RuleSemanticError(f"bad declarations: {e}", file="<rules>", line=0, column=0) from e


def _decl_position(
    rule_set: RuleSet, source: SourceMap | None, err: RuleSemanticError
) -> Located | None:
    if source is None:
        return None
    for i, d in enumerate(rule_set.sensors):
        if d.span is not None and d.span.line == err.line and i < len(source.sensors):
            return source.sensors[i]
    for i, a in enumerate(rule_set.actions):
        if a.span is not None and a.span.line == err.line and i < len(source.actions):
            return source.actions[i]
    return None


def find_errors(
    rule_set: RuleSet, schema: Schema | None = None, *, source: SourceMap | None = None
) -> list[SourceError]:
    """Every structural error of ``rule_set`` and, given a schema, every schema error.

    The schema used is ``schema.for_rule_set(rule_set)``: the file's own
    declarations when it has any. Errors are sorted by position.
    """
    return _check_all(rule_set, schema, source)[1]


def raise_errors(errors: Sequence[SourceError]) -> None:
    """Raise the one error, or an :class:`ErrorList` of several; do nothing for none."""
    if len(errors) == 1:
        raise errors[0]
    if errors:
        raise ErrorList(errors)


def validate(
    rule_set: RuleSet, schema: Schema | None = None, *, source: SourceMap | None = None
) -> RuleSet:
    """Check ``rule_set`` and return it with aliases resolved to canonical names (design.md D2).

    Raises:
        RuleSemanticError: for a single error.
        ErrorList: listing every error, when there are several.
    """
    out, errors = _check_all(rule_set, schema, source)
    raise_errors(errors)
    return out
