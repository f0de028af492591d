"""Helpers shared by the subcommands: argument types (argparse turns their errors into exit 2
with usage) and the rich console they print tables on."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from rulelang.errors import ZeiglerError, clip
from zeigler.species import SPECIES_TASKS

if TYPE_CHECKING:
    from rich.console import Console

__all__ = [
    "PIPE_WIDTH",
    "add_held_out_arguments",
    "non_negative",
    "output_console",
    "positive",
    "task_of",
    "whole_number",
]

#: Columns of a table written to a pipe or a file: wide lines, no wrapping or cut columns.
PIPE_WIDTH = 200


def output_console() -> Console:
    """A rich console on stdout: a terminal's own width, else ``PIPE_WIDTH`` columns."""
    from rich.console import Console

    return Console(file=sys.stdout, width=None if sys.stdout.isatty() else PIPE_WIDTH)


def whole_number(minimum: int, maximum: int | None = None) -> Callable[[str], int]:
    """An argparse type: a whole number in ``minimum..maximum`` (no upper end when None)."""

    def parse(text: str) -> int:
        if len(text) > 40:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {clip(text)!r}")
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected a whole number, got {clip(text)!r}"
            ) from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected a number >= {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(f"expected a number <= {maximum}, got {value}")
        return value

    parse.__name__ = f"whole number >= {minimum}"
    return parse


positive = whole_number(1)
non_negative = whole_number(0)


def add_held_out_arguments(
    parser: argparse.ArgumentParser, *, task_help: str, default_maps: int, default_seed: int
) -> None:
    """``--task``, ``--maps`` and ``--seed``: which held-out maps a command runs on."""
    parser.add_argument("--task", choices=list(SPECIES_TASKS), help=task_help)
    parser.add_argument(
        "--maps",
        type=positive,
        default=default_maps,
        help=f"held-out maps (default {default_maps})",
    )
    parser.add_argument(
        "--seed", type=non_negative, default=default_seed, help="seed of the held-out maps"
    )


def task_of(task: str | None, sides: list[list[tuple[str, Any]]], verb: str) -> str:
    """The task a command runs on: ``--task``; else ``combined`` for several files on a
    side; else the task the first file's header names."""
    if task is not None:
        return task
    for files in sides:
        if len(files) > 1:
            return "combined"
        if files and files[0][1].header.task in SPECIES_TASKS:
            return str(files[0][1].header.task)
    raise ZeiglerError(f"say which task to {verb} with --task " + "|".join(SPECIES_TASKS))
