"""`zeigler show RUN`: a run directory's configuration, progress and best rules.

Reads only; never writes to the run directory. The best rules are printed as
the dissertation's section 4.4.1 table (``--format rules``: in the rule
language), highlighted when the output is a terminal.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rulelang.ast import Condition, Rule, RuleSet
from rulelang.errors import ZeiglerError
from zeigler.cli._args import output_console

if TYPE_CHECKING:
    from rulelang.schema import Schema
    from zeigler.run import RunSpec
    from zeigler.rundir import RunDirectory

HELP = "summarise a run directory: configuration, generations done, CR per species, best rules"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", metavar="RUN", help="a run directory made by zeigler evolve")
    parser.add_argument(
        "--format",
        choices=["table", "rules"],
        default="table",
        help="best rules as the section 4.4.1 table (default) or in the rule language",
    )


def _last_lines(lines: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    last: dict[str, dict[str, Any]] = {}
    for line in lines:
        if isinstance(line, dict) and "species" in line:
            last[str(line["species"])] = line
    return last


def rule_table(rs: RuleSet, schema: Schema) -> Any:
    """The rules as the section 4.4.1 table (docs/language.md §6), as a rich table.

    Columns and cells are :func:`rulelang.table.table_rows`' (those ``zeigler convert
    --to table`` writes), each column headed by its name in the rule language rather
    than the dissertation's label, then the strength. Don't-care cells and 220 (nothing
    seen) are dimmed, intervals highlighted. A later step of an action sequence, which
    no table row holds, gets a row of its own below: ``and then`` and its action cells.
    """
    from rich.table import Table
    from rich.text import Text

    from rulelang.table import table_rows

    steps = [(r, k) for r in rs.rules for k in range(len(r.actions))]
    one_step = rs.with_rules(Rule(r.conditions, (r.actions[k],)) for r, k in steps)
    rows = table_rows(one_step, schema, labels={})  # no labels: each name heads its column
    n = len(rows.sensors)
    nothing = {v.domain.extra[0] for v in schema.sensors if len(v.domain.extra) == 1}
    table = Table(show_edge=False, pad_edge=False, box=None, header_style="bold")
    for j, heading in enumerate(rows.headings):
        if j < n:
            table.add_column(heading, justify="right")
        else:
            table.add_column(("/ " if j == n else "") + heading, justify="right", style="cyan")
    table.add_column("strength", justify="right", style="green")
    for (r, k), cells in zip(steps, rows.cells, strict=True):
        if k:
            table.add_row(*[""] * (n - 1), Text("and then", style="dim"), *cells[n:], "")
            continue
        styled = [
            Text(cell, style=_style(r.condition_for(name), nothing))
            for name, cell in zip(rows.sensors, cells, strict=False)
        ]
        table.add_row(*styled, *cells[n:], f"{r.strength:g}")
    return table


def _style(c: Condition | None, nothing: set[int]) -> str:
    """A sensor cell's style: dim for don't care and nothing seen, yellow for an interval."""
    if c is None or (c.lo == c.hi and c.lo in nothing):
        return "dim"
    return "yellow" if c.lo != c.hi else ""


def _highlight(text: str) -> Any:
    """Rule-language text highlighted with the project's Pygments lexer."""
    from rich.syntax import Syntax

    from rulelang.lexer import RuleLexer

    return Syntax(text, RuleLexer(), theme="ansi_dark", background_color="default")


def _checked(rd: RunDirectory) -> tuple[RunSpec, dict[str, Any] | None]:
    """The run's configuration and checkpoint (None before the first generation), both
    checked as ``zeigler evolve --resume`` checks them (``zeigler.run``), nothing written."""
    from zeigler.run import RunSpec, checked_config

    spec = RunSpec.from_json(checked_config(rd), str(rd.run_file))
    if not rd.has_checkpoint():
        return spec, None
    ck = rd.read_checkpoint()
    spec.check_checkpoint(ck, rd.checkpoint_file)
    return spec, ck


def _configuration_line(spec: RunSpec, lines: list[dict[str, Any]]) -> str:
    """The run's seed, its learner and the learner's sizes; for the racing learner also
    the robot-steps run so far (``history.jsonl``)."""
    z = spec.zeigler
    if z.model == "racing":
        rc = z.racing
        steps = sum(int(x.get("steps", 0)) for x in lines)
        return (
            f"seed {spec.seed}; model racing; screening pool {rc.screen_problems}, "
            f"confirmation pool {rc.confirm_problems}; race "
            f"{rc.episodes} episodes a generation; {steps:,} robot-steps so far"
        )
    return (
        f"seed {spec.seed}; model {z.model}; population {z.max_population}; "
        f"problem space {z.problem_space_size}; problems {z.problems} "
        f"(re-test {z.retest_problems})"
    )


def run(args: argparse.Namespace) -> int:
    from rich.table import Table

    from rulelang.parser import parse, read_text
    from zeigler.robot_schema import robot_schema
    from zeigler.rundir import RunDirectory
    from zeigler.species import COLLABORATION

    path = Path(args.run_dir)
    if not path.is_dir():
        what = "not a directory" if path.exists() else "no such run directory"
        raise ZeiglerError(f"{path}: {what}")
    rd = RunDirectory.open(path)
    spec, ck = _checked(rd)
    lines: list[dict[str, Any]] = []
    generation = 0
    planned = spec.generations
    if ck is not None:
        lines = list(ck["history_lines"])
        generation = int(ck["coevolution"]["generation"])
        resumed = ck.get("planned_generations")  # a resume may extend the plan
        if resumed is not None:
            planned = int(resumed)
    species = [(s.name, s.task, s.source) for s in spec.species]
    console = output_console()  # a pipe or file gets wide lines, a terminal its own width
    plural = "" if planned == 1 else "s"
    console.print(f"[bold]{rd.path}[/bold]: {generation} of {planned} generation{plural} done")
    console.print(_configuration_line(spec, lines))
    last = _last_lines(lines)
    table = Table(title="species")
    for col in ("species", "task", "seed file", "best-so-far CR", "last CR", "rules", "master"):
        table.add_column(
            col, justify="right" if "CR" in col or col in ("rules", "master") else "left"
        )
    names = list(species)
    if len(species) > 1:
        names.append((COLLABORATION, "combined", "(merged)"))
    schema = robot_schema()
    parsed: dict[str, Any] = {}
    for name, _task, _file in names:
        rule_file = rd.member(f"{name}.rule")
        if rule_file.is_file():
            text = read_text(rule_file)
            parsed[name] = (text, parse(text, file=str(rule_file), schema=schema))
    for name, task, file in names:
        file = Path(file).name
        line = last.get(name, {})
        best = line.get("best_cr")
        cr = line.get("cr")
        size = str(len(parsed[name][1].rules)) if name in parsed else "-"
        table.add_row(
            name,
            task,
            file,
            "-" if best is None else f"{float(best):.1f}",
            "-" if cr is None else f"{float(cr):.1f}",
            size,
            str(line.get("master_size", "-")),
        )
    console.print(table)
    for name, _task, _file in names:
        if name not in parsed:
            continue
        text, rs = parsed[name]
        console.rule(f"{name}.rule")
        if args.format == "rules":
            console.print(_highlight(text))
        else:
            console.print(rule_table(rs, schema))
    return 0
