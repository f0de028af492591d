"""Helpers shared by the subcommands: argument types (argparse turns their errors into exit 2
with usage) and the rich console they print tables on."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rich.console import Console

__all__ = ["PIPE_WIDTH", "non_negative", "output_console", "positive"]

#: Columns of a table written to a pipe or a file: wide lines, no wrapping or cut columns.
PIPE_WIDTH = 200


def output_console() -> Console:
    """A rich console on stdout: a terminal's own width, else ``PIPE_WIDTH`` columns."""
    from rich.console import Console

    return Console(file=sys.stdout, width=None if sys.stdout.isatty() else PIPE_WIDTH)


def _whole_number_at_least(minimum: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected a number >= {minimum}, got {value}")
        return value

    parse.__name__ = f"whole number >= {minimum}"
    return parse


positive = _whole_number_at_least(1)
non_negative = _whole_number_at_least(0)
