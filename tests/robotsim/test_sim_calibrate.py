"""The calibration script: tables and the in-place update of a documented page."""

from __future__ import annotations

from pathlib import Path

from robotsim.calibrate import BEGIN, END, main


def test_calibrate_rewrites_only_the_marked_section(tmp_path: Path) -> None:
    page = tmp_path / "calibration.md"
    page.write_text(f"# prose before\n{BEGIN}\nold tables\n{END}\nprose after\n", encoding="utf-8")
    assert main(["--episodes", "4", "--densities", "0.1", "--out", str(page)]) == 0
    text = page.read_text(encoding="utf-8")
    assert text.startswith("# prose before\n" + BEGIN) and text.endswith(END + "\nprose after\n")
    assert "old tables" not in text
    assert "| 0.10 | reactive |" in text and "| 0.10 | circle |" in text
    assert "| sensor width 10 | reactive |" in text
