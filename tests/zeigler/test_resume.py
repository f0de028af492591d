"""Kill an evolving run with SIGKILL at a random generation, resume it, and get byte-identical
outputs to an uninterrupted run with the same seed (issue 5 items 7 and 9)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rulelang.ast import RuleSet
from rulelang.errors import ZeiglerError
from zeigler.config import ZeiglerConfig
from zeigler.driver import run_species
from zeigler.rundir import RunDirectory
from zeigler.task import PursuitTask

CONFIG = {
    "max_population": 150,
    "problem_space_size": 12,
    "p_best": 6,
    "p_random": 6,
    "problems": 16,
    "retest_problems": 24,
}
GENERATIONS = 120
OUTPUTS = ("checkpoint.json", "history.jsonl", "best.rule", "config.json")


def driver(run_dir: Path, generations: int) -> list[str]:
    return [
        sys.executable,
        "-m",
        "zeigler.driver",
        str(run_dir),
        "--task",
        "pursuit",
        "--seed",
        "7",
        "--generations",
        str(generations),
        "--config",
        json.dumps(CONFIG),
    ]


def generations_done(run_dir: Path) -> int:
    try:
        return len((run_dir / "history.jsonl").read_text().splitlines())
    except FileNotFoundError:
        return 0


def outputs(run_dir: Path) -> dict[str, bytes]:
    return {name: (run_dir / name).read_bytes() for name in OUTPUTS}


def test_sigkill_and_resume_is_byte_identical(tmp_path: Path) -> None:
    straight = tmp_path / "straight"
    subprocess.run(driver(straight, GENERATIONS), check=True, timeout=120)
    assert generations_done(straight) == GENERATIONS

    rng = np.random.default_rng(int.from_bytes(os.urandom(4), "little"))
    kill_after = int(rng.integers(3, GENERATIONS // 2))
    killed = tmp_path / "killed"
    proc = subprocess.Popen(driver(killed, GENERATIONS))
    try:
        deadline = time.monotonic() + 60
        while generations_done(killed) < kill_after and proc.poll() is None:
            assert time.monotonic() < deadline
            time.sleep(0.002)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    stopped_at = generations_done(killed)
    assert 0 < stopped_at < GENERATIONS, "the run finished before it could be killed"
    # resume (possibly twice: stop half-way through the rest first)
    middle = (stopped_at + GENERATIONS) // 2
    subprocess.run(driver(killed, middle), check=True, timeout=120)
    subprocess.run(driver(killed, GENERATIONS), check=True, timeout=120)
    assert outputs(killed) == outputs(straight)
    leftovers = [p.name for p in killed.iterdir() if p.name.endswith(".tmp")]
    assert not leftovers or all(p.startswith(".") for p in leftovers)


def test_run_species_in_process_resumes_and_checks_the_configuration(tmp_path: Path) -> None:
    cfg = ZeiglerConfig.from_json(CONFIG)
    task = PursuitTask()
    a = run_species(tmp_path / "a", RuleSet(()), task, cfg, 3, 8)
    run_species(tmp_path / "b", RuleSet(()), task, cfg, 3, 5)
    b = run_species(tmp_path / "b", RuleSet(()), task, cfg, 3, 8)
    assert json.dumps(a.state_dict()) == json.dumps(b.state_dict())
    assert outputs(tmp_path / "a") == outputs(tmp_path / "b")
    assert len(RunDirectory.open(tmp_path / "b").read_history()) == 8
    with pytest.raises(ZeiglerError, match="another configuration"):
        run_species(tmp_path / "b", RuleSet(()), task, cfg.replace(problems=5), 3, 9)
