"""`zeigler check`, `fmt` and `convert`: messages, exit codes, files untouched on error."""

from __future__ import annotations

import os
import re
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from rulelang.parser import parse_file
from zeigler.cli import main

LOCATION = re.compile(r"^(?P<file>[^:\n]+):(?P<line>\d+):(?P<col>\d+): (?P<msg>.+)$", re.M)

BAD = """\
species avoider
task avoid

if ((speed is [30])
    (o_sr_3 is [100]))
then ((change_in_speed is [-10]))
strength 0..37
"""

TABLE = """\
[speed|sonar_1|sonar_2|sonar_3|sonar_4|sonar_5|sonar_6|sonar_7|o_s_1|o_s_2|o_s_3]/[Δspeed|Δdirection]
10	220	100	220	100	120	220	220	220	100	220	+5	0
10*	220	100	140	150	220	180	220	220	220	100	+5	-10
"""


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


# ------------------------------------------------------------------------------------ check


def test_check_seed_files(capsys: pytest.CaptureFixture[str], rules_dir: Path) -> None:
    files = sorted(str(p) for p in rules_dir.glob("*.rule"))
    assert len(files) >= 2
    code, out, _ = run(capsys, "check", *files)
    assert code == 0, out
    for f in files:
        assert f"{f}: ok" in out
    species = {parse_file(f).header.species for f in files}
    tasks = {parse_file(f).header.task for f in files}
    assert len(species) == len(files) and {"avoid", "track"} <= tasks


