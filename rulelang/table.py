"""The dissertation's compact rule table (section 4.4.1): a second format for rules (design.md §1).

A table file::

    # optional comments, and optional header lines as in a rule file
    species avoider
    task avoid
    [speed|sonar_1|sonar_2|sonar_3|sonar_4|sonar_5|sonar_6|sonar_7|o_s_1|o_s_2|o_s_3]/[Δspeed|Δdirection]
    10   220  100  220  100  120  220  220  220  100  220  +5  0
    10*  220  100  140  150  220  180  220  220  220  100  +5  -10
    ·    ·    ·    ·    0-80 ·    ·    ·    ·    ·    ·    -5  +10

* The column line names the sensors before the ``/`` and the action variables
  after it; each name is a schema name, an alias, or a column label (by
  default ``sonar_N`` for ``asonar_N``, ``Δspeed`` for ``change_in_speed`` and
  ``Δdirection``/``Δ-direction`` for ``change_in_angle``). It may be broken over
  lines, as in the dissertation's text.
* Each row is one rule with one action. A sensor cell is a value ``v`` (the
  condition ``[v]``), an interval ``lo-hi`` (``[lo hi]``; the bounds may carry a
  sign: ``-10-10``, ``-10--5``) or ``·`` (no condition on that sensor: don't
  care; ``.`` is read as ``·`` too). An action cell is a value, which may carry a
  sign (``+5``), or ``·`` (the action leaves that variable unset). Cells are
  separated by white space (the writer uses tabs).
* A sensor cell may end in a mark ``*`` or ``#`` (bold face in the dissertation).
  Marks are kept apart from the rules (:class:`Table.marks`); ``zeigler convert``
  turns them into ``# mark *`` comments and back.
* An optional third group ``/[strength]`` holds each rule's strength; it is
  written when some rule's strength is not 0, so no strength is lost.
* ``#`` at the start of a line begins a comment, attached to the row below.

The writer's columns are the schema's sensors that some rule mentions, in schema
order (all of them when no rule mentions one), and all its action variables;
:func:`table_rows` gives them and every rule's cells, for other renderings of the
same table (``zeigler show``). A rule whose action is a sequence of several
actions is not a row: the error names the rule's line.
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

__all__ = [
    "DONT_CARE",
    "Table",
    "TableRows",
    "action_cell",
    "check_table",
    "default_labels",
    "from_table",
    "read_table",
    "sensor_cell",
    "table_rows",
    "to_table",
]

MARKS = "*#"
_SONAR = re.compile(r"asonar_(\d+)")


def default_labels(schema: Schema) -> dict[str, str]:
    """Column labels of the dissertation's table for the names ``schema`` has; a name
    whose label would be another name of the schema is its own label."""
    out: dict[str, str] = {}
    for v in schema.sensors:
        m = _SONAR.fullmatch(v.name)
        out[v.name] = f"sonar_{m.group(1)}" if m else v.name
    for v in schema.actions:
        out[v.name] = {"change_in_speed": "Δspeed", "change_in_angle": "Δdirection"}.get(
            v.name, v.name
        )
    return {name: name if label != name and label in out else label for name, label in out.items()}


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
#: A sensor or action cell's values: ``v`` or ``lo-hi``, each bound optionally signed.
_VALUES = re.compile(r"([+-]?\d+)(?:-([+-]?\d+))?")
#: The don't-care cell the writer writes, and the spellings the reader takes for it.
DONT_CARE = "·"
_DONT_CARE_READ = frozenset({DONT_CARE, "."})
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


@dataclass(frozen=True, slots=True)
class _Cell:
    """A cell as read: its low and high values (None for ``·``), where it starts and
    where its high end starts (0-based columns of the line)."""

    lo: int | None
    hi: int | None
    start: int
    hi_start: int


def _row_values(
    cells: Sequence[re.Match[str]],
    src: str,
    line: int,
    cols: _Columns,
    file: str,
    errors: PendingErrors,
) -> tuple[str, list[_Cell], float] | None:
    """A row's mark, sensor and action cells and strength; None after adding its errors."""
    n_sensors = len(cols.sensors)
    mark = ""
    read: list[_Cell] = []
    bad = False
    for j, m in enumerate(cells[: n_sensors + len(cols.actions)]):
        cell = m.group()
        if j < n_sensors and cell[-1] in MARKS:
            if mark:
                errors.add(_row_error("only one mark per row", file, line, m.end(), src))
                bad = True
            mark = cell[-1]
            cell = cell[:-1]
        column = cols.sensors[j] if j < n_sensors else None
        got = _read_cell(cell, m.group(), m.start(), column)
        if isinstance(got, _Cell):
            read.append(got)
        else:
            errors.add(_row_error(got[0], file, line, got[1] + 1, src))
            bad = True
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
    return None if bad else (mark, read, strength)


