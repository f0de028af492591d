"""`zeigler explain` (placeholder until its issue lands)."""

from __future__ import annotations

import argparse

from rulelang.errors import ZeiglerError

HELP = "explain (not yet available)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("args", nargs="*")


def run(args: argparse.Namespace) -> int:
    raise ZeiglerError("zeigler explain is not available yet")
