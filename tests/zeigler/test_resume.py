"""A run stopped anywhere, even by SIGKILL, and resumed gives the run directory of an
uninterrupted run (zeigler.run.Run; docs/design.md §8.9)."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from robotsim.config import SimConfig
from rulelang.errors import ZeiglerError
from tests.zeigler.test_cli_evolve import SEEDS, TINY, same_run_directory
from zeigler.coevolve import CoevolutionConfig
from zeigler.config import ZeiglerConfig
from zeigler.robot_schema import robot_schema
from zeigler.run import Run, RunSpec
from zeigler.rundir import RunBusyError
from zeigler.species import load_species

GENERATIONS = 8


def tiny_spec(generations: int) -> RunSpec:
    """A run as small as ``zeigler evolve SEEDS TINY`` makes, in process."""
    base = ZeiglerConfig()
    rc = base.racing
    start = None if rc.start_problems is None else min(rc.start_problems, 16)
    racing = dataclasses.replace(
        rc, screen_problems=8, confirm_problems=8, start_problems=start, episodes=60
    )
    zcfg = base.replace(max_population=60, racing=racing)
    species = tuple(load_species(SEEDS, robot_schema()))
    return RunSpec(species, zcfg, CoevolutionConfig(), 7, generations, SimConfig())


def run_to_the_end(r: Run) -> None:
    with r:
        while not r.done:
            r.step()
        r.finish()


def test_a_resumed_run_gives_the_directory_of_an_uninterrupted_one(tmp_path: Path) -> None:
    spec = tiny_spec(4)
    # the same name in each: the same title on curves.png
    straight, killed, stopped = (tmp_path / n / "run" for n in ("straight", "killed", "stopped"))
    run_to_the_end(Run.new(straight, spec))
    with Run.new(killed, spec) as r:  # as a SIGKILL leaves it: no finish
        r.step()
        r.step()
    with Run.new(stopped, spec) as r:  # as Ctrl-C leaves it: the collaboration caught up
        r.step()
        r.finish()
    for d, done in ((killed, 2), (stopped, 1)):
        r = Run.resume(d)
        assert (r.generation, r.planned) == (done, 4)
        run_to_the_end(r)
        same_run_directory(straight, d)


def test_resume_checks_the_run_before_it_loads_anything(tmp_path: Path) -> None:
    d = tmp_path / "run"
    with Run.new(d, tiny_spec(3)) as r:
        r.step()
        r.step()
        with pytest.raises(RunBusyError):
            Run.resume(d)  # one writer at a time
    before = (d / "checkpoint.json").read_bytes()

    def refuse(spec: RunSpec, path: Path) -> None:
        assert (
            path == d
            and spec.seed == 7
            and [s.name for s in spec.species]
            == [
                "avoider",
                "tracker",
            ]
        )
        raise ZeiglerError("not this one")

    with pytest.raises(ZeiglerError, match="not this one"):
        Run.resume(d, check=refuse)
    with pytest.raises(ZeiglerError, match="has done 2 generations already"):
        Run.resume(d, generations=1)
    assert (d / "checkpoint.json").read_bytes() == before
    with Run.resume(d, generations=5) as r:  # a resume may extend the plan
        assert (r.generation, r.planned) == (2, 5)
        r.step()
    with Run.resume(d) as r:  # and the checkpoint keeps the extended plan
        assert (r.generation, r.planned) == (3, 5)


def evolve(out: Path, generations: int | None = None, *, resume: bool = False) -> list[str]:
    argv = ["--resume", str(out)] if resume else [*SEEDS, *TINY, "--out", str(out)]
    if generations is not None:
        argv += ["--generations", str(generations)]
    return [sys.executable, "-m", "zeigler", "evolve", *argv, "--quiet"]


def generations_done(run_dir: Path) -> int:
    """The species' generation of the last history line (0 before the first)."""
    try:
        lines = (run_dir / "history.jsonl").read_text().splitlines()
    except FileNotFoundError:
        return 0
    return int(json.loads(lines[-1])["generation"]) if lines else 0


def test_sigkill_and_resume_gives_the_same_run_directory(tmp_path: Path) -> None:
    straight, killed = tmp_path / "straight" / "run", tmp_path / "killed" / "run"
    subprocess.run(evolve(straight, GENERATIONS), check=True, timeout=300)
    rng = np.random.default_rng(int.from_bytes(os.urandom(4), "little"))
    kill_after = int(rng.integers(2, GENERATIONS // 2 + 1))
    proc = subprocess.Popen(evolve(killed, GENERATIONS), stdout=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 240
        while generations_done(killed) < kill_after and proc.poll() is None:
            assert time.monotonic() < deadline
            time.sleep(0.002)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    stopped_at = generations_done(killed)
    assert 0 < stopped_at < GENERATIONS, "the run finished before it could be killed"
    # resume (twice: stop half-way through the rest first)
    middle = (stopped_at + GENERATIONS) // 2
    subprocess.run(evolve(killed, middle, resume=True), check=True, timeout=300)
    subprocess.run(evolve(killed, GENERATIONS, resume=True), check=True, timeout=300)
    same_run_directory(straight, killed)
    leftovers = [p.name for p in killed.iterdir() if p.name.endswith(".tmp")]
    assert all(p.startswith(".") for p in leftovers)  # a write the kill cut short, hidden