def _read_cell(cell: str, written: str, start: int, sensor: str | None) -> _Cell | tuple[str, int]:
    """A cell (its mark removed; ``sensor``: its column's sensor, None for an action
    column) read, or what is wrong with it and where (a 0-based column)."""
    if cell in _DONT_CARE_READ:
        return _Cell(None, None, start, start)
    m = _VALUES.fullmatch(cell)
    if m is None or (sensor is None and m.group(2) is not None):
        what = (
            f"a value, an interval lo-hi or {DONT_CARE} (don't care), optionally marked * or #"
            if sensor is not None
            else f"an integer or {DONT_CARE} (not set)"
        )
        return f"bad cell {clip(written)!r}: expected {what}", start
    for k in (1, 2):
        part = m.group(k)
        digits = len(part.lstrip("+-")) if part is not None else 0
        if digits > MAX_INT_DIGITS:
            return (
                f"the integer {clip(part)} has {digits} digits; numbers have at most "
                f"{MAX_INT_DIGITS}",
                start + m.start(k),
            )
    lo = int(m.group(1))
    if m.group(2) is None:
        return _Cell(lo, lo, start, start)
    hi = int(m.group(2))
    if lo > hi:
        return (
            f"empty interval {clip(cell)} for {sensor}: the low end exceeds the high end",
            start,
        )
    return _Cell(lo, hi, start, start + m.start(2))


def _row_rule(
    cells: Sequence[re.Match[str]],
    read: Sequence[_Cell],
    strength: float,
    line: int,
    cols: _Columns,
    file: str,
    keep: bool,
) -> tuple[Rule, RulePos]:
    """A row's rule (conditions and settings in the AST's order, none for a ``·`` cell) and
    their positions."""
    n_sensors = len(cols.sensors)
    span = Span(file, line, cells[0].start() + 1, line, cells[-1].end() + 1) if keep else None

    def cell_span(j: int) -> Span | None:
        return Span(file, line, cells[j].start() + 1, line, cells[j].end() + 1) if keep else None

    cond_items = []
    for j in cols.sensor_order:  # the AST's order, and the positions with it
        c = read[j]
        if c.lo is None or c.hi is None:
            continue
        at = Pos(line, c.start + 1)
        cond = Condition(cols.sensors[j], c.lo, c.hi, cell_span(j))
        cond_items.append((cond, ConditionPos(at, at, Pos(line, c.hi_start + 1))))
    set_items = []
    for j in cols.action_order:
        c = read[n_sensors + j]
        if c.lo is None:
            continue
        at = Pos(line, c.start + 1)
        setting = Setting(cols.actions[j], c.lo, cell_span(n_sensors + j))
        set_items.append((setting, SettingPos(at, at)))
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
    return RuleSemanticError.at_span(f"rule {index + 1} cannot be a table row: {why}", rule.span)


def sensor_cell(condition: Condition | None) -> str:
    """A sensor cell: ``v`` for ``[v]``, ``lo-hi`` for ``[lo hi]``, ``·`` for no condition."""
    if condition is None:
        return DONT_CARE
    if condition.lo == condition.hi:
        return str(condition.lo)
    return f"{condition.lo}-{condition.hi}"


def action_cell(value: int | None) -> str:
    """An action cell: the value, signed (``+5``, ``0``, ``-10``), or ``·`` when not set."""
    if value is None:
        return DONT_CARE
    return f"+{value}" if value > 0 else str(value)


@dataclass(frozen=True, slots=True)
class TableRows:
    """A rule set as the rows of a table (see the module doc), its cells as text.

    Attributes:
        sensors: the sensor columns' schema names, in schema order.
        actions: the action columns' schema names, in schema order.
        headings: the columns' labels as the column line writes them, sensors then actions.
        cells: each rule's cells, sensor cells then action cells.
        strength: whether the table has the ``/[strength]`` column (some strength is
            not 0); its cells are ``repr(rule.strength)``.
    """

    sensors: tuple[str, ...]
    actions: tuple[str, ...]
    headings: tuple[str, ...]
    cells: tuple[tuple[str, ...], ...]
    strength: bool


