"""Argument types shared by the subcommands: argparse turns their errors into exit 2 with usage."""

from __future__ import annotations

import argparse
from collections.abc import Callable

__all__ = ["non_negative", "positive"]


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
