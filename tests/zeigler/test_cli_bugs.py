"""Command-line bugs found in review: declared sensors in evolve/run, seed files without rules,
the Wilson interval's ends, plurals, rule numbering, the trace's width, abbreviated options."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest

from rulelang.errors import ErrorList, RuleSemanticError, SourceError
from zeigler.cli import main
from zeigler.heldout import wilson_interval
from zeigler.robot_schema import robot_schema
from zeigler.species import parse_species

ROOT = Path(__file__).resolve().parents[2]
AVOID = str(ROOT / "rules" / "avoid.rule")
TINY = ["--population", "20", "--problems", "3", "--retest", "3", "--generations", "1"]

DECLARED = """\
species d
task avoid
sensor dist 0..200 step 10 nothing 220
if ((dist is [0 50])) then ((change_in_speed is [5]))
"""


def cli(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture
def declared(tmp_path: Path) -> Path:
    p = tmp_path / "dec.rule"
    p.write_text(DECLARED)
    return p


# -- 1. a file that declares its own sensors, in commands that drive the robot ----------------


def test_run_rejects_a_declared_sensor_at_its_line(declared: Path) -> None:
    code, _, err = cli(["run", str(declared), "--maps", "2"])
    assert code == 2 and "Traceback" not in err
    first = err.splitlines()[0]
    assert first.startswith(f"{declared}:3:8: sensor dist is not one of the robot's sensors")
    assert "zeigler.robot_schema.robot_schema" in first
    assert "    sensor dist 0..200" in err  # the source line, with a caret under `dist`
    assert "\n           ^" in err


def test_evolve_rejects_a_declared_sensor_before_making_the_run_directory(
    declared: Path, tmp_path: Path
) -> None:
    out = tmp_path / "x3"
    code, _, err = cli(["evolve", str(declared), "--out", str(out), *TINY])
    assert code == 2 and f"{declared}:3:8:" in err and "Traceback" not in err
    assert not out.exists()


def test_check_and_explain_still_accept_declarations(declared: Path) -> None:
    assert cli(["check", str(declared)])[0] == 0
    code, out, _ = cli(["explain", str(declared), "--state", "dist=30", "--json"])
    assert code == 0 and json.loads(out)["winner_line"] == 4


@pytest.mark.parametrize(
    ("decl", "rule", "message"),
    [
        ("sensor asonar_1 0..300 step 10", "(asonar_1 is [0 50])", "300"),
        ("action gear 1 2", "(asonar_1 is [0 50])", "action gear is not one of the robot's"),
        ("action change_in_speed -5 0 5 7", "(asonar_1 is [0 50])", "(7; the robot's: -5..5"),
    ],
    ids=["sensor-domain", "unknown-action", "action-domain"],
)
def test_declarations_the_robot_cannot_honour(decl: str, rule: str, message: str) -> None:
    act = "(gear is [1])" if "gear" in decl else "(change_in_speed is [5])"
    text = f"task avoid\n{decl}\nif ({rule}) then ({act})\n"
    with pytest.raises(RuleSemanticError, match="drive the robot") as e:
        parse_species(text, "x.rule", robot_schema())
    assert message in e.value.message and e.value.line == 2


def test_declarations_the_robot_has_are_accepted() -> None:
    schema = robot_schema()
    text = (
        "task avoid\nsensor asonar_1 0..100 step 10\naction change_in_speed -5 5\n"
        "if ((asonar_1 is [0 50])) then ((change_in_speed is [5]))\n"
    )
    spec = parse_species(text, "ok.rule", schema)
    assert len(spec.seed.rules) == 1


def test_every_bad_declaration_is_reported() -> None:
    text = "sensor a 0..10\nsensor b 0..10\nif ((a is [1])) then ((change_in_speed is [5]))\n"
    with pytest.raises(ErrorList) as e:
        parse_species(text, "two.rule", robot_schema())
    assert [(x.line, x.column) for x in e.value.errors] == [(1, 8), (2, 8)]


def test_run_still_reports_every_schema_error_of_a_file(tmp_path: Path) -> None:
    p = tmp_path / "three.rule"
    p.write_text(
        "task avoid\n"
        "if ((speed is [1000])) then ((change_in_speed is [7]))\n"
        "if ((speed is [0])) then ((change_in_spee is [5]))\n"
    )
    code, _, err = cli(["run", str(p), "--maps", "1"])
    located = [ln.split(": ", 1)[0] for ln in err.splitlines() if ln.startswith(str(p))]
    assert code == 2 and located == [f"{p}:2:16", f"{p}:2:51", f"{p}:3:28"]


# -- 4. a seed file without rules ---------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "message"),
    [("species lonely\ntask avoid\n", "no rules in file"), ("\n", "empty file: no rules")],
    ids=["header-only", "empty"],
)
def test_evolve_rejects_a_seed_file_without_rules(tmp_path: Path, text: str, message: str) -> None:
    seed = tmp_path / "lonely.rule"
    seed.write_text(text)
    out = tmp_path / "x4"
    code, _, err = cli(["evolve", str(seed), "--out", str(out), *TINY])
    assert code == 2 and err.splitlines()[0] == f"{seed}:1:1: {message}"
    assert not out.exists()
    with pytest.raises(SourceError, match=message):
        parse_species(text, "lonely.rule", robot_schema())


# -- 3. the interval's ends ----------------------------------------------------------------------


def test_wilson_interval_ends_are_exact_at_all_and_none() -> None:
    for n in range(1, 400):
        lo, hi = wilson_interval(n, n)
        assert hi == 1.0 and 0.0 < lo < 1.0
        lo, hi = wilson_interval(0, n)
        assert lo == 0.0 and 0.0 < hi < 1.0
        for k in (1, n // 2, n - 1):
            lo, hi = wilson_interval(k, n)
            assert 0.0 <= lo <= k / n <= hi <= 1.0
            assert float(f"{lo:.12g}") == lo and float(f"{hi:.12g}") == hi  # 12 digits


def test_json_ci_high_is_one_when_every_map_succeeds() -> None:
    # the avoid seed wins its 4 held-out maps of seed 1 (4 maps: 1 - 1e-16 before)
    code, out, _ = cli(["run", AVOID, "--maps", "4", "--json"])
    d = json.loads(out)
    assert code == 0 and d["success_rate"] == 1.0 and d["ci_high"] == 1.0
    assert '"ci_high": 1.0,' in out


# -- 5. plurals -----------------------------------------------------------------------------------


def test_explain_and_run_say_one_in_the_singular(declared: Path) -> None:
    code, out, _ = cli(["explain", str(declared), "--state", "dist=100"])
    assert code == 0 and f"(1 rule in {declared})" in " ".join(out.split())
    code, out, _ = cli(["run", AVOID, "--maps", "1"])
    assert code == 0 and ", 1 held-out map (seed 1" in out


# -- 6. rules named by line -----------------------------------------------------------------------

TIES = """\
# ties
if ((speed is [30])) then ((change_in_speed is [5])) strength 0.5

