"""Species of a coevolution: a named seed rule file and its task (design.md §6, dissertation 3.4.4).

A seed file names its species and task in its header (``species avoid``,
``task avoid``); a file without a ``species`` line is named after its file
stem. Each species evolves in its own Zeigler instance; the best-so-far set
of that instance is its *representative* in the merge (:mod:`zeigler.merge`).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from robotsim.tasks import TASKS
from rulelang.ast import ActionDecl, Rule, RuleSet, SensorDecl
from rulelang.errors import ErrorList, RuleSemanticError, SourceError, ZeiglerError
from rulelang.schema import Domain, Schema, Variable
from zeigler.merge import Representative, rule_key

if TYPE_CHECKING:
    from zeigler.evolve import Zeigler

__all__ = [
    "COLLABORATION",
    "SPECIES_TASKS",
    "SpeciesSpec",
    "load_species",
    "parse_robot_source",
    "parse_species",
    "representative",
    "require_robot_schema",
]

#: The name of the collaboration's own Zeigler instance (and its rule file).
COLLABORATION = "collaboration"
#: Tasks a species can be seeded for (the simulator's, robotsim.tasks.TASKS); the
#: collaboration's task is ``combined``.
SPECIES_TASKS: tuple[str, ...] = tuple(TASKS)
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")


@dataclass(frozen=True, slots=True)
class SpeciesSpec:
    """One species: its name, task, seed rules and the seed file's text (for config.json)."""

    name: str
    task: str
    seed: RuleSet
    text: str
    source: str


def parse_species(text: str, source: str, schema: Schema) -> SpeciesSpec:
    """Parse one seed file's text into a species.

    Raises:
        ZeiglerError: the text is not a valid rule file, holds no rules, declares
            sensors or actions the robot does not have (:func:`require_robot_schema`),
            or its header names no known task or an unusable species name.
    """
    if not text.strip():
        raise SourceError("empty file: no rules", file=source, line=1, column=1)
    rules = parse_robot_source(text, source, schema)
    name = rules.header.species or Path(source).stem
    if not _NAME.match(name):
        raise ZeiglerError(
            f"{source}: species name {name!r} is not a plain name "
            "(letters, digits, '_' or '-'; add a `species NAME` header)"
        )
    if name == COLLABORATION:
        raise ZeiglerError(f"{source}: the species name {COLLABORATION!r} is reserved")
    task = rules.header.task
    if task is None:
        raise ZeiglerError(
            f"{source}: no `task` header; start the file with e.g. `task avoid` "
            f"(one of {', '.join(SPECIES_TASKS)})"
        )
    if task not in SPECIES_TASKS:
        raise ZeiglerError(
            f"{source}: unknown task {task!r}; expected one of {', '.join(SPECIES_TASKS)}"
        )
    if not rules.rules:  # as `zeigler check` says it: evolution needs rules to start from
        raise SourceError("no rules in file", file=source, line=1, column=1)
    return SpeciesSpec(name, task, rules, text, source)


#: Where the robot's sensors and actions are defined, for messages.
_ROBOT_SCHEMA = "the robot schema (zeigler.robot_schema.robot_schema)"


def _declared_domain(d: SensorDecl | ActionDecl) -> Domain:
    if isinstance(d, SensorDecl):
        return Domain(d.lo, d.hi, d.step, () if d.nothing is None else (d.nothing,))
    return Domain.of_values(d.values)


def _declaration_error(
    d: SensorDecl | ActionDecl, lines: Sequence[str], source: str, schema: Schema
) -> RuleSemanticError | None:
    """The error of one declaration the robot cannot honour, or None when it can."""
    kind = "sensor" if isinstance(d, SensorDecl) else "action"
    pool = schema.sensors if kind == "sensor" else schema.actions
    robot: Variable | None = next((v for v in pool if v.name == d.name), None)
    why = (
        f"`zeigler evolve` and `zeigler run` drive the robot, whose {kind}s are those of "
        f"{_ROBOT_SCHEMA}"
    )
    if robot is None:
        message = f"{kind} {d.name} is not one of the robot's {kind}s: {why}"
        expected: tuple[str, ...] = tuple(v.name for v in pool)
    else:
        declared = _declared_domain(d)
        extra = sorted(set(declared.values) - set(robot.domain.values))
        if not extra:
            return None
        shown = ", ".join(str(v) for v in extra[:5]) + (", ..." if len(extra) > 5 else "")
        message = (
            f"{kind} {d.name} is declared as {declared.describe()}, with values the robot's "
            f"{d.name} does not have ({shown}; the robot's: {robot.domain.describe()}): {why}"
        )
        expected = ()
    line, column = (d.span.line, d.span.column) if d.span is not None else (1, 1)
    text = lines[line - 1] if 1 <= line <= len(lines) else None
    if text is not None:  # point at the name, after the keyword
        at = text.find(d.name, column - 1 + len(kind))
        column = at + 1 if at >= 0 else column
    return RuleSemanticError(
        message,
        file=source,
        line=line,
        column=column,
        source_line=text,
        expected=expected,
        hint="leave the declarations out and use the robot's names; declared sensors and "
        "actions are for rule files of other domains (zeigler check, zeigler explain)",
    )


