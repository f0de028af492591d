"""The dissertation's compact rule table (section 4.4.1): a second format for rules (design.md §1).

A table file::

    # optional comments, and optional header lines as in a rule file
    species avoider
    task avoid
    [speed|sonar_1|sonar_2|sonar_3|sonar_4|sonar_5|sonar_6|sonar_7|o_s_1|o_s_2|o_s_3]/[Δspeed|Δdirection]
    10   220  100  220  100  120  220  220  220  100  220  +5  0
    10*  220  100  140  150  220  180  220  220  220  100  +5  -10

* The column line names the sensors before the ``/`` and the action variables
  after it; each name is a schema name, an alias, or a column label (by
  default ``sonar_N`` for ``asonar_N``, ``Δspeed`` for ``change_in_speed`` and
  ``Δdirection``/``Δ-direction`` for ``change_in_angle``). It may be broken over
  lines, as in the dissertation's text.
* Each row is one rule: an exact value for every sensor column (a condition
  ``[v]``) and one action setting every action column. Cells are separated by
  white space; action values may carry a sign (``+5``).
* A cell may end in a mark ``*`` or ``#`` (bold face in the dissertation). Marks
  are kept apart from the rules (:class:`Table.marks`); ``zeigler convert``
  turns them into ``# mark *`` comments and back.
* An optional third group ``/[strength]`` holds each rule's strength; it is
  written when some rule's strength is not 0, so no strength is lost.
* ``#`` at the start of a line begins a comment, attached to the row below.

A rule that is not a row (an interval, a sensor left out, a sequence of
actions, an action that leaves a column unset) cannot be exported: the error
names the rule's line.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from rulelang.ast import Action, Condition, Rule, RuleSet, Setting, Span, natural_key
from rulelang.errors import ErrorList, RuleSemanticError, RuleSyntaxError, SourceError, clip
from rulelang.limits import MAX_INT_DIGITS
from rulelang.parser import CheckResult, parse_with_comments
from rulelang.printer import FileComments, format_header
from rulelang.schema import Schema
from rulelang.source import ErrorLog, PendingErrors
from rulelang.validate import (
    ActionPos,
    ConditionPos,
    Pos,
    RulePos,
    SettingPos,
    SourceMap,
    _Reporter,
    check_header,
    check_rule,
    raise_errors,
    schema_for,
)

__all__ = ["Table", "check_table", "default_labels", "from_table", "read_table", "to_table"]

MARKS = "*#"
_SONAR = re.compile(r"asonar_(\d+)")


def default_labels(schema: Schema) -> dict[str, str]:
    """Column labels of the dissertation's table for the names ``schema`` has."""
    out: dict[str, str] = {}
    for v in schema.sensors:
        m = _SONAR.fullmatch(v.name)
        out[v.name] = f"sonar_{m.group(1)}" if m else v.name
    for v in schema.actions:
        out[v.name] = {"change_in_speed": "Δspeed", "change_in_angle": "Δdirection"}.get(
            v.name, v.name
        )
    return out


@dataclass(frozen=True, slots=True)
class Table:
    """A table read from text: the rules, each row's mark (``""`` for none), the comments."""

    rule_set: RuleSet
    marks: tuple[str, ...] = ()
    comments: FileComments = field(default_factory=FileComments)


def _norm(label: str) -> str:
    label = label.strip()
    if label.startswith(("Δ-", "Δ_")):
        label = "Δ" + label[2:]
    return label


def _resolver(schema: Schema, labels: Mapping[str, str]) -> dict[str, str]:
    """Map every accepted column label to a canonical schema name."""
    names: dict[str, str] = {}
    for v in (*schema.sensors, *schema.actions):
        names[v.name] = v.name
    for alias, canon in schema.aliases.items():
        names[alias] = canon
    for canon, label in labels.items():
        names[_norm(label)] = canon
    # The dissertation's Δ-name for a variable named change_in_X, and Δ for aliases.
    for name, canon in list(names.items()):
        if name.startswith("change_in_"):
            names.setdefault("Δ" + name[len("change_in_") :], canon)
    return names


def _row_error(
    msg: str, file: str, line: int, col: int, src: str, *, hint: str | None = None
) -> RuleSyntaxError:
    return RuleSyntaxError(msg, file=file, line=line, column=col, source_line=src, hint=hint)


