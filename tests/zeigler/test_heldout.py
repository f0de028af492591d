"""Held-out statistics and `zeigler compare` (zeigler.heldout, zeigler.cli.compare)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from zeigler.cli import main
from zeigler.heldout import HeldOut, compare, mcnemar_exact, wilson_interval

ROOT = Path(__file__).resolve().parents[2]


def test_mcnemar_exact_by_hand() -> None:
    assert mcnemar_exact(0, 0) == 1.0
    # 3 against 0: P(X <= 0) * 2 for X ~ Bin(3, 1/2) = 2/8
    assert mcnemar_exact(3, 0) == pytest.approx(0.25)
    assert mcnemar_exact(0, 3) == pytest.approx(0.25)
    # 10 against 2: 2 * (1 + 12 + 66) / 4096
    assert mcnemar_exact(10, 2) == pytest.approx(2 * 79 / 4096)
    assert mcnemar_exact(5, 5) == 1.0


def _held(success: list[int]) -> HeldOut:
    s = np.array(success, dtype=bool)
    return HeldOut("x", "combined", 5, s, s.astype(float), np.zeros(s.size, np.int8))


def test_compare_counts_the_discordant_maps() -> None:
    a = _held([1, 1, 1, 0, 1, 0])
    b = _held([1, 0, 0, 0, 1, 1])
    c = compare(a, b)
    assert (c.only_a, c.only_b) == (2, 1)
    assert c.diff == pytest.approx(1 / 6)
    assert c.diff_low < c.diff < c.diff_high
    assert c.p_value == pytest.approx(mcnemar_exact(2, 1))
    with pytest.raises(ValueError):
        compare(a, _held([1, 0]))


def test_wilson_interval_ends() -> None:
    assert wilson_interval(10, 10)[1] == 1.0 and wilson_interval(0, 10)[0] == 0.0
    lo, hi = wilson_interval(50, 100)
    assert lo < 0.5 < hi and math.isclose(0.5 - lo, hi - 0.5, rel_tol=1e-9)


def test_zeigler_compare_on_the_same_maps(capsys: pytest.CaptureFixture[str]) -> None:
    avoid = str(ROOT / "rules" / "avoid.rule")
    code = main(
        ["compare", avoid, "baseline:reactive", "--task", "avoid", "--maps", "30", "--json"]
    )
    assert code == 0
    d = json.loads(capsys.readouterr().out)
    assert d["maps"] == 30 and d["task"] == "avoid"
    assert (
        d["a"]["controller"].endswith("avoid.rule") and d["b"]["controller"] == "reactive baseline"
    )
    assert 0.0 <= d["mcnemar_p"] <= 1.0
    # the same figures zeigler run prints for each side
    assert main(["run", avoid, "--maps", "30", "--json", "--per-map"]) == 0
    run = json.loads(capsys.readouterr().out)
    assert run["success_rate"] == d["a"]["success_rate"]
    assert len(run["success_by_map"]) == 30 and sum(run["success_by_map"]) == round(
        30 * run["success_rate"]
    )


def test_zeigler_compare_refuses_an_unknown_baseline(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["compare", "baseline:nope", "baseline:reactive", "--task", "avoid"]) == 2
    assert "unknown baseline" in capsys.readouterr().err
