"""Learning curves of a run: best-so-far and training CR per species and the collaboration.

matplotlib is an optional dependency (the ``plot`` extra); it is imported only when
a picture is drawn, with the non-interactive Agg backend.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rulelang.errors import ZeiglerError

__all__ = ["curve_series", "plot_curves"]


def curve_series(
    lines: Sequence[Mapping[str, Any]],
) -> dict[str, tuple[list[int], list[float], list[float]]]:
    """Per species (in order of first appearance): generations, training CR, best-so-far CR."""
    out: dict[str, tuple[list[int], list[float], list[float]]] = {}
    for line in lines:
        name = str(line.get("species"))
        gens, cr, best = out.setdefault(name, ([], [], []))
        gens.append(int(line["generation"]))
        cr.append(float(line.get("cr", float("nan"))))
        best.append(float(line.get("best_cr", float("nan"))))
    return out


def plot_curves(lines: Sequence[Mapping[str, Any]], path: str | Path, *, title: str = "") -> None:
    """Draw the learning curves of history lines to a PNG at ``path`` (written atomically).

    Raises:
        ZeiglerError: matplotlib is not installed.
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        from matplotlib.figure import Figure
    except ImportError as e:
        raise ZeiglerError(
            "drawing learning curves needs matplotlib: pip install 'zeigler[plot]'"
        ) from e
    fig = Figure(figsize=(8, 4.5), dpi=100)
    ax = fig.add_subplot(1, 1, 1)
    series = curve_series(lines)
    colours = ["tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink"]
    for k, (name, (gens, cr, best)) in enumerate(series.items()):
        colour = "black" if name == "collaboration" else colours[k % len(colours)]
        ax.plot(gens, best, color=colour, linewidth=2, label=f"{name} best-so-far")
        ax.plot(gens, cr, color=colour, linewidth=0.8, alpha=0.45, label=f"{name} CR")
    ax.set_xlabel("generation")
    ax.set_ylabel("CR (mean payoff × 100)")
    ax.set_ylim(0, 100)
    ax.grid(True, alpha=0.3)
    if series:
        ax.legend(loc="lower right", fontsize=8, ncol=2)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    target = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=".curves-", suffix=".png", dir=target.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, format="png", metadata={"Software": None})
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it private; a picture is not
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