_CELL = re.compile(r"\S+")
_NUMBER = re.compile(r"[+-]?\d+")
_FLOAT = re.compile(r"[+-]?\d+(\.\d+)?([eE][+-]?\d+)?")


def read_table(
    text: str,
    schema: Schema,
    *,
    file: str = "<string>",
    labels: Mapping[str, str] | None = None,
) -> Table:
    """Read a table (see the module doc) into rules checked against ``schema``.

    Raises:
        RuleSyntaxError: a malformed column line or row (with its position).
        ErrorList: several errors, e.g. values off the schema's domains (the first
            ``MAX_ERRORS`` by position, and the count of all).
    """
    table, log = _read(text, schema, file=file, labels=labels, keep=True)
    if log.total == 1 and log.kept:
        raise log.kept[0]
    if log.total:
        raise ErrorList(log.kept, log.total)
    return table


def check_table(
    text: str,
    schema: Schema,
    *,
    file: str = "<string>",
    labels: Mapping[str, str] | None = None,
) -> CheckResult:
    """Every error of a table (the first ``MAX_ERRORS``, and their count) and its number of
    rows, holding no rule: memory follows one row."""
    try:
        table, log = _read(text, schema, file=file, labels=labels, keep=False)
    except SourceError as e:  # the column line or the header: the rows cannot be read
        return CheckResult((e,), 1, 0)
    return CheckResult(tuple(log.kept), log.total, len(table.marks))


@dataclass(frozen=True, slots=True)
class _Columns:
    """A table's column line: the sensor and action columns (schema names, in column
    order), whether a strength column follows, where the line starts (1-based) and the
    index of the first line after it; the columns in the AST's order."""

    sensors: tuple[str, ...]
    actions: tuple[str, ...]
    has_strength: bool
    line: int
    end: int
    sensor_order: tuple[int, ...]
    action_order: tuple[int, ...]

    @property
    def n_cells(self) -> int:
        return len(self.sensors) + len(self.actions) + (1 if self.has_strength else 0)


def _read(
    text: str,
    schema: Schema,
    *,
    file: str,
    labels: Mapping[str, str] | None,
    keep: bool,
) -> tuple[Table, ErrorLog]:
    """The table's rules (none unless ``keep``; a mark per row either way) and its row
    errors; raises the first error of its header or column line."""
    lines = [ln.rstrip("\r") for ln in text.split("\n")]
    k = _column_line_start(lines, file)
    head_rs, head_comments, schema = _preamble(lines, k, schema, file)
    cols = _column_line(lines, k, schema, labels, file)
    # Rows, each checked as it is read (the first MAX_ERRORS errors held, all counted).
    rules: list[Rule] = []
    marks: list[str] = []
    pending: list[str] = []
    per_rule: dict[int, tuple[str, ...]] = {}
    log = ErrorLog()
    errors = log.pending()
    rep = _Reporter(SourceMap(file, lines, ()), errors)
    names = check_header(RuleSet((), head_rs.header, head_rs.sensors, head_rs.actions), schema, rep)
    for i in range(cols.end, len(lines)):
        stripped = lines[i].strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            body = stripped[1:]
            pending.append(body[1:] if body.startswith(" ") else body)
            continue
        row = _read_row(lines[i], i + 1, cols, file, errors, keep)
        if row is None:
            continue
        rule, position, mark = row
        if pending:
            per_rule[len(marks)] = tuple(pending)
            pending = []
        checked = check_rule(len(marks), rule, position, names, rep)
        if keep:
            rules.append(checked)
        marks.append(mark)
    log.commit(errors)
    rs = RuleSet(tuple(rules), head_rs.header, head_rs.sensors, head_rs.actions)
    # Everything above the column line is the preamble (a rule-less head puts
    # its comments after the header lines in the trailer).
    preamble = head_comments.preamble + head_comments.trailer
    comments = FileComments(preamble, per_rule, tuple(pending))
    return Table(rs, tuple(marks), comments), log


def _column_line_start(lines: Sequence[str], file: str) -> int:
    """Index of the column line's first line (the first starting with ``[``)."""
    k = 0
    while k < len(lines) and not lines[k].lstrip().startswith("["):
        k += 1
    if k == len(lines):
        raise _row_error(
            "no column line: a table starts with a line such as "
            "[speed|sonar_1|…]/[Δspeed|Δdirection]",
            file,
            1,
            1,
            lines[0] if lines else "",
        )
    return k


