"""Hostile input to the command line: a clear message and exit 2, never a traceback.

Huge and odd files are generated in temporary directories; a run directory is made
once (tiny) and copied for each damage done to it. Tests that start processes
of their own are marked slow.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rulelang.limits import MAX_ERRORS
from zeigler.cli import main
from zeigler.rundir import LOCK_FILE, RunDirectory

ROOT = Path(__file__).resolve().parents[2]
SEEDS = [str(ROOT / "rules" / "avoid.rule"), str(ROOT / "rules" / "track.rule")]
TINY = ["--population", "60", "--problems", "4", "--retest", "4", "--seed", "7"]
RULE = "if ((speed is [10])) then ((change_in_angle is [10]))\n"


def cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return rc, out, err


@pytest.fixture(scope="module")
def base_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("hostile") / "base"
    assert main(["evolve", *SEEDS, *TINY, "--generations", "2", "--out", str(out), "--quiet"]) == 0
    return out


@pytest.fixture
def run_copy(base_run: Path, tmp_path: Path) -> Path:
    out = tmp_path / "run"
    shutil.copytree(base_run, out)
    return out


def snapshot(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.is_file()}


# -- 1, 2: huge rule files ----------------------------------------------------------------


def test_a_rule_with_a_million_conditions_is_one_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "huge.rule"
    f.write_text("if (" + "(speed is [10])" * 1_000_000 + ") then ((change_in_angle is [10]))\n")
    rc, out, err = cli(capsys, "check", str(f))
    assert rc == 2 and "more than 1000 conditions in one rule" in out
    assert len(out) < 1000 and err.strip() == "1 error in 1 of 1 file"


def test_semantic_errors_are_capped_with_a_count_of_the_rest(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "dup.rule"
    f.write_text("if (" + "(speed is [10])" * 999 + ") then ((change_in_angle is [10]))\n")
    rc, out, err = cli(capsys, "check", str(f))
    assert rc == 2 and out.count("appears twice") == MAX_ERRORS
    assert f"{f}: {998 - MAX_ERRORS} more errors not shown" in out
    assert err.strip() == "998 errors in 1 of 1 file"
    assert max(len(line) for line in out.splitlines()) < 200  # source lines cut


def test_many_bad_rules_print_a_hundred_errors_and_count_all(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "bad.rule"
    f.write_text("if ((sped is [10])) then ((change_in_angle is [11]))\n" * 20_000)
    rc, out, err = cli(capsys, "check", str(f))
    assert rc == 2 and len(out.splitlines()) < 5 * MAX_ERRORS
    assert f"{40_000 - MAX_ERRORS} more errors not shown" in out
    assert err.strip() == "40000 errors in 1 of 1 file"


def test_a_long_invalid_line_prints_a_few_hundred_bytes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "long.rule"
    f.write_text(RULE.strip() + " " + "x" * 5_000_000 + "\n")
    rc, out, _ = cli(capsys, "check", str(f))
    assert rc == 2 and len(out) < 600


def test_fmt_of_a_file_with_many_errors_prints_them_capped(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "bad.rule"
    f.write_text("if ((sped is [10])) then ((change_in_angle is [11]))\n" * 500)
    before = f.read_bytes()
    rc, out, _ = cli(capsys, "fmt", str(f))
    assert rc == 2 and "900 more errors not shown" in out and f.read_bytes() == before


def test_a_file_larger_than_the_limit_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr("rulelang.parser.MAX_FILE_BYTES", 1000)
    f = tmp_path / "big.rule"
    f.write_text(RULE * 100)
    rc, out, _ = cli(capsys, "check", str(f))
    assert rc == 2 and "the most a rule file may hold" in out


# -- 3: numbers with too many digits, deep JSON ----------------------------------------------

BIG = "1" * 100_000


@pytest.mark.parametrize(
    "argv",
    [
        ["check", "{f}"],
        ["fmt", "{f}"],
        ["explain", "{f}", "--state", "speed=10"],
        ["run", "{f}", "--task", "avoid", "--maps", "1"],
        ["evolve", "{f}", "--out", "{d}/run"],
        ["convert", "{f}", "--to", "table"],
    ],
    ids=["check", "fmt", "explain", "run", "evolve", "convert"],
)
def test_a_hundred_thousand_digit_integer_is_an_error_in_every_command(
    argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "big.rule"
    f.write_text(f"task avoid\nif ((speed is [{BIG}])) then ((change_in_angle is [10]))\n")
    args = [a.format(f=f, d=tmp_path) for a in argv]
    rc, out, err = cli(capsys, *args)
    assert rc == 2 and "has 100000 digits; numbers have at most 18" in out + err
    assert len(out + err) < 1000 and not (tmp_path / "run").exists()


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ('{"speed": ' + "5" * 5000 + "}", "an integer of 5000 digits"),
        ("[" * 100_000 + "]" * 100_000, "nested 100000 deep"),
        ('{"speed": 1e999}', "out of range"),
        ('{"speed": NaN}', "NaN is not a number"),
        ('{"s' + "x" * 100_000 + '": 1}', "unknown sensor 'sxxxx"),
    ],
    ids=["digits", "deep", "inf", "nan", "long-key"],
)
def test_hostile_states_are_errors_at_their_line(
    line: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    states = tmp_path / "s.jsonl"
    states.write_text('{"speed": 10}\n' + line + "\n")
    rc, _, err = cli(capsys, "explain", SEEDS[0], "--states", str(states))
    assert rc == 2 and message in err and f"{states}:2:" in err and len(err) < 1000


@pytest.mark.parametrize(
    ("field", "text", "message"),
    [
        ("planned_generations", "9" * 5000, "an integer of 5000 digits (at most 40)"),
        ("coevolution", "[" * 10 + "]" * 10, "coevolution: expected an object, found list"),
    ],
    ids=["digits", "list"],
)
def test_a_hostile_checkpoint_number_or_shape_is_an_error(
    field: str, text: str, message: str, run_copy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ck_file = run_copy / "checkpoint.json"
    ck = json.loads(ck_file.read_text())
    ck[field] = "@@here@@"
    ck_file.write_text(json.dumps(ck).replace('"@@here@@"', text))
    before = snapshot(run_copy)
    for argv in (["evolve", "--resume", str(run_copy)], ["show", str(run_copy)]):
        rc, _, err = cli(capsys, *argv)
        assert rc == 2 and message in err and "checkpoint.json" in err, err
    assert snapshot(run_copy) == before


def test_a_deeply_nested_checkpoint_is_an_error(
    run_copy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (run_copy / "checkpoint.json").write_text("[" * 100_000 + "]" * 100_000)
    rc, _, err = cli(capsys, "evolve", "--resume", str(run_copy))
    assert rc == 2 and "nested 100000 deep (at most 64)" in err


# -- 5: checkpoint fields against config.json and their ranges ------------------------------


def _species(ck: dict[str, Any]) -> dict[str, Any]:
    first: dict[str, Any] = next(iter(ck["coevolution"]["species"].values()))
    return first


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (
            lambda ck: _species(ck)["config"].__setitem__("problems", 10**12),
            "out of range 1..100000",
        ),
        (
            lambda ck: _species(ck)["config"].__setitem__("problems", 61),
            "does not agree with config.json (problems = 61)",
        ),
        (lambda ck: ck["coevolution"].__setitem__("generation", -5), "generation: -5 is out"),
        (lambda ck: ck["coevolution"].__setitem__("generation", 10**9), "generation: 10000000"),
        (lambda ck: ck.__setitem__("planned_generations", -1), "planned_generations: -1"),
        (lambda ck: _species(ck).__setitem__("entropy", "-1"), "entropy: expected a decimal"),
        (lambda ck: _species(ck).__setitem__("entropy", "8"), "the run's seed 7"),
        (lambda ck: ck.__setitem__("history_lines", 5), "history_lines: expected a list"),
        (lambda ck: _species(ck).__setitem__("generation", 1), "generation: 1, not the run's 2"),
        (
            lambda ck: _species(ck)["master"]["rules"][0]["rule"]["if"].append(["x", 1, 1]),
            "unknown sensor x",
        ),
        (lambda ck: _species(ck)["rng"].__setitem__("state", "9" * 39), "a 128-bit number"),
        (lambda ck: _species(ck)["seed"]["rules"].pop(), "seed file in config.json"),
        (lambda ck: ck["coevolution"]["species"].pop("tracker"), "missing tracker"),
        (lambda ck: _species(ck)["master"].__setitem__("rules", {}), "expected a list"),
    ],
    ids=[
        "problems-range",
        "problems-agree",
        "generation-negative",
        "generation-huge",
        "planned",
        "entropy-sign",
        "entropy-seed",
        "history-lines",
        "species-generation",
        "master-rule",
        "rng",
        "seed-rules",
        "species-set",
        "master-shape",
    ],
)
def test_every_checkpoint_field_is_checked_before_any_work(
    damage: Callable[[dict[str, Any]], None],
    message: str,
    run_copy: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    ck_file = run_copy / "checkpoint.json"
    ck = json.loads(ck_file.read_text())
    damage(ck)
    ck_file.write_text(json.dumps(ck))
    before = snapshot(run_copy)
    t0 = time.monotonic()
    rc, _, err = cli(capsys, "evolve", "--resume", str(run_copy), "--generations", "3")
    assert rc == 2 and message in err and "checkpoint.json" in err, err
    assert time.monotonic() - t0 < 20
    rc, _, err = cli(capsys, "show", str(run_copy))
    assert rc == 2 and message in err
    assert snapshot(run_copy) == before


def test_the_collaborations_configuration_must_be_the_runs(
    run_copy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ck_file = run_copy / "checkpoint.json"
    ck = json.loads(ck_file.read_text())
    ck["coevolution"]["collaboration"]["config"]["problems"] = 5
    ck_file.write_text(json.dumps(ck))
    rc, _, err = cli(capsys, "evolve", "--resume", str(run_copy), "--generations", "3")
    assert rc == 2 and "collaboration.config: does not agree with config.json" in err


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda c: c.__setitem__("generations", 0), "config.generations: 0 is out of range"),
        (lambda c: c.__setitem__("seed", "7"), "config.seed: expected a whole number"),
        (lambda c: c["zeigler"].__setitem__("problems", 10**12), "config.zeigler.problems"),
        (lambda c: c["sim"].__setitem__("maxx", 10**9), "config.sim.maxx"),
        (lambda c: c["sim"].update(maxx=4000, maxy=4000, cell_size=1), "grid of 16000000 cells"),
        (lambda c: c["species"][0].__setitem__("name", "../x"), "not a usable species name"),
        (lambda c: c["coevolution"].__setitem__("merge_problems", 10**9), "merge_problems"),
    ],
    ids=["generations", "seed", "problems", "maxx", "grid", "name", "merge"],
)
def test_config_fields_are_checked(
    damage: Callable[[dict[str, Any]], None],
    message: str,
    run_copy: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    cfg_file = run_copy / "config.json"
    meta = json.loads(cfg_file.read_text())
    damage(meta["config"])
    cfg_file.write_text(json.dumps(meta))
    rc, _, err = cli(capsys, "evolve", "--resume", str(run_copy))
    assert rc == 2 and message in err and "config.json" in err, err
    rc, _, err = cli(capsys, "show", str(run_copy))
    assert rc == 2 and message in err


def test_a_retired_config_key_still_loads(
    run_copy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Older run directories hold ``max_step`` in their Zeigler configuration; it meant
    nothing (an episode's length is the simulator's), and such a run still shows."""
    cfg_file = run_copy / "config.json"
    meta = json.loads(cfg_file.read_text())
    assert "max_step" not in meta["config"]["zeigler"]
    meta["config"]["zeigler"]["max_step"] = 100
    cfg_file.write_text(json.dumps(meta))
    rc, _, err = cli(capsys, "show", str(run_copy))
    assert rc == 0, err


