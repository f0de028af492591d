"""`zeigler evolve`: the run directory, reproducibility, resume, Ctrl-C and bad input (issue 6)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rulelang.parser import parse
from zeigler.cli import main
from zeigler.robot_schema import robot_schema

ROOT = Path(__file__).resolve().parents[2]
SEEDS = [str(ROOT / "rules" / "avoid.rule"), str(ROOT / "rules" / "track.rule")]
#: species names from the seed files' headers
AVOID, TRACK = (
    next(ln.split()[1] for ln in Path(p).read_text().splitlines() if ln.startswith("species "))
    for p in SEEDS
)
TINY = ["--population", "60", "--problems", "8", "--retest", "8", "--episodes", "60", "--seed", "7"]


def evolve(*argv: str) -> int:
    return main(["evolve", *argv])


def without_wall(path: Path) -> list[dict[str, object]]:
    """history.jsonl lines without the wall-clock fields (the only non-reproducible ones)."""
    out = []
    for line in path.read_text().splitlines():
        d = json.loads(line)
        out.append({k: v for k, v in d.items() if not k.startswith("wall")})
    return out


def snapshot(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir())}


@pytest.fixture(scope="module")
def base_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("runs") / "base"
    argv = [*SEEDS, *TINY, "--generations", "3", "--out", str(out), "--quiet", "--workers", "1"]
    assert evolve(*argv) == 0
    return out


def test_run_directory_holds_every_output(base_run: Path) -> None:
    names = {p.name for p in base_run.iterdir()}
    assert {
        f"{AVOID}.rule",
        f"{TRACK}.rule",
        "collaboration.rule",
        "history.jsonl",
        "config.json",
        "curves.png",
        "checkpoint.json",
    } <= names
    assert not [n for n in names if n.startswith(".")], "temporary files left behind"
    schema = robot_schema()
    for name in (AVOID, TRACK, "collaboration"):
        rs = parse((base_run / f"{name}.rule").read_text(), schema=schema)
        assert rs.header.species == name and len(rs.rules) > 0
    assert "merged from" in (base_run / "collaboration.rule").read_text()
    lines = [json.loads(x) for x in (base_run / "history.jsonl").read_text().splitlines()]
    assert [(x["generation"], x["species"]) for x in lines] == [
        (g, s) for g in (1, 2, 3) for s in (AVOID, TRACK, "collaboration")
    ]
    assert all("wall_s" in x and "best_cr" in x and "mode" in x for x in lines)
    cfg = json.loads((base_run / "config.json").read_text())["config"]
    assert [s["name"] for s in cfg["species"]] == [AVOID, TRACK]
    assert cfg["species"][0]["text"] == Path(SEEDS[0]).read_text()
    assert cfg["seed"] == 7 and cfg["zeigler"]["max_population"] == 60
    # the racing learner by default; the options size its pools and its budget
    assert cfg["zeigler"]["model"] == "racing"
    racing = cfg["zeigler"]["racing"]
    assert (racing["screen_problems"], racing["confirm_problems"], racing["episodes"]) == (8, 8, 60)
    assert all(x["steps"] > 0 for x in lines if x["generation"] > 1)
    assert (base_run / "curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_dissertations_model_searches_around_the_incumbents(tmp_path: Path) -> None:
    out = tmp_path / "thesis"
    argv = ["--population", "60", "--problems", "4", "--retest", "4", "--model", "modified"]
    assert evolve(*SEEDS, *argv, "--generations", "2", "--out", str(out), "--quiet") == 0
    cfg = json.loads((out / "config.json").read_text())["config"]
    assert cfg["zeigler"]["model"] == "modified"
    # a coevolution searches around the incumbents (zeigler.coevolve.COEVOLUTION_SEARCH)
    assert cfg["zeigler"]["best_mode"] == "incumbent"
    assert cfg["zeigler"]["strength_from"] == "incumbent"
    lines = [json.loads(x) for x in (out / "history.jsonl").read_text().splitlines()]
    assert {x["mode"] for x in lines} <= {"best", "experimental"}


def test_same_seed_same_run_byte_for_byte(base_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "again"
    assert evolve(*SEEDS, *TINY, "--generations", "3", "--out", str(out), "--quiet") == 0
    for name in (f"{AVOID}.rule", f"{TRACK}.rule", "collaboration.rule"):
        assert (out / name).read_bytes() == (base_run / name).read_bytes()
    assert without_wall(out / "history.jsonl") == without_wall(base_run / "history.jsonl")
    a = json.loads((out / "checkpoint.json").read_text())["coevolution"]
    b = json.loads((base_run / "checkpoint.json").read_text())["coevolution"]
    assert a == b


def test_resume_continues_exactly(base_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "part"
    assert evolve(*SEEDS, *TINY, "--generations", "2", "--out", str(out), "--quiet") == 0
    # Seed files and options may be given again when they agree.
    assert evolve(*SEEDS, "--resume", str(out), "--generations", "3", "--seed", "7", "--quiet") == 0
    for name in (f"{AVOID}.rule", f"{TRACK}.rule", "collaboration.rule"):
        assert (out / name).read_bytes() == (base_run / name).read_bytes()
    assert without_wall(out / "history.jsonl") == without_wall(base_run / "history.jsonl")


def test_resume_of_a_finished_run_changes_nothing(
    base_run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = snapshot(base_run)
    assert evolve("--resume", str(base_run), "--quiet") == 0
    assert snapshot(base_run) == before
    assert "3 generations" in capsys.readouterr().out


def test_one_species_evolves_alone(tmp_path: Path) -> None:
    out = tmp_path / "solo"
    assert evolve(SEEDS[0], *TINY, "--generations", "2", "--out", str(out), "--quiet") == 0
    assert (out / f"{AVOID}.rule").is_file() and not (out / "collaboration.rule").exists()
    assert {json.loads(x)["species"] for x in (out / "history.jsonl").read_text().splitlines()} == {
        AVOID
    }
    cfg = json.loads((out / "config.json").read_text())["config"]["zeigler"]
    assert (cfg["best_mode"], cfg["strength_from"]) == ("rated", "utility")  # docs/design.md §5


def test_plain_progress_lines_when_not_a_terminal(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "plain"
    assert evolve(SEEDS[0], *TINY, "--generations", "2", "--out", str(out)) == 0
    text = capsys.readouterr().out
    assert "\x1b" not in text
    assert "generation 2/2" in text and f"{AVOID} best" in text


# -- bad input: exit 2, a message, no traceback, nothing damaged ------------------------------


def test_existing_run_directory_is_not_overwritten(
    base_run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = snapshot(base_run)
    assert evolve(*SEEDS, *TINY, "--out", str(base_run)) == 2
    assert "--resume" in capsys.readouterr().err
    assert snapshot(base_run) == before


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--seed", "8"], "--seed 8"),
        (["--population", "70"], "--population 70"),
        (["--problems", "5"], "--problems 5"),
        (["--model", "original"], "--model original"),
    ],
    ids=["seed", "population", "problems", "model"],
)
def test_resume_with_other_options_is_refused(
    base_run: Path, extra: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    before = snapshot(base_run)
    assert evolve("--resume", str(base_run), *extra) == 2
    assert message in capsys.readouterr().err
    assert snapshot(base_run) == before


def test_resume_with_other_seed_files_is_refused(
    base_run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = snapshot(base_run)
    assert evolve(SEEDS[1], SEEDS[0], "--resume", str(base_run)) == 2
    assert "do not agree" in capsys.readouterr().err
    assert snapshot(base_run) == before


def write(p: Path, text: str) -> str:
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("missing", "no such file"),
        ("invalid", ":3:"),
        ("no-task", "no `task` header"),
        ("same-species", "already defined"),
        ("no-files", "give one seed rule file"),
    ],
    ids=lambda x: str(x),
)
def test_bad_seed_files(
    tmp_path: Path, case: str, message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    args = {
        "missing": [str(tmp_path / "nope.rule")],
        "invalid": [write(tmp_path / "bad.rule", "species x\ntask avoid\nif ((speed is [1000]))")],
        "no-task": [write(tmp_path / "t.rule", "species x\n")],
        "same-species": [SEEDS[0], SEEDS[0]],
        "no-files": [],
    }[case]
    out = tmp_path / "out"
    assert evolve(*args, "--out", str(out), "--quiet") == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not out.exists()


def test_unknown_option_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        evolve(*SEEDS, "--frobnicate")
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        evolve(*SEEDS, "--generations", "zero")
    assert e.value.code == 2


def test_resume_of_a_missing_or_foreign_directory(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert evolve("--resume", str(tmp_path / "nothing")) == 2
    other = tmp_path / "other"
    other.mkdir()
    (other / "config.json").write_text('{"format": "zeigler-run/0", "config": {}}')
    assert evolve("--resume", str(other)) == 2
    assert "format" in capsys.readouterr().err


def test_half_written_config_is_reported_and_left_alone(
    base_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import shutil

    broken = tmp_path / "half"
    shutil.copytree(base_run, broken)
    cfg = broken / "config.json"
    cfg.write_text(cfg.read_text()[:300])
    before = snapshot(broken)
    assert evolve("--resume", str(broken)) == 2
    err = capsys.readouterr().err
    assert "config.json" in err and "Traceback" not in err
    assert snapshot(broken) == before


def test_damaged_checkpoint_is_reported_and_left_alone(
    base_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(base_run, broken)
    ck = broken / "checkpoint.json"
    ck.write_text(ck.read_text()[:1000])
    before = snapshot(broken)
    assert evolve("--resume", str(broken)) == 2
    assert "checkpoint.json" in capsys.readouterr().err
    assert snapshot(broken) == before


def test_ctrl_c_stops_after_the_generation_with_everything_saved(tmp_path: Path) -> None:
    out = tmp_path / "interrupted"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    cmd = [sys.executable, "-m", "zeigler", "evolve", *SEEDS, *TINY, "--out", str(out)]
    proc = subprocess.Popen(
        [*cmd, "--generations", "400"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env
    )
    try:
        deadline = time.monotonic() + 60
        while not (out / "checkpoint.json").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, stderr.decode()
    assert b"--resume" in stdout and b"Traceback" not in stderr
    ck = json.loads((out / "checkpoint.json").read_text())
    done = ck["coevolution"]["generation"]
    assert 1 <= done < 400
    lines = (out / "history.jsonl").read_text().splitlines()
    assert len(lines) == 3 * done
    assert evolve("--resume", str(out), "--generations", str(done + 1), "--quiet") == 0
    assert len((out / "history.jsonl").read_text().splitlines()) == 3 * (done + 1)


@pytest.mark.parametrize("kind", [[], ["--processes"]], ids=["threads", "processes"])
def test_workers_do_not_change_the_results(base_run: Path, tmp_path: Path, kind: list[str]) -> None:
    out = tmp_path / "base"  # the serial run's name: the same curve title
    argv = [*SEEDS, *TINY, "--generations", "3", "--out", str(out), "--quiet", "--workers", "2"]
    assert evolve(*argv, *kind) == 0
    same_run_directory(base_run, out)


def _without_wall_clock(obj: object) -> object:
    """``obj`` with every wall-clock field (``wall_*``) dropped: all else must reproduce."""
    if isinstance(obj, dict):
        return {k: _without_wall_clock(v) for k, v in obj.items() if not k.startswith("wall")}
    if isinstance(obj, list):
        return [_without_wall_clock(v) for v in obj]
    return obj


def test_serial_and_dask_local_cluster_give_the_same_run_directory(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    runs = [tmp_path / "serial" / "run", tmp_path / "dask" / "run"]  # same name: same curve title
    for out, extra in zip(runs, [[], ["--scheduler", "local", "--workers", "2"]], strict=True):
        out.parent.mkdir()
        assert (
            evolve(*SEEDS, *TINY, "--generations", "2", "--out", str(out), "--quiet", *extra) == 0
        )
    same_run_directory(*runs)


def same_run_directory(a: Path, b: Path) -> None:
    """Every file of two run directories equal, wall-clock fields apart (hidden temporary
    files, which only a killed run leaves, are not compared)."""
    names = sorted(p.name for p in a.iterdir() if not p.name.startswith("."))
    assert names == sorted(p.name for p in b.iterdir() if not p.name.startswith("."))
    for name in names:
        if name == "checkpoint.json":
            assert _without_wall_clock(json.loads((a / name).read_text())) == _without_wall_clock(
                json.loads((b / name).read_text())
            )
        elif name == "history.jsonl":
            rows = [
                [_without_wall_clock(json.loads(ln)) for ln in (d / name).read_text().splitlines()]
                for d in (a, b)
            ]
            assert rows[0] == rows[1]
        else:
            assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_the_plain_reference_gives_the_same_run_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The numba kernels and the compiled episode loop off (the plain numpy/Python code
    end to end) and on: the same run directory."""
    runs = [tmp_path / "fast" / "run", tmp_path / "plain" / "run"]  # same name: same title
    for out, plain in zip(runs, [False, True], strict=True):
        out.parent.mkdir()
        if plain:
            monkeypatch.setenv("ROBOTSIM_JIT", "0")
            monkeypatch.setenv("RULELANG_JIT", "0")
        assert evolve(*SEEDS, *TINY, "--generations", "2", "--out", str(out), "--quiet") == 0
    same_run_directory(*runs)