def _preamble(
    lines: Sequence[str], k: int, schema: Schema, file: str
) -> tuple[RuleSet, FileComments, Schema]:
    """The lines above the column line (comments, species/task, declarations): their
    header and comments, and the schema the declarations make of ``schema``."""
    head_rs, head_comments = parse_with_comments("\n".join(lines[:k]), file=file)
    if head_rs.rules:
        r = head_rs.rules[0]
        raise _row_error(
            "a table holds rules only as rows below its column line",
            file,
            r.span.line if r.span else 1,
            r.span.column if r.span else 1,
            lines[(r.span.line if r.span else 1) - 1],
        )
    try:
        return head_rs, head_comments, schema_for(head_rs, schema)
    except RuleSemanticError as e:
        ok = 0 < e.line <= len(lines)
        raise RuleSemanticError(
            e.message,
            file=file,
            line=e.line,
            column=e.column,
            source_line=lines[e.line - 1] if ok else None,
            hint=e.hint,
        ) from None


def _column_line(
    lines: Sequence[str], k: int, schema: Schema, labels: Mapping[str, str] | None, file: str
) -> _Columns:
    """The column line starting at ``lines[k]``, possibly broken over several lines."""
    start_line = k + 1
    header = lines[k].strip()
    while header.count("[") > header.count("]") or header.endswith(("/", "|", "-")):
        k += 1
        if k >= len(lines):
            raise _row_error("unfinished column line", file, start_line, 1, lines[start_line - 1])
        header += lines[k].strip()
    groups = re.fullmatch(r"\[([^\]]*)\]/\[([^\]]*)\](?:/\[([^\]]*)\])?", header.replace(" ", ""))
    if groups is None:
        raise _row_error(
            "bad column line: expected [sensor|…]/[action|…], optionally /[strength]",
            file,
            start_line,
            1,
            lines[start_line - 1],
        )
    resolve = _resolver(schema, labels if labels is not None else default_labels(schema))
    src = lines[start_line - 1]
    sensors = _column_names(groups.group(1), resolve, schema, False, file, start_line, src)
    actions = _column_names(groups.group(2), resolve, schema, True, file, start_line, src)
    has_strength = groups.group(3) is not None
    if has_strength and groups.group(3) != "strength":
        raise _row_error("the third column group must be [strength]", file, start_line, 1, src)
    return _Columns(
        sensors,
        actions,
        has_strength,
        start_line,
        k + 1,
        tuple(sorted(range(len(sensors)), key=lambda j: natural_key(sensors[j]))),
        tuple(sorted(range(len(actions)), key=lambda j: natural_key(actions[j]))),
    )


def _column_names(
    part: str,
    resolve: Mapping[str, str],
    schema: Schema,
    actions: bool,
    file: str,
    line: int,
    src: str,
) -> tuple[str, ...]:
    """The schema names of one column group's labels (``|``-separated), each once."""
    pool = set(schema.action_names if actions else schema.sensor_names)
    what = "action" if actions else "sensor"
    out: list[str] = []
    for label in part.split("|"):
        name = resolve.get(_norm(label))
        if name is None or name not in pool:
            col = src.find(label) + 1 if label else 1
            suggestion = schema.suggest(label, actions=actions)
            raise RuleSemanticError(
                f"unknown {what} column {label!r}",
                file=file,
                line=line,
                column=max(col, 1),
                source_line=src,
                hint=f"did you mean {suggestion}?" if suggestion else None,
            )
        if name in out:
            raise RuleSemanticError(
                f"column {label!r} appears twice", file=file, line=line, column=1, source_line=src
            )
        out.append(name)
    return tuple(out)