def _why_not_a_row(rule: Rule, sensors: frozenset[str], actions: frozenset[str]) -> str | None:
    """Why ``rule`` cannot be a row of a table over these names (None: it can)."""
    unknown = [c.sensor for c in rule.conditions if c.sensor not in sensors]
    if unknown:
        return f"unknown sensor {unknown[0]}"
    empty = [c for c in rule.conditions if c.lo > c.hi]
    if empty:
        return f"{empty[0].sensor} has the empty interval [{empty[0].lo} {empty[0].hi}]"
    if len(rule.actions) != 1:
        n = len(rule.actions)
        return f"it is a sequence of {n} actions" if n else "it has no action"
    settings = rule.actions[0].settings
    extra = [s.variable for s in settings if s.variable not in actions]
    if extra:
        return f"unknown action {extra[0]}"
    return None if settings else "its action sets no variable"


def table_rows(
    rule_set: RuleSet, schema: Schema, *, labels: Mapping[str, str] | None = None
) -> TableRows:
    """The columns and cells of ``rule_set``'s table: the schema's sensors that some rule
    mentions (all of them when none does), in schema order, and all its action variables.
    ``labels`` heads the columns (default: :func:`default_labels`); a name it has no
    label for heads its own column.

    Raises:
        ErrorList / RuleSemanticError: naming every rule that is not a row.
    """
    schema = schema_for(rule_set, schema)
    used = {c.sensor for r in rule_set.rules for c in r.conditions}
    sensors = tuple(n for n in schema.sensor_names if n in used) or schema.sensor_names
    actions = schema.action_names
    known_sensors, known_actions = frozenset(schema.sensor_names), frozenset(actions)
    errors: list[SourceError] = []
    rows: list[tuple[str, ...]] = []
    for i, rule in enumerate(rule_set.rules):
        why = _why_not_a_row(rule, known_sensors, known_actions)
        if why is not None:
            errors.append(_not_a_row(rule, i, why))
            continue
        setting = rule.actions[0].as_dict()
        rows.append(
            tuple(sensor_cell(rule.condition_for(n)) for n in sensors)
            + tuple(action_cell(setting.get(n)) for n in actions)
        )
    raise_errors(errors)
    label = labels if labels is not None else default_labels(schema)
    return TableRows(
        sensors,
        actions,
        tuple(label.get(n, n) for n in (*sensors, *actions)),
        tuple(rows),
        any(r.strength != 0.0 for r in rule_set.rules),
    )


def to_table(
    rule_set: RuleSet,
    schema: Schema,
    *,
    marks: Sequence[str] | None = None,
    comments: FileComments | Mapping[int, Sequence[str]] | None = None,
    labels: Mapping[str, str] | None = None,
) -> str:
    """Write ``rule_set`` as a table (see the module doc and :func:`table_rows`),
    tab-separated; ``marks[i]`` follows row ``i``'s first cell.

    Raises:
        ErrorList / RuleSemanticError: naming every rule that is not a row.
    """
    rows = table_rows(rule_set, schema, labels=labels)
    if isinstance(comments, FileComments):
        fc = comments
    else:
        fc = FileComments(rules={k: tuple(v) for k, v in (comments or {}).items()})
    out: list[str] = [f"# {c}" if c else "#" for c in fc.preamble]
    head = format_header(rule_set.header, rule_set.sensors, rule_set.actions)
    if head:
        out.append(head)
    n = len(rows.sensors)
    columns = "[" + "|".join(rows.headings[:n]) + "]/[" + "|".join(rows.headings[n:]) + "]"
    out.append(columns + ("/[strength]" if rows.strength else ""))
    for i, (rule, cells) in enumerate(zip(rule_set.rules, rows.cells, strict=True)):
        out.extend(f"# {c}" if c else "#" for c in fc.rules.get(i, ()))
        row = list(cells)
        if marks is not None and i < len(marks) and marks[i]:
            if marks[i] not in MARKS:
                raise ErrorList([_not_a_row(rule, i, f"mark {marks[i]!r} is not one of {MARKS}")])
            row[0] += marks[i]
        if rows.strength:
            row.append(repr(rule.strength))
        out.append("\t".join(row))
    out.extend(f"# {c}" if c else "#" for c in fc.trailer)
    return "\n".join(out) + "\n"
