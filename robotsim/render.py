"""Pictures of episodes: map, robot and object paths, sonar fans, the end point (PNG / GIF).

matplotlib is imported only when a picture is drawn (Agg backend, no display needed).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from robotsim.batch import EpisodeResults, Trajectories
from robotsim.config import SimConfig
from robotsim.observation import observation_layout
from robotsim.tasks import Failure

__all__ = ["RenderError", "draw_episode", "render_episode", "render_gif"]


class RenderError(RuntimeError):
    """Raised when a picture cannot be drawn, e.g. matplotlib is not installed."""


_FAILURE_LABEL = {
    Failure.NONE: "success",
    Failure.COLLISION: "collision",
    Failure.LOST: "object lost",
    Failure.TOO_CLOSE: "too close to start",
}


def _pyplot() -> Any:
    try:
        import matplotlib
    except ImportError as e:
        raise RenderError("drawing pictures needs matplotlib: pip install 'zeigler[plot]'") from e

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _draw_map(ax: Any, occ: np.ndarray, config: SimConfig) -> None:
    from matplotlib.colors import ListedColormap

    ax.imshow(
        occ.astype(float),
        origin="lower",
        extent=(0, config.maxx, 0, config.maxy),
        cmap=ListedColormap(["white", "#555555"]),
        vmin=0,
        vmax=1,
        interpolation="nearest",
    )
    ax.set_xlim(0, config.maxx)
    ax.set_ylim(0, config.maxy)
    ax.set_aspect("equal")
    ax.plot([0, config.maxx, config.maxx, 0, 0], [0, 0, config.maxy, config.maxy, 0], "k-", lw=2)


def _draw_fan(ax: Any, traj: Trajectories, i: int, t: int, config: SimConfig) -> None:
    """Sonar cells as wedges out to their reading (faint when nothing is seen)."""
    from matplotlib.patches import Wedge

    x, y = traj.robot[i, t]
    h = traj.heading[i, t]
    obs = traj.obs[i, t]
    layout = observation_layout(config)
    if not (np.isfinite(x) and obs[layout.speed] >= 0):
        return
    half = 0.5 * config.viewing_angle
    sonar, objects = obs[layout.sonar], obs[layout.objects]
    for k, off in enumerate(config.sonar_offsets):
        r = int(sonar[k])
        seen = r < config.no_obstacle
        ax.add_patch(
            Wedge(
                (x, y),
                r if seen else config.range_of_sensor,
                h + off - half,
                h + off + half,
                facecolor="tab:orange" if seen else "none",
                edgecolor="tab:orange",
                alpha=0.35 if seen else 0.25,
                lw=0.6,
            )
        )
    ow = 0.5 * config.object_sensor_width
    for k, off in enumerate(config.object_offsets):
        r = int(objects[k])
        if r < config.no_obstacle:
            ax.add_patch(
                Wedge((x, y), r, h + off - ow, h + off + ow, facecolor="tab:green", alpha=0.3)
            )


#: Where a step label may go around its point (offsets in points), tried in this order.
_LABEL_OFFSETS = tuple(
    (round(r * dx), round(r * dy))
    for r in (4, 9, 15, 22)
    for dx, dy in ((1, 1), (1, -1.6), (-2, 1), (-2, -1.6), (0, 1.6), (0, -2.2), (1.6, 0), (-2.8, 0))
)
#: Steps whose points are this close on the picture (pixels) share one label ("25, 50").
_LABEL_MERGE_PX = 10.0


def _label_steps(ax: Any, fig: Any, steps: Sequence[int], points: np.ndarray) -> list[Any]:
    """Label each step at its point without two labels overlapping (nor the map's frame).

    Steps at nearly the same spot (a robot that stopped) share one label; each label
    takes the first place around its point that overlaps no label placed before.
    """
    renderer = fig.canvas.get_renderer()
    px = ax.transData.transform(points)
    groups: list[tuple[list[int], int]] = []  # steps, index of the point labelled
    for k, t in enumerate(steps):
        for g in groups:
            if np.hypot(*(px[k] - px[g[1]])) < _LABEL_MERGE_PX:
                g[0].append(t)
                break
        else:
            groups.append(([t], k))
    placed: list[Any] = []
    labels = []
    for ts, k in groups:
        text = ", ".join(str(t) for t in ts)
        for dx, dy in _LABEL_OFFSETS:
            label = ax.annotate(
                text, points[k], xytext=(dx, dy), textcoords="offset points", fontsize=7
            )
            box = label.get_window_extent(renderer)
            if not any(box.overlaps(other) for other in placed):
                break
            label.remove()
        else:  # pragma: no cover - 32 places all taken: the last one is used
            label = ax.annotate(
                text, points[k], xytext=(dx, dy), textcoords="offset points", fontsize=7
            )
            box = label.get_window_extent(renderer)
        placed.append(box)
        labels.append(label)
    return labels


def _map_figure(
    results: EpisodeResults, episode: int, config: SimConfig | None, inches: float, dpi: int
) -> tuple[Any, Any, Any, Trajectories, SimConfig]:
    """pyplot, and a new square figure and its axes with the map of ``episode`` drawn;
    the episode's trajectories and the configuration (default: ``SimConfig()``). The
    figure is closed if the map cannot be drawn."""
    cfg = config or SimConfig()
    traj = _traj(results)
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(inches, inches), dpi=dpi)
    try:
        _draw_map(ax, traj.occupancy[episode], cfg)
    except BaseException:
        plt.close(fig)
        raise
    return plt, fig, ax, traj, cfg


def draw_episode(
    results: EpisodeResults,
    *,
    episode: int = 0,
    config: SimConfig | None = None,
    fan_steps: Sequence[int] | None = None,
    title: str | None = None,
    task: str | None = None,
) -> Any:
    """The figure of one recorded episode (see :func:`render_episode`); the caller closes it."""
    plt, fig, ax, traj, cfg = _map_figure(results, episode, config, 6.4, 110)
    try:
        i = episode
        end = int(traj.end_step[i])
        obj = traj.object[i, : end + 2]
        ax.plot(obj[:, 0], obj[:, 1], "-", color="tab:green", lw=1.5, label="object path")
        ax.plot(*obj[0], "o", color="tab:green", ms=6)
        rob = traj.robot[i, : end + 1]
        ax.plot(rob[:, 0], rob[:, 1], "-", color="tab:blue", lw=1.8, label="robot path")
        ax.plot(*rob[0], "s", color="tab:blue", ms=7, label="robot start")
        steps = list(fan_steps) if fan_steps is not None else [*range(0, end, 25), end]
        shown = [t for t in steps if 0 <= t <= end and np.isfinite(rob[t]).all()]
        for t in shown:
            _draw_fan(ax, traj, i, t, cfg)
        code = Failure(int(results.failure[i]))
        if code == Failure.COLLISION and np.isfinite(traj.collision_point[i, 0]):
            ax.plot(*traj.collision_point[i], "rX", ms=12, label="collision")
        elif code == Failure.LOST:
            ax.plot(*rob[end], "mX", ms=12, label="object lost")
            ax.plot(*traj.object[i, end + 1], "mo", ms=7, mfc="none")
        else:
            ax.plot(*rob[end], "b*", ms=11, label="end")
        head = f"{_FAILURE_LABEL[code]} after {int(results.steps_survived[i])} steps, "
        head += f"payoff {float(results.payoff[i]):.3f}"
        if task is not None:
            head = f"task {task}: {head}"
        ax.set_title(title or head, fontsize=10)
        # outside the map, so it hides no part of the episode
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize=7)
        if shown:
            _label_steps(ax, fig, shown, rob[shown])
    except BaseException:
        plt.close(fig)
        raise
    return fig


def render_episode(
    results: EpisodeResults,
    path: str | os.PathLike[str],
    *,
    episode: int = 0,
    config: SimConfig | None = None,
    fan_steps: Sequence[int] | None = None,
    title: str | None = None,
    task: str | None = None,
) -> Path:
    """Draw one recorded episode to a PNG file (written atomically) and return its path.

    Args:
        results: results of ``run_episodes(..., record=True)``.
        path: the PNG file to write.
        episode: which episode of the batch.
        config: the configuration the episodes ran with.
        fan_steps: steps at which to draw the sonar and object-sensor fans, each
            labelled with its number (default: start, every 25 steps, and the last step).
        title: the figure title (default: the task, outcome and payoff).
        task: the task the episode ran (named in the default title).
    """
    plt = _pyplot()
    fig = draw_episode(
        results, episode=episode, config=config, fan_steps=fan_steps, title=title, task=task
    )
    try:
        return _save(fig, Path(path), "png")
    finally:
        plt.close(fig)


def render_gif(
    results: EpisodeResults,
    path: str | os.PathLike[str],
    *,
    episode: int = 0,
    config: SimConfig | None = None,
    fps: int = 10,
) -> Path:
    """Animate one recorded episode to a GIF (needs pillow) and return its path."""
    plt, fig, ax, traj, cfg = _map_figure(results, episode, config, 4.8, 80)
    try:
        i = episode
        end = int(traj.end_step[i])
        from matplotlib.animation import FuncAnimation, PillowWriter

        (rline,) = ax.plot([], [], "-", color="tab:blue", lw=1.5)
        (oline,) = ax.plot([], [], "-", color="tab:green", lw=1.2)
        (rdot,) = ax.plot([], [], "s", color="tab:blue", ms=5)
        (odot,) = ax.plot([], [], "o", color="tab:green", ms=5)

        def frame(t: int) -> list[Any]:
            for p in list(ax.patches):
                p.remove()
            rline.set_data(traj.robot[i, : t + 1, 0], traj.robot[i, : t + 1, 1])
            oline.set_data(traj.object[i, : t + 1, 0], traj.object[i, : t + 1, 1])
            rdot.set_data([traj.robot[i, t, 0]], [traj.robot[i, t, 1]])
            odot.set_data([traj.object[i, t, 0]], [traj.object[i, t, 1]])
            _draw_fan(ax, traj, i, t, cfg)
            ax.set_title(f"step {t}", fontsize=9)
            return [rline, oline, rdot, odot]

        anim = FuncAnimation(fig, frame, frames=range(end + 1), blit=False)
        return _write(Path(path), ".gif", lambda tmp: anim.save(tmp, writer=PillowWriter(fps=fps)))
    finally:
        plt.close(fig)


def _publish(tmp: str, target: Path) -> None:
    """Move the finished temporary file into place with the mode of a new file (0o666 & ~umask).

    ``mkstemp`` makes its file private (0600); a picture is not.
    """
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    os.replace(tmp, target)


def _traj(results: EpisodeResults) -> Trajectories:
    if results.trajectories is None:
        raise ValueError("results carry no trajectories: run with record=True")
    return results.trajectories


def _save(fig: Any, target: Path, fmt: str) -> Path:
    return _write(target, "." + fmt, lambda tmp: fig.savefig(tmp, format=fmt, bbox_inches="tight"))


def _write(target: Path, suffix: str, write: Callable[[str], object]) -> Path:
    """``write`` a temporary file beside ``target``, then move it into place (:func:`_publish`);
    the temporary file is removed if anything fails."""
    fd, tmp = tempfile.mkstemp(suffix=suffix, dir=target.parent or Path("."))
    os.close(fd)
    try:
        write(tmp)
        _publish(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return target
