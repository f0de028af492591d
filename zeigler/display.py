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
from dataclasses import dataclass
from typing import IO, Any, Protocol

from zeigler.coevolve.reports import CoevolutionReport
from zeigler.report import GenerationReport
from zeigler.species import COLLABORATION

__all__ = ["Display", "LiveDisplay", "PlainDisplay", "QuietDisplay", "Row", "make_display", "rows"]


@dataclass(frozen=True, slots=True)
class Row:
    """One instance's line of the progress table, from its latest generation.

    Attributes:
        name: species name (or ``collaboration``).
        generation: the instance's own generation (the collaboration's is one behind).
        mode: ``race`` (racing learner) or ``best``/``experimental`` (the thesis loop).
        best: best-so-far CR (racing: on its confirmation pool; thesis: re-tested).
        solved: share of problems the best-so-far set solves (confirmation pool), or
            of the generation's training problems (thesis), None if not known.
        rules: rules in the best-so-far set (thesis: in the problem space).
        change: what the generation changed (racing: the accepted edit).
        steps: robot-steps of that generation.
    """

    name: str
    generation: int
    mode: str
    best: float
    solved: float | None
    rules: int
    change: str
    steps: int


def _change(r: GenerationReport) -> str:
    race = r.race
    if race is not None:
        if r.accepted:
            return f"{race.get('edit', '')} ({race.get('operator', '')}, z {race.get('z', 0):.1f})"
        z = race.get("best_z")
        return "no gain" + ("" if z is None else f" (best z {z:.1f})")
    return "new best-so-far" if r.accepted else f"{r.new_rules} new rules, {r.weeded} weeded"


def rows(report: CoevolutionReport) -> list[Row]:
    """The table rows of one step: each species, then the collaboration."""
    items: list[tuple[str, GenerationReport]] = list(report.species)
    if report.collaboration is not None:
        items.append((COLLABORATION, report.collaboration))
    return [
        Row(
            name,
            int(r.generation),
            str(r.mode),
            float(r.best_cr),
            r.success,
            int(r.space_size),
            _change(r),
            int(r.steps),
        )
        for name, r in items
    ]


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
        self.steps = 0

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
        steps = f"{self.steps / 1e6:.1f}M robot-steps, " if self.steps else ""
        return f"{steps}elapsed {_clock(self.elapsed())}, remaining " + (
            "?" if rem is None else _clock(rem)
        )


def _solved(x: float | None) -> str:
    return "" if x is None else f", solved {100 * x:.0f}%"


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
        self._last: dict[str, Row] = {}

    def start(self, done: int, total: int) -> None:
        self.timing.start(done, total)
        self.stream.write(f"generation {done}/{total}: starting\n")
        self.stream.flush()

    def update(self, report: CoevolutionReport) -> None:
        new = rows(report)
        self.timing.steps += sum(r.steps for r in new)
        self._last.update({r.name: r for r in new})
        closing = not report.species  # the collaboration's last generation, after the run's
        if not closing:
            self.timing.done = report.generation
        g = self.timing.done
        if g == self.timing.total:
            # with a collaboration, its closing generation comes last: print the end once
            pending = report.collaboration is not None or report.merge is not None
            if pending and not closing:
                return
        elif closing or g % self.every:
            return
        parts = []
        for r in sorted(self._last.values(), key=lambda r: r.name == COLLABORATION):
            at = "" if r.generation == g else f" (generation {r.generation})"
            parts.append(f"{r.name}{at} best {r.best:.1f}{_solved(r.solved)}, {r.rules} rules")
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
        left = ("species", "mode", "last change")
        cols = ("species", "gen", "mode", "best-so-far CR", "solved", "rules", "last change")
        for col in cols:
            table.add_column(col, justify="left" if col in left else "right")
        for r in self.last:
            style = "bold" if r.name == COLLABORATION else None
            table.add_row(
                r.name,
                str(r.generation),
                r.mode,
                f"{r.best:.1f}",
                "" if r.solved is None else f"{100 * r.solved:.0f}%",
                str(r.rules),
                r.change,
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
        new = rows(report)
        self.timing.steps += sum(r.steps for r in new)
        fresh = {r.name: r for r in new}
        merged = [fresh.pop(r.name, r) for r in self.last]
        self.last = merged + list(fresh.values())
        self.last.sort(key=lambda r: r.name == COLLABORATION)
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