def _read_row(
    src: str, line: int, cols: _Columns, file: str, errors: PendingErrors, keep: bool
) -> tuple[Rule, RulePos, str] | None:
    """One row's rule (spans only if ``keep``: checking needs positions, not spans), its
    positions and its mark; None when the row has errors (added to ``errors``)."""
    cells = list(_CELL.finditer(src))
    n_cells = cols.n_cells
    if len(cells) != n_cells:
        errors.add(
            _row_error(
                f"row has {len(cells)} cell{'' if len(cells) == 1 else 's'}, "
                f"expected {n_cells} "
                f"({len(cols.sensors)} sensors, {len(cols.actions)} actions"
                + (", strength)" if cols.has_strength else ")"),
                file,
                line,
                cells[n_cells].start() + 1 if len(cells) > n_cells else len(src.rstrip()) + 1,
                src,
            )
        )
        return None
    read = _row_values(cells, src, line, cols, file, errors)
    if read is None:
        return None
    mark, values, strength = read
    rule, position = _row_rule(cells, values, strength, line, cols, file, keep)
    return rule, position, mark


def _row_values(
    cells: Sequence[re.Match[str]],
    src: str,
    line: int,
    cols: _Columns,
    file: str,
    errors: PendingErrors,
) -> tuple[str, list[int], float] | None:
    """A row's mark, cell values and strength; None after adding its errors."""
    n_sensors = len(cols.sensors)
    mark = ""
    values: list[int] = []
    bad = False
    for j, m in enumerate(cells[: n_sensors + len(cols.actions)]):
        cell = m.group()
        if j < n_sensors and cell[-1] in MARKS:
            if mark:
                errors.add(_row_error("only one mark per row", file, line, m.end(), src))
                bad = True
            mark = cell[-1]
            cell = cell[:-1]
        problem = _cell_problem(cell, m.group(), j < n_sensors)
        if problem is not None:
            errors.add(_row_error(problem, file, line, m.start() + 1, src))
            bad = True
            continue
        values.append(int(cell))
    strength = 0.0
    if cols.has_strength:
        m = cells[-1]
        if not _FLOAT.fullmatch(m.group()):
            errors.add(
                _row_error(f"bad strength {clip(m.group())!r}", file, line, m.start() + 1, src)
            )
            bad = True
        else:
            strength = float(m.group())
    return None if bad else (mark, values, strength)


def _cell_problem(cell: str, written: str, sensor: bool) -> str | None:
    """What is wrong with an integer cell (its mark removed), or None."""
    if not _NUMBER.fullmatch(cell):
        return f"bad cell {clip(written)!r}: expected an integer" + (
            " (optionally marked * or #)" if sensor else ""
        )
    digits = len(cell.lstrip("+-"))
    if digits > MAX_INT_DIGITS:
        return (
            f"the integer {clip(cell)} has {digits} digits; numbers have at most {MAX_INT_DIGITS}"
        )
    return None


def _row_rule(
    cells: Sequence[re.Match[str]],
    values: Sequence[int],
    strength: float,
    line: int,
    cols: _Columns,
    file: str,
    keep: bool,
) -> tuple[Rule, RulePos]:
    """A row's rule (conditions and settings in the AST's order) and their positions."""
    n_sensors = len(cols.sensors)
    span = Span(file, line, cells[0].start() + 1, line, cells[-1].end() + 1) if keep else None
    cond_items = []
    for j in cols.sensor_order:  # the AST's order, and the positions with it
        c, v = cells[j], values[j]
        at = Pos(line, c.start() + 1)
        cspan = Span(file, line, c.start() + 1, line, c.end() + 1) if keep else None
        cond_items.append((Condition(cols.sensors[j], v, v, cspan), ConditionPos(at, at, at)))
    set_items = []
    for j in cols.action_order:
        c, v = cells[n_sensors + j], values[n_sensors + j]
        at = Pos(line, c.start() + 1)
        sspan = Span(file, line, c.start() + 1, line, c.end() + 1) if keep else None
        set_items.append((Setting(cols.actions[j], v, sspan), SettingPos(at, at)))
    first_action = Pos(line, cells[n_sensors].start() + 1)
    position = RulePos(
        Pos(line, cells[0].start() + 1),
        first_action,
        tuple(p for _, p in cond_items),
        (ActionPos(first_action, tuple(p for _, p in set_items)),),
        Pos(line, cells[-1].start() + 1) if cols.has_strength else None,
    )
    action = Action(tuple(st for st, _ in set_items), span)
    rule = Rule(tuple(c for c, _ in cond_items), (action,), strength, span)
    return rule, position


