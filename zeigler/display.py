"""Progress of a running evolution: a rich live table, plain lines, or nothing.

The display is drawn by the main process only. :func:`make_display` picks the
form: ``--quiet`` → :class:`QuietDisplay`; a terminal → :class:`LiveDisplay`;
anything else (a pipe, a log file) → :class:`PlainDisplay`, one line every few
generations without escape codes.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import IO, Any, Protocol

from zeigler.coevolve import CoevolutionReport
from zeigler.species import COLLABORATION

__all__ = ["Display", "LiveDisplay", "PlainDisplay", "QuietDisplay", "Row", "make_display", "rows"]

#: One row of the progress table: name, mode, CR, best-so-far, master size, space size, weeded.
Row = tuple[str, str, float, float, int, int, int]


def rows(report: CoevolutionReport) -> list[Row]:
    """The table rows of one generation: each species, then the collaboration."""
    out: list[Row] = []
    items: list[tuple[str, Any]] = list(report.species)
    if report.collaboration is not None:
        items.append((COLLABORATION, report.collaboration))
    for name, r in items:
        out.append(
            (
                name,
                str(r.mode),
                float(r.cr),
                float(r.best_cr),
                int(r.master_size),
                int(r.space_size),
                int(r.weeded),
            )
        )
    return out


def _clock(seconds: float) -> str:
    s = round(max(seconds, 0.0))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


class Display(Protocol):
    """What the evolve loop talks to."""

    def start(self, done: int, total: int) -> None:
        """The run starts at generation ``done`` of ``total``."""

    def update(self, report: CoevolutionReport) -> None:
        """A generation finished."""

    def message(self, text: str) -> None:
        """A one-off note (e.g. "stopping after this generation")."""

    def stop(self) -> None:
        """The run ended (normally or not)."""


class _Timing:
    def __init__(self) -> None:
        self.t0 = time.monotonic()
        self.first = 0
        self.total = 0
        self.done = 0

    def start(self, done: int, total: int) -> None:
        self.t0, self.first, self.total, self.done = time.monotonic(), done, total, done

    def elapsed(self) -> float:
        return time.monotonic() - self.t0

    def remaining(self) -> float | None:
        ran = self.done - self.first
        if ran <= 0:
            return None
        return self.elapsed() / ran * max(self.total - self.done, 0)

    def status(self) -> str:
        rem = self.remaining()
        return f"elapsed {_clock(self.elapsed())}, remaining " + (
            "?" if rem is None else _clock(rem)
        )


class QuietDisplay:
    """No progress output at all."""

    def start(self, done: int, total: int) -> None:
        pass

    def update(self, report: CoevolutionReport) -> None:
        pass

    def message(self, text: str) -> None:
        pass

    def stop(self) -> None:
        pass


class PlainDisplay:
    """One plain line every ``every`` generations (and on the last one)."""

    def __init__(self, stream: IO[str], every: int = 5) -> None:
        self.stream = stream
        self.every = max(1, every)
        self.timing = _Timing()

    def start(self, done: int, total: int) -> None:
        self.timing.start(done, total)
        self.stream.write(f"generation {done}/{total}: starting\n")
        self.stream.flush()

    def update(self, report: CoevolutionReport) -> None:
        self.timing.done = report.generation
        g = report.generation
        if g % self.every and g != self.timing.total:
            return
        parts = [
            f"{name} best {best:.1f} cr {cr:.1f} ({mode[:3]}, master {master})"
            for name, mode, cr, best, master, _space, _weeded in rows(report)
        ]
        self.stream.write(
            f"generation {g}/{self.timing.total}: "
            + "; ".join(parts)
            + f"; {self.timing.status()}\n"
        )
        self.stream.flush()

    def message(self, text: str) -> None:
        self.stream.write(text + "\n")
        self.stream.flush()

    def stop(self) -> None:
        pass


class LiveDisplay:
    """A rich live table redrawn after every generation (terminal output)."""

    def __init__(self, stream: IO[str] | None = None) -> None:
        from rich.console import Console
        from rich.live import Live

        self.console = Console(file=stream or sys.stdout)
        self.timing = _Timing()
        self.last: list[Row] = []
        self.generation = 0
        self.note = ""
        self.live = Live(
            console=self.console,
            auto_refresh=True,
            refresh_per_second=2,
            get_renderable=self._render,
        )

    def _render(self) -> Any:
        from rich.table import Table

        title = f"zeigler evolve — generation {self.generation}/{self.timing.total}"
        table = Table(
            title=title, caption=self.timing.status() + (f"  {self.note}" if self.note else "")
        )
        for col in ("species", "mode", "CR", "best-so-far", "master", "space", "weeded"):
            table.add_column(col, justify="left" if col in ("species", "mode") else "right")
        for name, mode, cr, best, master, space, weeded in self.last:
            style = "bold" if name == COLLABORATION else None
            table.add_row(
                name,
                mode,
                f"{cr:.1f}",
                f"{best:.1f}",
                str(master),
                str(space),
                str(weeded),
                style=style,
            )
        return table

    def start(self, done: int, total: int) -> None:
        self.timing.start(done, total)
        self.generation = done
        self.live.start()

    def update(self, report: CoevolutionReport) -> None:
        self.generation = self.timing.done = report.generation
        # Keep each instance's latest row (the collaboration reports one step later).
        fresh = {r[0]: r for r in rows(report)}
        merged = [fresh.pop(r[0], r) for r in self.last]
        self.last = merged + list(fresh.values())
        self.last.sort(key=lambda r: r[0] == COLLABORATION)
        self.live.refresh()

    def message(self, text: str) -> None:
        self.note = text
        self.live.refresh()

    def stop(self) -> None:
        self.live.stop()


def make_display(*, quiet: bool, stream: IO[str] | None = None, every: int = 5) -> Display:
    """The display for this output: quiet, live (a terminal) or plain lines."""
    out = stream or sys.stdout
    if quiet:
        return QuietDisplay()
    if _is_terminal(out):
        return LiveDisplay(out)
    return PlainDisplay(out, every)


def _is_terminal(stream: IO[str]) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def summary_lines(names: Sequence[str], best: Sequence[float]) -> list[str]:
    """Final one-line-per-species summary (used by quiet and plain runs)."""
    return [f"{n}: best-so-far CR {b:.1f}" for n, b in zip(names, best, strict=True)]
