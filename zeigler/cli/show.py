"""`zeigler show RUN`: a run directory's configuration, progress and best rules.

Reads only; never writes to the run directory. The best rules are printed as
the dissertation's section 4.4.1 table (``--format rules``: in the rule
language), highlighted when the output is a terminal.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from rulelang.errors import ZeiglerError
from zeigler.cli._args import output_console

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


def rule_table(rs: Any, schema: Any) -> Any:
    """The rules in the dissertation's section 4.4.1 layout, as a rich table.

    One column per sensor, then ``/`` and one per action, each headed by its name
    in the rule language (``speed asonar_1 … o_s_3 / change_in_speed
    change_in_angle``; the internal sensors only when a rule uses them), then the
    strength. A cell holds the exact value, ``lo-hi`` for an interval, ``·`` for
    don't care; 220 (nothing seen) is dimmed. Action sequences show their steps
    separated by ``;``.
    """
    from rich.table import Table
    from rich.text import Text

    used = {c.sensor for r in rs.rules for c in r.conditions}
    internal = {"last_turn", "time", "steps"}
    sensors = [n for n in schema.sensor_names if n not in internal or n in used]
    nothing = {v.domain.extra[0] for v in schema.sensors if len(v.domain.extra) == 1}
    table = Table(show_edge=False, pad_edge=False, box=None, header_style="bold")
    for n in sensors:
        table.add_column(n, justify="right")
    for k, n in enumerate(schema.action_names):
        table.add_column(("/ " if k == 0 else "") + n, justify="right", style="cyan")
    table.add_column("strength", justify="right", style="green")
    for r in rs.rules:
        cells: list[Any] = []
        for n in sensors:
            c = r.condition_for(n)
            if c is None:
                cells.append(Text("·", style="dim"))
            elif c.lo == c.hi:
                cells.append(Text(str(c.lo), style="dim" if c.lo in nothing else ""))
            else:
                cells.append(Text(f"{c.lo}-{c.hi}", style="yellow"))
        for n in schema.action_names:
            vals = [a.as_dict().get(n) for a in r.actions]
            cells.append(
                "; ".join("·" if v is None else (f"+{v}" if v > 0 else str(v)) for v in vals)
            )
        cells.append(f"{r.strength:g}")
        table.add_row(*cells)
    return table


def _highlight(text: str) -> Any:
    """Rule-language text highlighted with the project's Pygments lexer."""
    from rich.syntax import Syntax

    from rulelang.lexer import RuleLexer

    return Syntax(text, RuleLexer(), theme="ansi_dark", background_color="default")


def _checked(rd: Any) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """The run's configuration and checkpoint (None before the first generation), both
    checked as ``zeigler evolve --resume`` checks them (zeigler.runcheck)."""
    from zeigler.cli.evolve import CHECKPOINT_VERSION, _sim_from_json, checked_config
    from zeigler.config import ZeiglerConfig
    from zeigler.robot_schema import robot_schema
    from zeigler.runcheck import RunFacts, check_checkpoint
    from zeigler.species import parse_species

    cfg = checked_config(rd)
    where = str(rd.run_file)
    if not rd.has_checkpoint():
        return cfg, None
    ck = rd.read_checkpoint()
    if ck.get("version") != CHECKPOINT_VERSION:
        raise ZeiglerError(
            f"{rd.checkpoint_file}: not a checkpoint of this version "
            f"(expected {CHECKPOINT_VERSION!r})"
        )
    sim = _sim_from_json(cfg["sim"])
    schema = robot_schema(sim)
    try:
        species = [parse_species(s["text"], s["file"], schema) for s in cfg["species"]]
        zeigler = ZeiglerConfig.from_json(cfg["zeigler"]).to_json()
    except ZeiglerError as e:
        raise ZeiglerError(f"{where}: {e.format()}") from None
    facts = RunFacts(
        tuple(s.name for s in species),
        {s.name: s.seed.rules for s in species},
        int(cfg["seed"]),
        zeigler,
        schema,
    )
    check_checkpoint(ck, facts, str(rd.checkpoint_file))
    return cfg, ck


def _configuration_line(seed: Any, z: dict[str, Any], lines: list[dict[str, Any]]) -> str:
    """The run's learner and its sizes, as ``config.json`` gives them; for the racing
    learner also the robot-steps run so far (``history.jsonl``)."""
    if z.get("model") == "racing":
        rc = z.get("racing", {})
        steps = sum(int(x.get("steps", 0)) for x in lines)
        return (
            f"seed {seed}; model racing; screening pool {rc.get('screen_problems')}, "
            f"confirmation pool {rc.get('confirm_problems')}; race "
            f"{rc.get('episodes')} episodes a generation; {steps:,} robot-steps so far"
        )
    return (
        f"seed {seed}; model {z.get('model')}; population {z.get('max_population')}; "
        f"problem space {z.get('problem_space_size')}; problems {z.get('problems')} "
        f"(re-test {z.get('retest_problems')})"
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
    cfg, ck = _checked(rd)
    lines: list[dict[str, Any]] = []
    generation = 0
    resumed_plan: Any = None
    if ck is not None:
        lines = list(ck["history_lines"])
        generation = int(ck["coevolution"]["generation"])
        resumed_plan = ck.get("planned_generations")  # a resume may extend the plan
    species = [(str(s["name"]), str(s["task"]), str(s["file"])) for s in cfg["species"]]
    z = cfg["zeigler"]
    seed = cfg["seed"]
    planned = int(cfg["generations"])

    if resumed_plan is not None:
        planned = int(resumed_plan)
    console = output_console()  # a pipe or file gets wide lines, a terminal its own width
    plural = "" if planned == 1 else "s"
    console.print(f"[bold]{rd.path}[/bold]: {generation} of {planned} generation{plural} done")
    console.print(_configuration_line(seed, z, lines))
    last = _last_lines(lines)
    table = Table(title="species")
    for col in ("species", "task", "seed file", "best-so-far CR", "last CR", "rules", "master"):
        table.add_column(
            col, justify="right" if "CR" in col or col in ("rules", "master") else "left"
        )
    names = [(n, t, f) for n, t, f in species]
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
