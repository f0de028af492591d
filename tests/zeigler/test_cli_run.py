"""`zeigler run`: held-out success rates, baselines, collaborations, render, trace, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from zeigler.cli import main
from zeigler.heldout import wilson_interval

ROOT = Path(__file__).resolve().parents[2]
SEEDS = [str(ROOT / "rules" / "avoid.rule"), str(ROOT / "rules" / "track.rule")]
#: species names from the seed files' headers
AVOID, TRACK = (
    next(ln.split()[1] for ln in Path(p).read_text().splitlines() if ln.startswith("species "))
    for p in SEEDS
)


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict[str, object]:
    assert main(["run", *argv, "--json"]) == 0
    out = capsys.readouterr().out
    lines = [x for x in out.splitlines() if x.startswith("{")]
    assert len(lines) == 1
    return json.loads(lines[0])  # type: ignore[no-any-return]


@pytest.mark.parametrize(
    ("k", "n", "lo", "hi"),
    [
        (0, 10, 0.0, 0.2775),
        (5, 10, 0.2366, 0.7634),
        (10, 10, 0.7225, 1.0),
        (81, 100, 0.7222, 0.8749),
    ],
    ids=["none", "half", "all", "81-of-100"],
)
def test_wilson_interval_matches_worked_values(k: int, n: int, lo: float, hi: float) -> None:
    got = wilson_interval(k, n)
    assert got == pytest.approx((lo, hi), abs=1e-4)


def test_json_report_of_one_rule_file(capsys: pytest.CaptureFixture[str]) -> None:
    d = run_json(capsys, SEEDS[0], "--maps", "12", "--seed", "3")
    assert d["task"] == "avoid"  # from the file's header
    assert d["maps"] == 12
    rate = d["success_rate"]
    assert isinstance(rate, float) and 0.0 <= rate <= 1.0
    assert d["ci_low"] <= rate <= d["ci_high"]  # type: ignore[operator]
    assert 0.0 <= d["mean_payoff"] <= 1.0  # type: ignore[operator]


def test_same_seed_same_result_and_other_seed_other_maps(
    capsys: pytest.CaptureFixture[str],
) -> None:
    a = run_json(capsys, "--baseline", "reactive", "--task", "avoid", "--maps", "30", "--seed", "1")
    b = run_json(capsys, "--baseline", "reactive", "--task", "avoid", "--maps", "30", "--seed", "1")
    c = run_json(capsys, "--baseline", "random", "--task", "avoid", "--maps", "30", "--seed", "1")
    assert a == b
    assert a["controller"] == "reactive baseline" and c["controller"] == "random baseline"
    assert a["mean_payoff"] > c["mean_payoff"]  # type: ignore[operator]


def test_several_files_run_as_a_collaboration_on_the_combined_task(
    capsys: pytest.CaptureFixture[str],
) -> None:
    d = run_json(capsys, *SEEDS, "--maps", "10")
    assert d["task"] == "combined" and "+" in str(d["controller"])


def test_several_files_merge_as_evolve_does_whatever_their_order(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """The fitter file on the combined task decides contradictions (docs/design.md §6), measured
    on maps apart from the held-out ones, so the order of the files does not matter
    (it used to: the file given first decided, and avoid + track scored 0%)."""
    a = run_json(capsys, *SEEDS, "--maps", "40")
    b = run_json(capsys, *SEEDS[::-1], "--maps", "40")
    fit = a["merge_fitness"]
    assert isinstance(fit, dict) and fit == b["merge_fitness"]
    assert fit[SEEDS[1]] > fit[SEEDS[0]]  # the tracker is the fitter on the combined task
    for k in ("success_rate", "mean_payoff", "failures"):
        assert a[k] == b[k]
    assert a["success_rate"] > 0.2  # type: ignore[operator]
    assert main(["run", *SEEDS, "--maps", "5"]) == 0
    assert f"merged: contradictions go to {SEEDS[1]}" in capsys.readouterr().out


def test_failures_are_counted_by_reason(capsys: pytest.CaptureFixture[str]) -> None:
    d = run_json(capsys, "--baseline", "random", "--task", "combined", "--maps", "20")
    failures = d["failures"]
    assert isinstance(failures, dict) and set(failures) == {"collision", "lost", "too_close"}
    assert sum(failures.values()) == round(20 * (1 - d["success_rate"]))  # type: ignore[operator]
    assert main(["run", "--baseline", "random", "--task", "combined", "--maps", "20"]) == 0
    assert "failed: " in capsys.readouterr().out


def test_plain_output_names_the_interval(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", SEEDS[1], "--maps", "5", "--task", "combined"]) == 0
    out = capsys.readouterr().out
    assert "95% CI" in out and "task combined" in out and "\x1b" not in out


def test_render_and_trace(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "first.png"
    assert main(["run", SEEDS[0], "--maps", "3", "--render", str(png), "--trace"]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    out = capsys.readouterr().out
    assert "inference trace" in out


def test_run_directory_output_can_be_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "r"
    tiny = ["--population", "50", "--problems", "3", "--retest", "3", "--generations", "2"]
    assert main(["evolve", *SEEDS, *tiny, "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    d = run_json(capsys, str(out), "--maps", "10")  # the directory = its collaboration.rule
    assert d["task"] == "combined" and str(d["controller"]).endswith("collaboration.rule")
    d = run_json(capsys, str(out / f"{AVOID}.rule"), str(out / f"{TRACK}.rule"), "--maps", "10")
    assert d["maps"] == 10


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["/nonexistent/x.rule"], "no such file"),
        ([], "give one or more rule files"),
        (["--baseline", "reactive"], "--task"),
        (["SEED0", "--baseline", "random"], "not both"),
        (["SEED0", "SEED1", "--trace"], "--trace"),
        (["SEED0", "--density", "2"], "obstacle_density"),
        (["BAD"], "BAD"),
    ],
    ids=["missing", "nothing", "baseline-no-task", "both", "trace-two", "density", "invalid"],
)
def test_bad_input_exits_2_without_a_traceback(
    tmp_path: Path, argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.rule"
    bad.write_text("if ((o_sr_3 is [10])) then ((change_in_angle is [10]))\n")
    subst = {"SEED0": SEEDS[0], "SEED1": SEEDS[1], "BAD": str(bad)}
    args = [subst.get(a, a) for a in argv]
    assert main(["run", *args, "--maps", "2"]) == 2
    err = capsys.readouterr().err
    assert message.replace("BAD", str(bad)) in err and "Traceback" not in err


def test_unknown_task_is_an_argument_error() -> None:
    with pytest.raises(SystemExit) as e:
        main(["run", SEEDS[0], "--task", "dance"])
    assert e.value.code == 2


def test_a_table_file_runs_like_the_same_rules_in_the_rule_language(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`.table` files (dissertation 4.4.1) are read as tables by `zeigler run` too."""
    table = ROOT / "examples" / "generation_789.table"
    assert main(["convert", str(table), "--to", "rule", "-o", str(tmp_path / "g789.rule")]) == 0
    capsys.readouterr()
    as_table = run_json(capsys, str(table), "--task", "avoid", "--maps", "20")
    as_rules = run_json(capsys, str(tmp_path / "g789.rule"), "--task", "avoid", "--maps", "20")
    assert as_table["success_rate"] == as_rules["success_rate"]
    assert as_table["mean_payoff"] == as_rules["mean_payoff"]
