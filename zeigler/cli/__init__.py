"""The ``zeigler`` command line: parses arguments, calls the library, maps errors to exit codes.

A thin layer: every subcommand lives in a module of this package.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import Any

from robotsim.config import SimConfigError
from robotsim.render import RenderError
from rulelang.errors import InternalError, ZeiglerError

__all__ = ["main"]

#: subcommand -> module exposing ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``.
COMMANDS = {
    "check": "zeigler.cli.check",
    "fmt": "zeigler.cli.fmt",
    "convert": "zeigler.cli.convert",
    "explain": "zeigler.cli.explain",
    "evolve": "zeigler.cli.evolve",
    "run": "zeigler.cli.run",
    "compare": "zeigler.cli.compare",
    "show": "zeigler.cli.show",
}


class _Parser(argparse.ArgumentParser):
    """argparse that exits 2 with a one-line hint (its default), never a traceback.

    Options must be spelt out: no abbreviations (``--generation`` is not ``--generations``),
    so a later option cannot change what an existing command line means.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs["allow_abbrev"] = False
        super().__init__(*args, **kwargs)


def version() -> str:
    """The installed distribution's version (pyproject.toml), or why there is none."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return dist_version("zeigler")
    except PackageNotFoundError:
        return "unknown (not installed: run from a source tree)"


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="zeigler", description="Evolvable rule systems: check, run and evolve rule files."
    )
    parser.add_argument("--version", action="version", version=f"zeigler {version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name, modname in COMMANDS.items():
        mod = importlib.import_module(modname)
        # argparse %-formats a command's help (the list in `zeigler --help`), but not
        # its description (the head of `zeigler COMMAND --help`)
        p = sub.add_parser(name, help=mod.HELP.replace("%", "%%"), description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``zeigler`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._run(args))
    except ZeiglerError as e:
        print(e.format(), file=sys.stderr)
        return e.exit_code
    except InternalError as e:  # the toolkit is broken, not the user's input
        print(
            f"zeigler {args.command}: internal error: {e}\n"
            "  this is a fault of the installed zeigler, not of your files",
            file=sys.stderr,
        )
        return e.exit_code
    except (SimConfigError, RenderError) as e:  # robotsim knows nothing of ZeiglerError
        print(f"zeigler {args.command}: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