if ((speed is [0 40])) then ((change_in_speed is [-5])) strength 0.5
if ((speed is [0 40])) then ((change_in_speed is [0])) strength 0.5
if ((speed is [0 10])) then ((change_in_speed is [0])) strength 0.5
"""


def test_explain_names_tied_rules_by_line(tmp_path: Path) -> None:
    p = tmp_path / "ties.rule"
    p.write_text(TIES)
    code, out, _ = cli(["explain", str(p), "--state", "speed=30", "--json"])
    d = json.loads(out)
    assert code == 0 and d["winner_line"] == 2 and d["tie"] is True
    assert d["reason"].endswith("; tie with rules at lines 4, 5 broken by order")
    code, out, _ = cli(["explain", str(p), "--state", "speed=10", "--json"])
    assert json.loads(out)["reason"].endswith("tie with rules at lines 5, 6 broken by order")
    p.write_text("\n".join(TIES.splitlines()[:4]) + "\n")
    code, out, _ = cli(["explain", str(p), "--state", "speed=30"])
    assert code == 0 and "tie with rule at line 4 broken by order" in " ".join(out.split())
    code, out, _ = cli(["explain", str(p), "--state", "speed=30", "--strategy", "specificity"])
    assert "tie with rule at line 4 broken by order" in " ".join(out.split())


def test_convert_names_a_rule_that_is_not_a_row_by_line(tmp_path: Path) -> None:
    p = tmp_path / "av.rule"
    p.write_text(
        "species a\ntask avoid\n\n"
        "if ((asonar_4 is [0 50])) then ((change_in_speed is [5]))\n"
        "    and then ((change_in_angle is 0))\n"
        "if ((asonar_4 is [10])) then ((change_in_speed is [5]))\n"
        "if ((asonar_4 is [20])) then ((change_in_speed is [5]))\n"
        "    and then ((change_in_angle is 0))\n"
    )
    code, _, err = cli(["convert", str(p), "--to", "table"])
    assert code == 2
    assert err.splitlines() == [
        f"{p}:4:1: rule at line 4 cannot be a table row: it is a sequence of 2 actions",
        f"{p}:7:1: rule at line 7 cannot be a table row: it is a sequence of 2 actions",
    ]


# -- 7. the trace's width on a pipe ---------------------------------------------------------------


def test_trace_to_a_pipe_is_wide(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("COLUMNS", raising=False)
    code, out, _ = cli(["run", AVOID, "--maps", "1", "--trace"])
    assert code == 0
    table = [ln for ln in out.splitlines() if ln.startswith(("┃", "│"))]
    widths = {len(ln) for ln in table}
    assert widths and max(widths) > 80 and max(widths) <= 200
    assert any("highest strength" in ln and "change_in_speed=" in ln for ln in table)


# -- 8. no abbreviated options --------------------------------------------------------------------


@pytest.mark.parametrize(
    "argv",
    [
        ["evolve", "x.rule", "--generation", "5"],
        ["run", "x.rule", "--map", "2"],
        ["explain", "x.rule", "--stat", "speed=0"],
        ["check", "--qui", "x.rule"],
    ],
    ids=["evolve", "run", "explain", "check"],
)
def test_abbreviated_options_are_refused(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    assert "unrecognized arguments" in capsys.readouterr().err


def test_top_level_help_lists_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    """`zeigler --help` must not trip over a % in a command's help ("95% interval")."""
    from zeigler.cli import main as cli_main

    with pytest.raises(SystemExit) as e:
        cli_main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "95% interval" in out and "evolve" in out


def test_command_help_shows_a_percent_once(capsys: pytest.CaptureFixture[str]) -> None:
    """`zeigler run --help` printed "95%%": the description is not %-formatted."""
    from zeigler.cli import main as cli_main

    with pytest.raises(SystemExit) as e:
        cli_main(["run", "--help"])
    assert e.value.code == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "95% interval" in out and "%%" not in out
