"""Calibration tables: baseline success over densities and object settings (design.md D3, D9, D11).

Run ``python -m robotsim.calibrate --episodes 1000 --out docs/calibration.md``; if the file
has the BEGIN/END markers only the text between them is replaced. Seeds are held out
from the tests' and benchmarks' ranges (they start at 1,000,000).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from robotsim.batch import run_episodes
from robotsim.config import SimConfig
from robotsim.controllers import (
    BatchController,
    CircleController,
    RandomController,
    ReactiveController,
    StopController,
)
from robotsim.tasks import TASKS

__all__ = ["CONTROLLERS", "Cell", "calibration_table", "main", "to_markdown"]

TASK_NAMES = tuple(TASKS)

#: The baselines of the table, by name.
CONTROLLERS: dict[str, Callable[[SimConfig], BatchController]] = {
    "reactive": ReactiveController,
    "random": RandomController,
    "stop": StopController,
    "circle": CircleController,
}

SEED_BASE = 1_000_000

#: ``--out`` replaces only the text between these markers when the file has them.
BEGIN = "<!-- calibration tables: begin -->"
END = "<!-- calibration tables: end -->"


@dataclass(frozen=True, slots=True)
class Cell:
    """Success rate and mean payoff of one controller on one task in one world."""

    setting: str
    controller: str
    task: str
    success: float
    payoff: float
    episodes: int


def _run(setting: str, name: str, task: str, cfg: SimConfig, episodes: int) -> Cell:
    seeds = range(SEED_BASE, SEED_BASE + episodes)
    res = run_episodes(task, CONTROLLERS[name](cfg), seeds, cfg)
    return Cell(setting, name, task, res.success_rate, float(res.payoff.mean()), episodes)


def calibration_table(
    densities: Sequence[float], episodes: int, base: SimConfig | None = None
) -> list[Cell]:
    """Every controller × task at every obstacle density."""
    cfg0 = base or SimConfig()
    return [
        _run(f"{d:.2f}", name, task, dataclasses.replace(cfg0, obstacle_density=d), episodes)
        for d in densities
        for name in CONTROLLERS
        for task in TASK_NAMES
    ]


def object_table(episodes: int, base: SimConfig | None = None) -> list[Cell]:
    """design.md D11: the reactive tracker under other object-sensor widths and object motions."""
    cfg0 = base or SimConfig()
    variants = {
        "default": {},
        "sensor width 10": {"object_sensor_width": 10.0},
        "sensor width 20": {"object_sensor_width": 20.0},
        "object speed 10": {"object_speed": 10.0},
        "object max turn 15": {"object_max_turn": 15.0},
    }
    return [
        _run(label, "reactive", task, dataclasses.replace(cfg0, **changes), episodes)  # type: ignore[arg-type]
        for label, changes in variants.items()
        for task in ("track", "combined")
    ]


def to_markdown(cells: Sequence[Cell], first: str) -> str:
    """One row per (setting, controller), one column per task: ``success% (mean payoff)``."""
    rows: dict[tuple[str, str], dict[str, Cell]] = {}
    for c in cells:
        rows.setdefault((c.setting, c.controller), {})[c.task] = c
    tasks = [t for t in TASK_NAMES if any(t in r for r in rows.values())]
    lines = [
        f"| {first} | controller | " + " | ".join(tasks) + " |",
        "|---|---|" + "---|" * len(tasks),
    ]
    for (setting, ctrl), by_task in rows.items():
        vals = [
            f"{100 * by_task[t].success:.1f}% ({by_task[t].payoff:.3f})" if t in by_task else ""
            for t in tasks
        ]
        lines.append(f"| {setting} | {ctrl} | " + " | ".join(vals) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Print (or write) the calibration tables as Markdown."""
    p = argparse.ArgumentParser(
        description="Calibration tables for robotsim (design.md D3, D9, D11)."
    )
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument(
        "--densities", type=float, nargs="+", default=[0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3]
    )
    p.add_argument("--out", type=Path, help="write the Markdown here (atomically)")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    dens = calibration_table(args.densities, args.episodes)
    obj = object_table(args.episodes)
    took = time.perf_counter() - t0
    cfg = SimConfig()
    ok = [
        c.setting
        for c in dens
        if c.controller == "reactive"
        and c.task == "combined"
        and 0.5 <= c.success <= 0.8
        and any(
            a.setting == c.setting
            and a.controller == "reactive"
            and a.task == "avoid"
            and a.success >= 0.95
            for a in dens
        )
    ]
    text = "\n".join(
        [
            "## Success over obstacle density",
            "",
            f"{args.episodes} episodes per cell,"
            f" seeds {SEED_BASE}..{SEED_BASE + args.episodes - 1};"
            " each cell is `success rate (mean payoff)`; every other parameter at its default.",
            "",
            to_markdown(dens, "density"),
            "",
            "Densities where the reactive controller is within design.md D3's band on `combined`"
            f" (50–80%) and >= 95% on `avoid`: {', '.join(ok) or 'none'}."
            f" Default density: {cfg.obstacle_density:.2f}.",
            "",
            "## Object sensors and object motion (docs/design.md D11), reactive controller,"
            f" density {cfg.obstacle_density:.2f}",
            "",
            to_markdown(obj, "variant"),
            "",
            f"({took:.0f} s on this machine.)",
            "",
        ]
    )
    if args.out is None:
        sys.stdout.write(text)
        return 0
    if args.out.exists():
        # Keep the page's prose: replace only the section between the markers.
        old = args.out.read_text(encoding="utf-8")
        if BEGIN in old and END in old:
            text = old[: old.index(BEGIN) + len(BEGIN)] + "\n" + text + old[old.index(END) :]
    fd, tmp = tempfile.mkstemp(dir=args.out.parent, suffix=".md")
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(tmp, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