def test_bad_scheduler_address_exits_2_before_making_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "never"
    assert evolve(*SEEDS, *TINY, "--out", str(out), "--scheduler", "::not an address::") == 2
    assert "scheduler" in capsys.readouterr().err
    assert not out.exists()


# -- the display ------------------------------------------------------------------------------


def _report(g: int) -> object:
    from zeigler.coevolve import CoevolutionReport
    from zeigler.evolve import GenerationReport

    def rep(cr: float) -> GenerationReport:
        return GenerationReport(g, "best", cr, cr + 5, False, 900, 32, 3, 8, 0)

    return CoevolutionReport(
        g, (("avoider", rep(40.0)), ("tracker", rep(50.0))), rep(30.0), None, 0.0
    )


def test_plain_display_prints_every_few_generations_and_the_last() -> None:
    import io

    from zeigler.coevolve import CoevolutionReport
    from zeigler.display import PlainDisplay

    s = io.StringIO()
    d = PlainDisplay(s, every=5)
    d.start(0, 12)
    for g in range(1, 13):
        d.update(_report(g))  # type: ignore[arg-type]
    # the run's end: the collaboration's closing generation, alone (Coevolution.finish)
    closing = _report(12)
    assert isinstance(closing, CoevolutionReport)
    d.update(CoevolutionReport(12, (), closing.collaboration, None, 0.0))
    lines = s.getvalue().splitlines()
    assert [ln.split(":")[0] for ln in lines] == [
        "generation 0/12",
        "generation 5/12",
        "generation 10/12",
        "generation 12/12",
    ]
    assert "collaboration best 35.0" in lines[-1] and "remaining" in lines[-1]
    assert "solved" not in lines[-1] and "32 rules" in lines[-1]


def test_live_display_draws_a_table_with_every_species() -> None:
    import io

    from zeigler.display import LiveDisplay, make_display

    s = io.StringIO()
    d = LiveDisplay(s)
    d.start(0, 3)
    d.update(_report(1))  # type: ignore[arg-type]
    d.message("stopping after this generation")
    d.stop()
    text = s.getvalue()
    for word in ("avoider", "tracker", "collaboration", "best-so-far CR", "stopping"):
        assert word in text
    assert type(make_display(quiet=True)).__name__ == "QuietDisplay"
    assert type(make_display(quiet=False, stream=io.StringIO())).__name__ == "PlainDisplay"
