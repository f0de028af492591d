"""Pictures: PNG and GIF of a recorded episode."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from robotsim import ReactiveController, SimConfig, render_episode, render_gif, run_episodes

pytest.importorskip("matplotlib")


def test_png_of_each_outcome(tmp_path: Path) -> None:
    cfg = SimConfig()
    res = run_episodes("combined", ReactiveController(cfg), range(12), cfg, record=True)
    for i in range(3):
        out = render_episode(res, tmp_path / f"ep{i}.png", episode=i, config=cfg)
        data = out.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ep0.png", "ep1.png", "ep2.png"]


def test_gif(tmp_path: Path) -> None:
    pytest.importorskip("PIL")
    cfg = SimConfig(max_step=12)
    res = run_episodes("avoid", ReactiveController(cfg), [0], cfg, record=True)
    out = render_gif(res, tmp_path / "ep.gif", config=cfg, fps=5)
    assert out.read_bytes()[:6] in (b"GIF87a", b"GIF89a")


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_pictures_get_the_mode_of_a_new_file(tmp_path: Path, umask: int) -> None:
    pytest.importorskip("PIL")
    cfg = SimConfig(max_step=6)
    res = run_episodes("avoid", ReactiveController(cfg), [0], cfg, record=True)
    old = os.umask(umask)
    try:
        png = render_episode(res, tmp_path / "ep.png", config=cfg)
        gif = render_gif(res, tmp_path / "ep.gif", config=cfg, fps=5)
    finally:
        os.umask(old)
    for p in (png, gif):  # not mkstemp's private 0600
        assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~umask
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ep.gif", "ep.png"]


def test_needs_recorded_results(tmp_path: Path) -> None:
    res = run_episodes("avoid", ReactiveController(), [0])
    with pytest.raises(ValueError, match="record=True"):
        render_episode(res, tmp_path / "x.png")
