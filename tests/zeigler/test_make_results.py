"""scripts/make_results.py: the measurements it makes and the page it writes (issue 6, item 9)."""

from __future__ import annotations

import importlib.util
import json
import re
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "make_results.py"


@pytest.fixture(scope="module")
def mr() -> ModuleType:
    spec = importlib.util.spec_from_file_location("make_results", SCRIPT)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["make_results"] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def _zeigler_run(*args: str) -> dict[str, float]:
    out = subprocess.run(
        [sys.executable, "-m", "zeigler", "run", *args, "--json"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout)


def _row(markdown: str, first_cell: str, second_cell: str | None = None) -> list[str]:
    """The cells of the first table row starting with these cells."""
    for line in markdown.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if (
            line.startswith("|")
            and cells[0] == first_cell
            and (second_cell is None or cells[1] == second_cell)
        ):
            return cells
    raise AssertionError(f"no table row {first_cell!r} / {second_cell!r}")


def test_run_measured_sees_the_childs_memory_and_time(mr: ModuleType, tmp_path: Path) -> None:
    child = (
        "import time\n"
        "b = bytearray(80 * 1024 * 1024)\n"
        "for i in range(0, len(b), 4096): b[i] = 1\n"
        "time.sleep(0.6)\n"
        "print('done')\n"
    )
    code, cost = mr.run_measured([sys.executable, "-c", child], tmp_path / "log")
    assert code == 0
    assert (tmp_path / "log").read_text() == "done\n"
    assert cost.maxrss_mib >= 80
    assert cost.tree_rss_mib >= 80  # sampled while it slept
    assert cost.wall_s >= 0.6
    assert cost.user_s + cost.sys_s < cost.wall_s  # it mostly slept

    code, _ = mr.run_measured([sys.executable, "-c", "raise SystemExit(3)"], tmp_path / "log2")
    assert code == 3


def test_random_rule_files_are_reproducible_and_use_the_seed_variables(
    mr: ModuleType, tmp_path: Path
) -> None:
    from rulelang.parser import read_text
    from zeigler.robot_schema import robot_schema
    from zeigler.species import parse_robot_source

    seeds = [ROOT / f for f in mr.SEED_FILES]
    a, b, c = tmp_path / "a.rule", tmp_path / "b.rule", tmp_path / "c.rule"
    mr.random_rule_file(a, 40, 1, seeds)
    mr.random_rule_file(b, 40, 1, seeds)
    mr.random_rule_file(c, 40, 2, seeds)
    assert a.read_text() == b.read_text()
    assert a.read_text() != c.read_text()
    schema = robot_schema()
    rs = parse_robot_source(read_text(a), str(a), schema)
    assert len(rs.rules) == 40 == mr.count_rules(a)
    assert rs.header.task == "combined"
    seed_sensors = {
        cond.sensor
        for f in seeds
        for r in parse_robot_source(read_text(f), str(f), schema).rules
        for cond in r.conditions
    }
    used = {cond.sensor for r in rs.rules for cond in r.conditions}
    assert used <= seed_sensors
    assert len(used) > 3


def test_previous_avoid_section_by_markers_or_by_heading(mr: ModuleType) -> None:
    old = (
        "# Results\n\n## Learning on the `avoid` task (one species)\n\nold numbers 67.5\n\n"
        "### From the weak seed\n\ntable\n\n## Coevolution\n\nother\n"
    )
    assert mr.previous_avoid_section(old) == (
        "## Learning on the `avoid` task (one species)\n\nold numbers 67.5\n\n"
        "### From the weak seed\n\ntable"
    )
    marked = f"x\n{mr.AVOID_START}\n## Learning on the `avoid` task\n\nkept\n{mr.AVOID_END}\n"
    assert mr.previous_avoid_section(marked) == "## Learning on the `avoid` task\n\nkept"
    assert mr.previous_avoid_section("# Results\n\nnothing\n") is None


def test_kept_avoid_section_keeps_its_numbers_in_results_json(
    mr: ModuleType, tmp_path: Path
) -> None:
    """--skip-avoid keeps the avoid section's text, and its data too (once it dropped it)."""
    path = tmp_path / "results.json"
    assert mr.previous_avoid_data(path) is None
    measured = {"date": "2026-12-16", "avoid": {"runs": [1, 2]}}
    path.write_text(json.dumps(measured), encoding="utf-8")
    kept = mr.previous_avoid_data(path)
    assert kept == {"measured": "2026-12-16", "data": {"runs": [1, 2]}}
    path.write_text(json.dumps({"date": "later", "avoid": None, "avoid_kept": kept}))
    assert mr.previous_avoid_data(path) == kept  # kept again, with its own date


def test_evolve_run_reuses_only_finished_runs(mr: ModuleType, tmp_path: Path) -> None:
    (tmp_path / "seed1-g3").mkdir()
    with pytest.raises(mr.ResultsError, match="exists already"):
        mr.evolve_run(tmp_path, 1, 3, 1, reuse=True)  # no record: not one this script finished
    record = {"name": "seed1-g3", "seed": 1, "generations": 3, "cost": {"wall_s": 1.5}}
    (tmp_path / "seed1-g3.json").write_text(json.dumps(record))
    assert mr.evolve_run(tmp_path, 1, 3, 1, reuse=True) == {**record, "reused": True}
    with pytest.raises(mr.ResultsError, match="exists already"):
        mr.evolve_run(tmp_path, 1, 3, 1, reuse=False)


@pytest.mark.slow
def test_quick_page_matches_zeigler_run(tmp_path: Path) -> None:
    out = tmp_path / "results.md"
    runs = tmp_path / "runs"
    out.write_text("# Results\n\n## Learning on the `avoid` task (old)\n\nKEPT 12.3\n")
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "--quick", "--out", str(out), "--runs", str(runs)],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    md = out.read_text()
    assert "Generated by `scripts/make_results.py`" in md
    assert "--quick" in md
    for heading in (
        "### Held-out success at density 0.1",
        "### What the numbers say",
        "### Across obstacle densities",
        "### Learning curves",
        "### What a run costs",
    ):
        assert heading in md
    assert "KEPT 12.3" in md  # --quick skips the avoid runs and keeps the old section

    # the collaboration's row is what `zeigler run` says of the run directory
    run_dir = runs / "seed1-g3"
    ev = _zeigler_run(str(run_dir), "--task", "combined", "--maps", "10", "--seed", "1")
    cells = _row(md, "**collaboration**", "seed 1, 3 gen.")
    assert cells[3] == f"{100 * ev['success_rate']:.1f}%"
    assert cells[4] == f"{100 * ev['ci_low']:.1f}–{100 * ev['ci_high']:.1f}"
    assert cells[5] == f"{ev['mean_payoff']:.3f}"
    assert int(cells[2]) == len(
        re.findall(r"^if ", (run_dir / "collaboration.rule").read_text(), re.M)
    )

    # the reactive baseline at the other density, in the density table
    ev = _zeigler_run(
        "--baseline", "reactive", "--task", "combined", "--maps", "10", "--density", "0.05"
    )
    rate = f"{100 * ev['success_rate']:.1f}% ({100 * ev['ci_low']:.1f}–{100 * ev['ci_high']:.1f})"
    cells = _row(md, "reactive baseline", rate)
    assert len(cells) == 3  # controller, density 0.05, density 0.1

    for pic in ("curves.png", "density.png"):
        assert (tmp_path / "results" / pic).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"(results/{pic})" in md
    data = json.loads((tmp_path / "results" / "results.json").read_text())
    run = data["runs"][0]
    assert run["cost"]["wall_s"] > 0 and run["cost"]["maxrss_mib"] > 10
    assert max(run["curves"]["collaboration"]["generation"]) == 3

    # rendering again from the numbers gives the same page
    again = tmp_path / "again.md"
    again.write_text(out.read_text())
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "--from-json", str(tmp_path / "results" / "results.json"),
         "--out", str(again), "--pictures", str(tmp_path / "results")],
        cwd=ROOT, capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert again.read_text() == md
