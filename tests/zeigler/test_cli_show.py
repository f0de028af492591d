"""`zeigler show RUN`: summary of a run directory, best rules as the rule table, bad input."""

from __future__ import annotations

import io
import json
import shutil
from pathlib import Path

import pytest
from rich.console import Console

from rulelang.parser import parse, parse_file
from rulelang.table import table_rows
from zeigler.cli import main
from zeigler.cli.show import rule_table
from zeigler.robot_schema import robot_schema

ROOT = Path(__file__).resolve().parents[2]
SEEDS = [str(ROOT / "rules" / "avoid.rule"), str(ROOT / "rules" / "track.rule")]
#: species names from the seed files' headers
AVOID, TRACK = (
    next(ln.split()[1] for ln in Path(p).read_text().splitlines() if ln.startswith("species "))
    for p in SEEDS
)
TINY = ["--population", "50", "--problems", "3", "--retest", "3", "--generations", "2"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("show") / "run"
    assert main(["evolve", *SEEDS, *TINY, "--out", str(out), "--quiet"]) == 0
    return out


def snapshot(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir())}


def test_summary_and_best_rules(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    before = snapshot(run_dir)
    assert main(["show", str(run_dir)]) == 0
    out = capsys.readouterr().out
    assert "2 of 2 generations done" in out
    assert "seed 1" in out and "model racing" in out and "screening pool 3" in out
    for name in ("avoid", "track", "collaboration"):
        assert name in out and f"{name}.rule" in out
    last = {}
    for line in (run_dir / "history.jsonl").read_text().splitlines():
        d = json.loads(line)
        last[d["species"]] = d
    assert f"{last[AVOID]['best_cr']:.1f}" in out
    assert "\x1b" not in out  # not a terminal: no escape codes
    assert snapshot(run_dir) == before  # show only reads


def test_best_rules_as_the_rule_table(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The columns and cells ``zeigler convert --to table`` writes, headed by the rule
    language's names, then the strength."""
    rs = parse_file(run_dir / f"{TRACK}.rule")
    rows = table_rows(rs, robot_schema(), labels={})
    # only the sensors some rule mentions: the internal ones (time, steps) only if used
    assert set(rows.sensors) == {c.sensor for r in rs.rules for c in r.conditions}
    assert main(["show", str(run_dir)]) == 0
    out = capsys.readouterr().out
    block = out.split(f"{TRACK}.rule")[-1].splitlines()
    n = len(rows.sensors)
    header = next(ln for ln in block if ln.split()[:1] == [rows.headings[0]])
    assert header.split() == [*rows.headings[:n], "/", *rows.headings[n:], "strength"]
    table = block[block.index(header) + 1 :][: len(rs.rules)]
    assert [ln.split() for ln in table] == [
        [*cells, f"{r.strength:g}"] for cells, r in zip(rows.cells, rs.rules, strict=True)
    ]


def test_rule_table_shows_sequence_steps_below() -> None:
    schema = robot_schema()
    rs = parse(
        "if ((speed is [5]) (asonar_4 is [0 40])) then ((change_in_speed is [5]))\n"
        "and then ((change_in_angle is -10) (change_in_speed is 0)) strength 0.5\n"
        "if ((asonar_1 is 220)) then ((change_in_angle is 10))\n",
        schema=schema,
    )
    console = Console(width=120, file=io.StringIO())
    console.print(rule_table(rs, schema))
    lines = [ln.split() for ln in console.file.getvalue().splitlines()]  # type: ignore[attr-defined]
    assert lines == [
        ["speed", "asonar_1", "asonar_4", "/", "change_in_speed", "change_in_angle", "strength"],
        ["5", "·", "0-40", "+5", "·", "0.5"],
        ["and", "then", "0", "-10"],
        ["·", "220", "·", "·", "+10", "0"],
    ]


def test_rules_format_prints_the_rule_language(
    run_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["show", str(run_dir), "--format", "rules"]) == 0
    out = capsys.readouterr().out
    assert "if ((" in out and "strength" in out


def test_a_run_without_a_generation_yet(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    shutil.copy(run_dir / "config.json", fresh / "config.json")
    assert main(["show", str(fresh)]) == 0
    assert "0 of 2 generations done" in capsys.readouterr().out


def test_one_planned_generation_in_the_singular(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fresh = tmp_path / "one"
    fresh.mkdir()
    cfg = json.loads((run_dir / "config.json").read_text())
    cfg["config"]["generations"] = 1
    (fresh / "config.json").write_text(json.dumps(cfg))
    assert main(["show", str(fresh)]) == 0
    assert "0 of 1 generation done" in capsys.readouterr().out


@pytest.mark.parametrize(
    "case", ["missing", "not-a-run", "other-version", "broken-checkpoint", "half-written-config"]
)
def test_bad_run_directories_exit_2(
    run_dir: Path, tmp_path: Path, case: str, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / case
    if case == "not-a-run":
        target.mkdir()
    elif case == "other-version":
        shutil.copytree(run_dir, target)
        cfg = json.loads((target / "config.json").read_text())
        cfg["config"]["version"] = "zeigler-evolve/0"
        (target / "config.json").write_text(json.dumps(cfg))
    elif case == "broken-checkpoint":
        shutil.copytree(run_dir, target)
        (target / "checkpoint.json").write_text('{"version": ')
    elif case == "half-written-config":
        shutil.copytree(run_dir, target)
        cfg = target / "config.json"
        cfg.write_text(cfg.read_text()[:200])
    before = snapshot(target) if target.exists() else None
    assert main(["show", str(target)]) == 2
    err = capsys.readouterr().err
    assert err.strip() and "Traceback" not in err
    if before is not None:
        assert snapshot(target) == before


def test_unknown_option_exits_2(run_dir: Path) -> None:
    with pytest.raises(SystemExit) as e:
        main(["show", str(run_dir), "--bogus"])
    assert e.value.code == 2
