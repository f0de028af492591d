"""Pictures: PNG and GIF of a recorded episode."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import pytest

from robotsim import ReactiveController, SimConfig, render_episode, render_gif, run_episodes
from robotsim.render import draw_episode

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


class _Still:
    """A controller that never moves: every labelled step is at the start."""

    def reset(self, streams: object) -> None:
        pass

    def act(self, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        return np.zeros((obs.shape[0], 2))


@pytest.mark.parametrize("controller", ["reactive", "still"])
def test_episode_picture_labels_do_not_overlap_and_the_title_names_the_task(
    controller: str,
) -> None:
    import matplotlib.pyplot as plt

    cfg = SimConfig()
    ctl = ReactiveController(cfg) if controller == "reactive" else _Still()
    res = run_episodes("avoid", ctl, [3], cfg, record=True)
    steps = [0, 10, 20, 25, 30, 40, 50, 60, 75, 99]
    fig = draw_episode(res, config=cfg, fan_steps=steps, task="avoid")
    try:
        ax = fig.axes[0]
        renderer = fig.canvas.get_renderer()
        labels = [t for t in ax.texts if t.get_text()[:1].isdigit()]
        shown = sorted(int(n) for t in labels for n in t.get_text().split(", "))
        assert shown == [t for t in steps if t <= int(res.trajectories.end_step[0])]
        boxes = [t.get_window_extent(renderer) for t in labels]
        assert not any(a.overlaps(b) for k, a in enumerate(boxes) for b in boxes[k + 1 :])
        assert ax.get_title().startswith("task avoid: ")
        legend = ax.get_legend().get_window_extent(renderer)
        assert legend.x0 >= ax.get_window_extent(renderer).x1  # beside the map
    finally:
        plt.close(fig)
