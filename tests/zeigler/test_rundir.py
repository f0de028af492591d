"""Run directories: atomic writes, format check, checkpoint and history lines."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from rulelang.ast import Header, RuleSet
from rulelang.errors import ZeiglerError
from zeigler.rundir import RunBusyError, RunDirectory, atomic_write_text, dumps, read_json


def test_atomic_write_leaves_no_temporary_files(tmp_path: Path) -> None:
    p = tmp_path / "x.json"
    atomic_write_text(p, "one")
    atomic_write_text(p, "two")
    assert p.read_text() == "two"
    assert os.listdir(tmp_path) == ["x.json"]


def test_failed_write_keeps_the_old_file(tmp_path: Path) -> None:
    p = tmp_path / "x.txt"
    atomic_write_text(p, "old")

    with pytest.raises(TypeError):
        atomic_write_text(p, 42)  # type: ignore[arg-type]
    assert p.read_text() == "old" and os.listdir(tmp_path) == ["x.txt"]


def test_read_json_errors_name_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{\n  nope")
    with pytest.raises(ZeiglerError, match=r"bad\.json:2:3: invalid JSON"):
        read_json(bad)
    with pytest.raises(ZeiglerError, match="no such file"):
        read_json(tmp_path / "missing.json")


def test_create_open_and_format_version(tmp_path: Path) -> None:
    rd = RunDirectory.create(tmp_path / "run", {"seed": 3})
    with pytest.raises(RunBusyError, match="being written by"):  # its writer holds it
        RunDirectory.create(tmp_path / "run", {})
    rd.close()
    assert RunDirectory.open(tmp_path / "run").config == {"seed": 3}
    with pytest.raises(ZeiglerError, match="already holds a run"):
        RunDirectory.create(tmp_path / "run", {})
    with pytest.raises(ZeiglerError, match="not a run directory"):
        RunDirectory.open(tmp_path / "elsewhere")
    rd.run_file.write_text(json.dumps({"format": "zeigler-run/99", "config": {}}))
    with pytest.raises(ZeiglerError, match="unsupported run format"):
        RunDirectory.open(tmp_path / "run")


def test_checkpoint_writes_history_lines_and_repairs_them(tmp_path: Path) -> None:
    rd = RunDirectory.create(tmp_path, {})
    state = {"x": 1.5, "history_lines": [{"generation": 1}, {"generation": 2}]}
    rd.save_checkpoint(state)
    assert rd.load_checkpoint() == state
    assert rd.read_history() == state["history_lines"]
    # a crash after the checkpoint but before history.jsonl: the next load repairs it
    rd.history_file.write_text('{"generation": 1}\n{"generation": 2}\n{"generation": 3}\n')
    rd.load_checkpoint()
    assert rd.read_history() == state["history_lines"]
    assert rd.checkpoint_file.read_text() == dumps(state, compact=True)


def test_append_history_and_rule_files(tmp_path: Path) -> None:
    rd = RunDirectory.create(tmp_path, {})
    rd.append_history([{"a": 1}])
    rd.append_history([{"a": 2}])
    assert rd.read_history() == [{"a": 1}, {"a": 2}]
    p = rd.write_rule_file("best.rule", "if () then ()\n")
    assert p.read_text() == "if () then ()\n"
    for bad in ("../x.rule", "", ".hidden"):
        with pytest.raises(ZeiglerError):
            rd.write_rule_file(bad, "")


def test_fragments_give_the_same_checkpoint_text() -> None:
    """The cached JSON fragments of master sets encode exactly what to_json() would."""
    import numpy as np

    from zeigler.config import ZeiglerConfig
    from zeigler.evolve import Zeigler
    from zeigler.rundir import dumps
    from zeigler.task import PursuitTask

    task = PursuitTask()
    seed = RuleSet(task.optimal_rules()[:1], Header("p", "pursuit"))
    cfg = ZeiglerConfig(max_population=40, problem_space_size=6, problems=8, retest_problems=8)
    z = Zeigler("p", seed, task, cfg, np.random.SeedSequence(4))
    for _ in range(3):
        z.step()
        z.feedback([z.best_rule_ids()[0]], [1.25])
        plain = dumps({"s": z.state_dict(), "n": "\x00"}, compact=True)
        assert dumps({"s": z.state_dict(fragments=True), "n": "\x00"}, compact=True) == plain


def test_background_writes_land_in_order_and_failures_surface(tmp_path: Path) -> None:
    rd = RunDirectory.create(tmp_path / "run", {"x": 1})
    rd.write_in_background()
    for k in range(20):  # the last submission of a file wins
        rd.save_checkpoint({"k": k, "history_lines": [{"generation": g} for g in range(k + 1)]})
    rd.flush()
    assert read_json(rd.checkpoint_file)["k"] == 19
    assert len(rd.read_history()) == 20
    (tmp_path / "run" / "a.rule").mkdir()  # a directory in the way: the rename fails
    rd.write_rule_file("a.rule", "x\n")
    with pytest.raises(ZeiglerError, match="cannot write the run directory"):
        rd.flush()
    rd.close()
    assert read_json(rd.checkpoint_file)["k"] == 19  # nothing lost