def from_table(
    text: str,
    schema: Schema,
    *,
    file: str = "<string>",
    labels: Mapping[str, str] | None = None,
) -> RuleSet:
    """The rules of a table (see :func:`read_table`; marks and comments dropped)."""
    return read_table(text, schema, file=file, labels=labels).rule_set


def _not_a_row(rule: Rule, index: int, why: str) -> RuleSemanticError:
    where = rule.span
    return RuleSemanticError(
        f"rule {index + 1} cannot be a table row: {why}",
        file=where.file if where else "<rules>",
        line=where.line if where else 0,
        column=where.column if where else 0,
    )


def _signed(v: int) -> str:
    return f"+{v}" if v > 0 else str(v)


def to_table(
    rule_set: RuleSet,
    schema: Schema,
    *,
    marks: Sequence[str] | None = None,
    comments: FileComments | Mapping[int, Sequence[str]] | None = None,
    labels: Mapping[str, str] | None = None,
) -> str:
    """Write ``rule_set`` as a table (see the module doc), tab-separated.

    Columns are the schema's sensors that some rule mentions (all of them for
    an empty set) and its action variables, in schema order.

    Raises:
        ErrorList / RuleSemanticError: naming every rule that is not a row.
    """
    schema = schema_for(rule_set, schema)
    used = {c.sensor for r in rule_set.rules for c in r.conditions}
    sensors = [n for n in schema.sensor_names if n in used] or list(schema.sensor_names)
    actions = list(schema.action_names)
    unknown = sorted(used - set(schema.sensor_names))
    errors: list[SourceError] = []
    rows: list[list[str]] = []
    for i, rule in enumerate(rule_set.rules):
        if unknown and any(c.sensor in unknown for c in rule.conditions):
            errors.append(_not_a_row(rule, i, f"unknown sensor {unknown[0]}"))
            continue
        conds = {c.sensor: c for c in rule.conditions}
        missing = [n for n in sensors if n not in conds]
        intervals = [c.sensor for c in rule.conditions if c.lo != c.hi]
        if missing:
            errors.append(_not_a_row(rule, i, f"it leaves out {', '.join(missing)}"))
            continue
        if intervals:
            errors.append(_not_a_row(rule, i, f"{intervals[0]} is an interval, not one value"))
            continue
        if len(rule.actions) != 1:
            errors.append(_not_a_row(rule, i, f"it is a sequence of {len(rule.actions)} actions"))
            continue
        setting = rule.actions[0].as_dict()
        unset = [n for n in actions if n not in setting]
        extra = [n for n in setting if n not in actions]
        if unset or extra:
            what = f"it does not set {', '.join(unset)}" if unset else f"unknown action {extra[0]}"
            errors.append(_not_a_row(rule, i, what))
            continue
        row = [str(conds[n].lo) for n in sensors] + [_signed(setting[n]) for n in actions]
        rows.append(row)
    raise_errors(errors)
    if isinstance(comments, FileComments):
        fc = comments
    else:
        fc = FileComments(rules={k: tuple(v) for k, v in (comments or {}).items()})
    label = labels if labels is not None else default_labels(schema)
    with_strength = any(r.strength != 0.0 for r in rule_set.rules)
    out: list[str] = [f"# {c}" if c else "#" for c in fc.preamble]
    head = format_header(rule_set.header, rule_set.sensors, rule_set.actions)
    if head:
        out.append(head)
    columns = (
        "["
        + "|".join(label.get(n, n) for n in sensors)
        + "]/["
        + "|".join(label.get(n, n) for n in actions)
        + "]"
    )
    out.append(columns + ("/[strength]" if with_strength else ""))
    for i, (rule, row) in enumerate(zip(rule_set.rules, rows, strict=True)):
        out.extend(f"# {c}" if c else "#" for c in fc.rules.get(i, ()))
        if marks is not None and i < len(marks) and marks[i]:
            if marks[i] not in MARKS:
                raise ErrorList([_not_a_row(rule, i, f"mark {marks[i]!r} is not one of {MARKS}")])
            row = [row[0] + marks[i], *row[1:]]
        if with_strength:
            row = [*row, repr(rule.strength)]
        out.append("\t".join(row))
    out.extend(f"# {c}" if c else "#" for c in fc.trailer)
    return "\n".join(out) + "\n"
