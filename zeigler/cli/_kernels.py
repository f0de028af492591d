"""The compiled kernels, loaded before a command's work: one line says when numba compiles.

With numba installed, the simulator's and the matcher's inner loops are compiled
the first time they run (a few seconds) and cached on disk after (README,
``robotsim._jit``). :func:`prepare_kernels` runs them once on a tiny episode
(``zeigler._preload``) before ``evolve`` or ``run`` starts its display, and
:func:`compile_notice` prints :data:`NOTICE` if numba compiles anything meanwhile
(its ``numba:compile`` event fires only for a kernel not in its cache), so a
first run does not sit silent.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import IO, Any

__all__ = ["NOTICE", "compile_notice", "prepare_kernels"]

NOTICE = "compiling the simulator's kernels (once; numba caches them for later runs)…"


def _jit_wanted() -> bool:
    """numba is installed and not switched off for both packages (README)."""
    off = os.environ.get("ROBOTSIM_JIT") == "0" and os.environ.get("RULELANG_JIT") == "0"
    return not off and importlib.util.find_spec("numba") is not None


@contextmanager
def compile_notice(stream: IO[str] | None = None) -> Iterator[None]:
    """Within the block, the first compilation by numba prints :data:`NOTICE` to ``stream``
    (stderr by default); nothing when numba compiles nothing, or is not installed."""
    if importlib.util.find_spec("numba") is None:
        yield
        return
    from numba.core import event

    out = stream if stream is not None else sys.stderr

    class Notice(event.Listener):
        said = False

        def on_start(self, ev: Any) -> None:
            if not self.said:
                self.said = True
                print(NOTICE, file=out, flush=True)

        def on_end(self, ev: Any) -> None:
            pass

    with event.install_listener("numba:compile", Notice()):
        yield


def prepare_kernels() -> None:
    """Load (the first time: compile, saying so) every kernel an evaluation uses."""
    if not _jit_wanted():
        return
    with compile_notice():
        importlib.import_module("zeigler._preload")  # its import runs the warm-up, once