def test_check_reports_every_error(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    bad = tmp_path / "bad.rule"
    bad.write_text(BAD)
    code, out, err = run(capsys, "check", str(bad))
    assert code == 2
    found = [(int(m["line"]), int(m["col"]), m["msg"]) for m in LOCATION.finditer(out)]
    assert [m["file"] for m in LOCATION.finditer(out)] == [str(bad)] * 1
    assert found == [(7, 11, "strength must be a single number, not the range 0..37")]
    assert "^" in out and "Traceback" not in out + err
    # Fix the syntax: now both semantic errors show up.
    bad.write_text(BAD.replace("0..37", "0.37"))
    code, out, _ = run(capsys, "check", str(bad))
    found = [(int(m["line"]), int(m["col"]), m["msg"]) for m in LOCATION.finditer(out)]
    assert code == 2
    assert found == [
        (5, 6, "unknown sensor o_sr_3"),
        (6, 28, "-10 is out of range for change_in_speed (allowed: -5, 0, 5)"),
    ]
    assert "hint: did you mean o_s_3?" in out


@pytest.mark.parametrize(
    ("setup", "message"),
    [
        ("missing", "no such file"),
        ("directory", "is a directory"),
        ("binary", "binary file"),
        ("latin1", "not UTF-8 text"),
        ("empty", "empty file"),
        ("header-only", "no rules in file"),
    ],
)
def test_check_unusable_files(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, setup: str, message: str
) -> None:
    path = tmp_path / "x.rule"
    if setup == "directory":
        path.mkdir()
    elif setup == "binary":
        path.write_bytes(b"\x7fELF\x00\x00")
    elif setup == "latin1":
        path.write_bytes(b"# \xe9\n")
    elif setup == "empty":
        path.write_text("  \n")
    elif setup == "header-only":
        path.write_text("species s\n")
    good = tmp_path / "good.rule"
    good.write_text("if ((speed is [5])) then ((change_in_speed is [5]))\n")
    code, out, err = run(capsys, "check", str(path), str(good))
    assert code == 2
    assert message in out and f"{good}: ok" in out
    assert "Traceback" not in out + err


def test_check_tables_and_declared_schemas(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    t = tmp_path / "rules.table"
    t.write_text(TABLE)
    own = tmp_path / "own.rule"
    own.write_text("sensor d 0..9\naction go 0 1\nif ((d is [9])) then ((go is [1]))\n")
    code, out, _ = run(capsys, "check", str(t), str(own))
    assert code == 0, out
    t.write_text(TABLE.replace("+5\t-10", "+5\t-20"))
    code, out, _ = run(capsys, "check", str(t))
    assert code == 2 and f"{t}:3:" in out


def test_console_script_never_tracebacks(tmp_path: Path) -> None:
    bad = tmp_path / "bad.rule"
    bad.write_text(BAD)
    proc = subprocess.run(
        [sys.executable, "-m", "zeigler", "check", str(bad), str(tmp_path / "nope.rule")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert f"{bad}:7:11:" in proc.stdout and "no such file" in proc.stdout
    assert "Traceback" not in proc.stdout + proc.stderr


# -------------------------------------------------------------------------------------- fmt

MESSY = """\
# my avoider
species avoider   task avoid
IF ((speed is 30) (asonar_1 is [100 150]))  # close on the left
  THEN ((change_in_direction is [10])(change_in_speed is [-5])) strength 0.750
# second rule
if ((speed is 5)) then ((change_in_speed is [5]))
"""

FORMATTED = """\
# my avoider
species avoider
task avoid

# close on the left
if ((asonar_1 is [100 150])
    (speed is [30]))
then ((change_in_angle is [10]) (change_in_speed is [-5]))
strength 0.75

# second rule
if ((speed is [5]))
then ((change_in_speed is [5]))
strength 0.0
"""


def test_fmt_rewrites_keeping_comments_and_mode(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    f = tmp_path / "a.rule"
    f.write_text(MESSY)
    os.chmod(f, 0o640)
    code, out, _ = run(capsys, "fmt", "--check", str(f))
    assert code == 1 and f"would reformat {f}" in out
    assert f.read_text() == MESSY
    code, out, _ = run(capsys, "fmt", str(f))
    assert code == 0 and f"reformatted {f}" in out
    assert f.read_text() == FORMATTED
    assert stat.S_IMODE(f.stat().st_mode) == 0o640
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.rule"]  # no temp file left
    code, out, _ = run(capsys, "fmt", "--check", str(f))
    assert (code, out) == (0, "")
    code, _, _ = run(capsys, "fmt", str(f))
    assert code == 0 and f.read_text() == FORMATTED


def test_fmt_crlf_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    f = tmp_path / "a.rule"
    f.write_bytes(FORMATTED.replace("\n", "\r\n").encode())
    code, _, _ = run(capsys, "fmt", str(f))
    assert code == 0 and f.read_bytes() == FORMATTED.encode()


def test_fmt_never_rewrites_invalid_files(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    bad = tmp_path / "bad.rule"
    bad.write_text(BAD)
    good = tmp_path / "good.rule"
    good.write_text(MESSY)
    code, out, err = run(capsys, "fmt", str(bad), str(good))
    assert code == 2
    assert f"{bad}:7:11:" in out and bad.read_text() == BAD
    assert good.read_text() == FORMATTED
    assert "left unchanged" in err
    code, out, _ = run(capsys, "fmt", str(tmp_path / "missing.rule"))
    assert code == 2 and "no such file" in out


def test_fmt_symlink_rewrites_target(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    target = tmp_path / "real.rule"
    target.write_text(MESSY)
    link = tmp_path / "link.rule"
    link.symlink_to(target)
    code, _, _ = run(capsys, "fmt", str(link))
    assert code == 0 and link.is_symlink() and target.read_text() == FORMATTED


# ---------------------------------------------------------------------------------- convert


def test_convert_table_to_rules_and_back(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    t = tmp_path / "r.table"
    t.write_text("species avoider\n" + TABLE)
    code, out, _ = run(capsys, "convert", str(t), "--to", "rule")
    assert code == 0
    assert out.startswith("species avoider\n\nif ((asonar_1 is [220])")
    assert "# mark *\nif" in out
    r = tmp_path / "r.rule"
    code, _, _ = run(capsys, "convert", str(t), "--to", "rule", "-o", str(r))
    assert code == 0 and r.read_text() == out
    code, back, _ = run(capsys, "convert", str(r), "--to", "table")
    assert code == 0
    assert back.split() == ("species avoider\n" + TABLE).split()


@pytest.mark.parametrize("name", ["avoid.rule", "track.rule"])
def test_convert_seed_files_to_tables_and_back(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, name: str
) -> None:
    seed = Path(__file__).resolve().parents[2] / "rules" / name
    t = tmp_path / "seed.table"
    code, _, err = run(capsys, "convert", str(seed), "--to", "table", "-o", str(t))
    assert code == 0, err
    text = t.read_text()
    assert "\t·\t" in text and re.search(r"\t0-\d+\t", text)  # don't care, intervals
    back = tmp_path / "seed.rule"
    code, _, err = run(capsys, "convert", str(t), "--to", "rule", "-o", str(back))
    assert code == 0, err
    assert parse_file(back) == parse_file(seed)
    code, again, _ = run(capsys, "convert", str(back), "--to", "table")
    assert (code, again) == (0, text)


def test_convert_errors(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    r = tmp_path / "r.rule"
    r.write_text(
        "if ((speed is [5 10])) then ((change_in_speed is [5]))\n"
        "if ((speed is [5])) then ((change_in_speed is [5])) and then ((change_in_angle is 0))\n"
    )
    code, _, err = run(capsys, "convert", str(r), "--to", "table")
    assert code == 2 and f"{r}:1:" not in err
    assert f"{r}:2:1: rule at line 2 cannot be a table row: it is a sequence of 2 actions" in err
    code, _, err = run(capsys, "convert", str(tmp_path / "none.table"), "--to", "rule")
    assert code == 2 and "no such file" in err
    with pytest.raises(SystemExit) as info:
        main(["convert", str(r), "--to", "csv"])
    assert info.value.code == 2


def test_fmt_table_keeps_marks(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    t = tmp_path / "r.table"
    t.write_text("# evolved\n" + TABLE.replace("\t", "   "))
    code, _, _ = run(capsys, "fmt", str(t))
    assert code == 0
    assert t.read_text() == "# evolved\n" + TABLE
    code, out, _ = run(capsys, "fmt", "--check", str(t))
    assert (code, out) == (0, "")