@pytest.mark.parametrize(
    ("option", "value"),
    [("--problems", "100001"), ("--generations", "1000001"), ("--seed", "1" * 50)],
)
def test_evolve_options_have_the_run_directorys_bounds(
    option: str, value: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as info:
        main(["evolve", SEEDS[0], option, value])
    assert info.value.code == 2
    assert option in capsys.readouterr().err


# -- 4, 9: one writer; stopping; resuming -------------------------------------------------


def test_a_second_writer_is_refused_naming_the_holder(
    run_copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    holder = RunDirectory.open(run_copy, writer="zeigler evolve --resume")
    try:
        before = snapshot(run_copy)
        rc, _, err = cli(capsys, "evolve", "--resume", str(run_copy), "--generations", "3")
        assert rc == 2 and f"being written by zeigler evolve --resume (pid {os.getpid()}" in err
        rc, _, err = cli(capsys, "evolve", *SEEDS, *TINY, "--out", str(run_copy))
        assert rc == 2 and "already exists and is not empty" in err
        assert snapshot(run_copy) == before
        rc, out, _ = cli(capsys, "show", str(run_copy))  # reading needs no lock
        assert rc == 0 and "2 of 2 generations done" in out
    finally:
        holder.close()
    assert (run_copy / LOCK_FILE).read_text() == ""


def test_a_new_run_into_a_directory_being_written_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "new"
    holder = RunDirectory.create(out, {"seed": 1}, command="zeigler evolve")
    try:
        (out / "config.json").unlink()  # as if the other run had only just begun
        rc, _, err = cli(capsys, "evolve", SEEDS[0], *TINY, "--out", str(out), "--quiet")
        assert rc == 2 and "being written by zeigler evolve" in err
    finally:
        holder.close()
    assert not (out / "config.json").exists()


def test_fewer_generations_than_done_is_refused(
    run_copy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = snapshot(run_copy)
    rc, _, err = cli(capsys, "evolve", "--resume", str(run_copy), "--generations", "1")
    assert rc == 2 and "has done 2 generations already; give more than 2" in err
    assert snapshot(run_copy) == before
    rc, out, _ = cli(capsys, "evolve", "--resume", str(run_copy), "--generations", "2")
    assert rc == 0 and "2 generations" in out  # as many as done: nothing to do
    after = snapshot(run_copy)
    assert {k: v for k, v in after.items() if k != "curves.png"} == {
        k: v for k, v in before.items() if k != "curves.png"
    }


def _start(out: Path, generations: int = 2000) -> subprocess.Popen[bytes]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    cmd = [sys.executable, "-m", "zeigler", "evolve", *SEEDS, *TINY, "--out", str(out)]
    proc = subprocess.Popen(
        [*cmd, "--generations", str(generations), "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
    )
    deadline = time.monotonic() + 60
    while not (out / "checkpoint.json").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    return proc


@pytest.mark.slow
def test_two_runs_at_once_one_is_refused_and_sigterm_saves(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "shared"
    first = _start(out)
    try:
        rc, _, err = cli(capsys, "evolve", *SEEDS, *TINY, "--seed", "8", "--out", str(out))
        assert rc == 2 and "already exists and is not empty" in err
        rc, _, err = cli(capsys, "evolve", "--resume", str(out), "--generations", "3000")
        assert rc == 2 and f"being written by zeigler evolve (pid {first.pid}" in err
        first.send_signal(signal.SIGTERM)
        stdout, stderr = first.communicate(timeout=60)
    finally:
        first.kill()
    assert first.returncode == 143, stderr.decode()
    assert b"SIGTERM: stopped after generation" in stdout and b"Traceback" not in stderr
    cfg = json.loads((out / "config.json").read_text())["config"]
    assert cfg["seed"] == 7
    done = json.loads((out / "checkpoint.json").read_text())["coevolution"]["generation"]
    rc, _, _ = cli(capsys, "evolve", "--resume", str(out), "--generations", str(done + 1))
    assert rc == 0


@pytest.mark.slow
def test_a_lock_left_by_a_killed_run_never_blocks(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "killed"
    proc = _start(out)
    proc.kill()
    proc.communicate(timeout=60)
    assert "pid" in (out / LOCK_FILE).read_text()  # left as it was: the kernel's lock is gone
    done = json.loads((out / "checkpoint.json").read_text())["coevolution"]["generation"]
    rc, _, err = cli(capsys, "evolve", "--resume", str(out), "--generations", str(done + 1))
    assert rc == 0, err


def test_sigterm_is_handled_like_ctrl_c() -> None:
    from zeigler.cli.evolve import STOP_SIGNALS, _sigint, _Stop

    stop = _Stop()
    said: list[str] = []
    stop.on_request = said.append
    with _sigint(stop):
        assert signal.getsignal(signal.SIGTERM) == stop.handler
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.01)
    assert stop.requested and stop.signum == signal.SIGTERM and said == ["SIGTERM"]
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL
    assert set(STOP_SIGNALS) == {signal.SIGINT, signal.SIGTERM}


# -- 6: write access --------------------------------------------------------------------------


def _read_only(monkeypatch: pytest.MonkeyPatch, where: Path) -> None:
    """Writes under ``where`` fail as on a read-only file system (root ignores chmod)."""
    real_open, real_mkstemp = os.open, __import__("tempfile").mkstemp

    def refuse(path: Any) -> None:
        if str(path).startswith(str(where)):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS))

    def fake_open(path: Any, flags: int, *a: Any, **k: Any) -> int:
        if flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT):
            refuse(path)
        return real_open(path, flags, *a, **k)

    def fake_mkstemp(*a: Any, **k: Any) -> tuple[int, str]:
        refuse(k.get("dir", ""))
        return real_mkstemp(*a, **k)

    monkeypatch.setattr("zeigler.rundir.os.open", fake_open)
    monkeypatch.setattr("zeigler.rundir.tempfile.mkstemp", fake_mkstemp)


def test_a_read_only_out_directory_is_an_error_before_the_first_generation(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "ro"
    out.mkdir()
    _read_only(monkeypatch, out)
    rc, _, err = cli(capsys, "evolve", SEEDS[0], *TINY, "--out", str(out), "--quiet")
    assert rc == 2 and f"{out}: cannot write the run directory: Read-only file system" in err
    assert list(out.iterdir()) == []


def test_a_read_only_run_is_refused_before_any_generation(
    run_copy: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    before = snapshot(run_copy)
    _read_only(monkeypatch, run_copy)
    called: list[int] = []
    monkeypatch.setattr("zeigler.coevolve.Coevolution.step", lambda self: called.append(1))
    rc, _, err = cli(capsys, "evolve", "--resume", str(run_copy), "--generations", "5")
    assert rc == 2 and "cannot write the run directory" in err and called == []
    assert snapshot(run_copy) == before


def test_a_file_as_out_is_named_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "empty"
    f.write_text("")
    rc, _, err = cli(capsys, "evolve", SEEDS[0], *TINY, "--out", str(f))
    assert rc == 2 and "is a file, not a directory" in err


# -- 7: zeigler run --maps N --------------------------------------------------------------


def test_held_out_chunks_are_the_held_out_seeds() -> None:
    from zeigler.coevolve import held_out_seeds
    from zeigler.heldout import held_out_chunks

    want = held_out_seeds(3, 23)
    got = [s for chunk in held_out_chunks(3, 23, chunk=5) for s in chunk]
    assert [(s.entropy, s.spawn_key) for s in got] == [(s.entropy, s.spawn_key) for s in want]
    assert all(
        np.array_equal(a.generate_state(4), b.generate_state(4))
        for a, b in zip(got, want, strict=True)
    )
    assert len(next(held_out_chunks(1, 10**12))) == 500  # made as needed


def test_run_gives_the_same_result_in_chunks(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    argv = ["run", SEEDS[0], "--maps", "12", "--json"]
    _, whole, _ = cli(capsys, *argv)
    monkeypatch.setattr("zeigler.cli.run.MAP_CHUNK", 5)
    _, chunked, _ = cli(capsys, *argv)
    a, b = json.loads(whole), json.loads(chunked)
    assert a.pop("mean_payoff") == pytest.approx(b.pop("mean_payoff"), abs=1e-12)
    assert a == b


def test_run_with_a_billion_maps_holds_one_chunk_at_a_time(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from robotsim import batch

    real = batch.run_episodes
    sizes: list[int] = []

    def counting(task: Any, ctl: Any, seeds: Any, sim: Any, **k: Any) -> Any:
        sizes.append(len(seeds))
        if len(sizes) == 3:
            raise KeyboardInterrupt  # a user stopping it
        return real(task, ctl, seeds[:2], sim, **k)

    monkeypatch.setattr(batch, "run_episodes", counting)
    argv = ["run", "--baseline", "random", "--task", "avoid", "--maps", "1000000000"]
    rc, _, err = cli(capsys, *argv)
    assert rc == 130 and err.strip() == "interrupted" and sizes == [500, 500, 500]


def test_run_shows_its_progress_on_a_terminal(capsys: pytest.CaptureFixture[str]) -> None:
    from zeigler.cli.run import _Progress
    from zeigler.heldout import Tally

    class Res:
        success = np.array([True, False])
        failure = np.array([0, 1], dtype=np.int8)
        payoff = np.array([1.0, 0.25])

    tally = Tally()
    tally.add(Res())
    progress = _Progress(1_000_000)
    progress.show(tally)
    progress.done()
    err = capsys.readouterr().err
    assert "maps 2/1000000 (0.0%), success 50.0% so far" in err and "left (Ctrl-C stops)" in err
    assert tally.failures == {0: 1, 1: 1} and tally.mean_payoff() == 0.625


# -- 8: symbolic links out of a run directory -----------------------------------------------


def test_a_rule_file_linked_out_of_the_run_is_refused(
    run_copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    secret = tmp_path / "secret.txt"
    secret.write_text("top secret first line\n")
    (run_copy / "avoider.rule").unlink()
    (run_copy / "avoider.rule").symlink_to(secret)
    (run_copy / "collaboration.rule").unlink()
    (run_copy / "collaboration.rule").symlink_to(secret)
    for argv in (["show", str(run_copy)], ["run", str(run_copy), "--maps", "1"]):
        rc, out, err = cli(capsys, *argv)
        assert rc == 2 and "a symbolic link out of the run directory" in err
        assert "secret" not in (out + err).replace(str(secret), "")


def test_a_checkpoint_linked_out_of_the_run_is_refused(
    run_copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    outside = tmp_path / "elsewhere.json"
    shutil.move(run_copy / "checkpoint.json", outside)
    (run_copy / "checkpoint.json").symlink_to(outside)
    rc, _, err = cli(capsys, "evolve", "--resume", str(run_copy), "--generations", "3")
    assert rc == 2 and "a symbolic link out of the run directory" in err


def test_a_link_inside_the_run_is_read(run_copy: Path, capsys: pytest.CaptureFixture[str]) -> None:
    shutil.move(run_copy / "avoider.rule", run_copy / "avoider-copy.rule")
    (run_copy / "avoider.rule").symlink_to("avoider-copy.rule")
    rc, out, _ = cli(capsys, "show", str(run_copy))
    assert rc == 0 and "avoider.rule" in out


# -- 10: the grammar however the package is imported; internal failures ----------------------


def test_the_source_tree_first_on_the_path_finds_the_grammar() -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, "-m", "zeigler", "check", "rules/avoid.rule"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout == "rules/avoid.rule: ok (10 rules)\n"


def test_a_grammar_that_cannot_be_loaded_is_an_internal_error(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from rulelang import syntax

    syntax._lark.cache_clear()
    monkeypatch.setattr(syntax, "GRAMMAR_FILE", "missing.lark")
    try:
        rc = main(["check", SEEDS[0]])
        out, err = capsys.readouterr()
    finally:
        syntax._lark.cache_clear()
    assert rc == 70 and out == ""
    assert "internal error: cannot load the rule grammar missing.lark" in err
    assert "not of your files" in err and "avoid.rule:1:1" not in err


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    from importlib.metadata import version

    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out == f"zeigler {version('zeigler')}\n"


# -- 11: the first run's rough edges ---------------------------------------------------------


def test_show_uses_the_languages_names(base_run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = cli(capsys, "show", str(base_run))
    assert rc == 0
    header = next(line for line in out.splitlines() if line.lstrip().startswith("speed"))
    assert header.split()[:3] == ["speed", "asonar_1", "asonar_2"]
    assert "change_in_speed" in header and "Δ" not in out and " sonar_1" not in out


def test_a_first_compilation_is_said_once() -> None:
    import io

    numba = pytest.importorskip("numba")
    from zeigler.cli._kernels import NOTICE, compile_notice

    @numba.njit
    def twice(x: int) -> int:
        return 2 * x

    said = io.StringIO()
    with compile_notice(said):
        assert twice(2) == 4 and twice(3) == 6
    assert said.getvalue() == NOTICE + "\n"
    again = io.StringIO()
    with compile_notice(again):
        assert twice(4) == 8  # compiled already
    assert again.getvalue() == ""