def require_robot_schema(rules: RuleSet, text: str, source: str, schema: Schema) -> None:
    """Reject ``sensor``/``action`` declarations the robot cannot honour (docs/design.md §2).

    A file may declare its own sensors and actions (``Schema.for_rule_set``), and
    ``check``/``explain`` accept that; evolution and ``run`` drive the robot, so a
    declaration there must name one of ``schema``'s variables with no value outside
    its domain (then every rule valid under the declarations is valid for the robot).

    Raises:
        RuleSemanticError / ErrorList: at each offending declaration (file:line:col).
    """
    lines = text.splitlines()
    decls: list[SensorDecl | ActionDecl] = [*rules.sensors, *rules.actions]
    errors = [e for d in decls if (e := _declaration_error(d, lines, source, schema)) is not None]
    if len(errors) == 1:
        raise errors[0]
    if errors:
        raise ErrorList(errors)


def parse_robot_source(text: str, source: str, schema: Schema) -> RuleSet:
    """Parse a rule file (or table) that drives the robot: checked against ``schema`` itself.

    Declarations are looked at first (:func:`require_robot_schema`), so a file that
    declares a sensor of its own is told so rather than that the robot's sensors are
    unknown under its declarations.

    Raises:
        ZeiglerError: a syntax or schema error, or a declaration the robot cannot honour.
    """
    from rulelang.loading import TABLE_SUFFIX, parse_source
    from rulelang.parser import parse

    if not source.endswith(TABLE_SUFFIX):  # a table declares nothing
        try:
            bare = parse(text, file=source)
        except ZeiglerError:
            bare = None  # the full parse below reports every error of the file
        if bare is not None:
            require_robot_schema(bare, text, source, schema)
    return parse_source(text, file=source, schema=schema)


def load_species(paths: Sequence[str | Path], schema: Schema) -> tuple[SpeciesSpec, ...]:
    """Read and parse the seed files, one species per file, names distinct.

    Raises:
        ZeiglerError: a file is missing or unreadable, invalid, or two files
            define the same species.
    """
    from rulelang.parser import read_text

    out: list[SpeciesSpec] = []
    for p in paths:
        out.append(parse_species(read_text(p), str(p), schema))
    seen: dict[str, str] = {}
    for s in out:
        if s.name in seen:
            raise ZeiglerError(
                f"{s.source}: species {s.name!r} is already defined by {seen[s.name]}; "
                "give each seed file its own `species NAME` header"
            )
        seen[s.name] = s.source
    return tuple(out)


def representative(name: str, z: Zeigler) -> Representative:
    """A species' representative: its best-so-far set keyed by master rule ids.

    The keys come from the newest history entry when it matches the best set,
    otherwise by looking each rule up in the master set (``-1``: no longer there,
    so no feedback reaches it). Fitness is the best-so-far CR on the 0..1 scale.
    """
    rules: tuple[Rule, ...] = z.best.rules
    keys: tuple[int, ...] | None = None
    entries = z.history.entries
    if entries and len(entries[-1].rule_ids) == len(rules) and entries[-1].rules == rules:
        keys = tuple(entries[-1].rule_ids)
    if keys is None:
        by_key: dict[tuple[object, ...], int] = {}
        for e in z.master:
            by_key.setdefault(rule_key(e.rule), e.rule_id)
        keys = tuple(by_key.get(rule_key(r), -1) for r in rules)
    return Representative(name, rules, keys, max(0.0, float(z.best_cr)) / 100.0)
