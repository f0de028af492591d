"""scripts/make_results.py: its measurements and the page it writes (docs/results.md)."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = ROOT / "scripts"


def _load(name: str, path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def measure() -> ModuleType:
    return _load("results.measure", SCRIPTS / "results" / "measure.py")


def test_run_measured_sees_the_childs_memory_and_time(measure: ModuleType, tmp_path: Path) -> None:
    child = (
        "import time\n"
        "b = bytearray(80 * 1024 * 1024)\n"
        "for i in range(0, len(b), 4096): b[i] = 1\n"
        "time.sleep(0.6)\n"
        "print('done')\n"
    )
    cost = measure.run_measured([sys.executable, "-c", child], tmp_path / "log")
    assert cost.peak_mib >= 80 and cost.wall_s >= 0.6
    assert (tmp_path / "log").read_text().strip() == "done"
    with pytest.raises(measure.ResultsError):
        measure.run_measured([sys.executable, "-c", "raise SystemExit(3)"], tmp_path / "bad")


@pytest.fixture(scope="module")
def page(tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path]:
    runs = tmp_path_factory.mktemp("runs")
    out = runs / "results.md"
    argv = ["--quick", "--seeds", "1", "--runs", str(runs), "--maps", "20", "--out", str(out)]
    subprocess.run([sys.executable, str(SCRIPTS / "make_results.py"), *argv], cwd=ROOT, check=True)
    return out.read_text(), runs


def test_the_quick_page_holds_every_section(page: tuple[str, Path]) -> None:
    text, _ = page
    assert "Quick mode" in text
    for heading in (
        "## From the shipped seeds: the main job",
        "## From weak seeds",
        "## Success against robot-steps, beside outside learners",
        "## The evolved collaboration of run seed 1",
    ):
        assert heading in text


def test_the_page_shows_what_zeigler_compare_says(page: tuple[str, Path]) -> None:
    text, runs = page
    res = json.loads((runs / "results.json").read_text())
    c = res["compare"]["main-1/seeds"]
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "zeigler",
            "compare",
            str(runs / "main-1"),
            "rules/avoid.rule+rules/track.rule",
            "--task",
            "combined",
            "--maps",
            "20",
            "--seed",
            "5",
            "--json",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    assert json.loads(out.stdout) == c
    row = next(ln for ln in text.splitlines() if ln.startswith("| 1 |"))
    assert f"{100 * c['a']['success_rate']:.1f}%" in row


def test_budget_checkpoints_are_sets_the_run_held(
    measure: ModuleType, page: tuple[str, Path]
) -> None:
    _, runs = page
    run = runs / "main-1"
    lines = measure.history(run)
    total = measure.total_steps(lines)
    got = measure.at_budgets(run, [total // 2, total, total + 1])
    assert total // 2 in got and total in got and total + 1 not in got
    from rulelang.parser import parse
    from zeigler.robot_schema import robot_schema

    final = parse((run / "collaboration.rule").read_text(), schema=robot_schema()).rules
    assert parse(got[total].read_text(), schema=robot_schema()).rules == final
