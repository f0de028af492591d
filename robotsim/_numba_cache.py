"""numba's on-disk cache kept in step with the files its kernels depend on.

numba keys a module's cached functions by that module's own file stamp alone: not by
the files of the kernels they inline, nor by the classes of the named tuples they take
(``robotsim.observation.Columns`` …, whose field order the machine code bakes in).
:func:`drop_stale` removes a module's cache entries when one of those files changed
since they were written, so its kernels are compiled from the current code.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path

__all__ = ["drop_stale"]


def drop_stale(module_file: str, deps: Sequence[str]) -> None:
    """Remove ``module_file``'s numba cache (``__pycache__/<stem>.*.nbi``, ``.nbc``) unless
    the digest of the files ``deps`` is the one kept beside it (``<stem>.deps``); then
    keep the current digest there."""
    here = Path(module_file)
    digest = hashlib.sha256()
    for dep in deps:
        digest.update(Path(dep).read_bytes())
    cache = here.parent / "__pycache__"
    mark = cache / f"{here.stem}.deps"
    try:
        if mark.read_text() == digest.hexdigest():
            return
    except OSError:
        pass
    try:
        for f in cache.glob(f"{here.stem}.*.nb[ic]"):
            f.unlink(missing_ok=True)
        cache.mkdir(exist_ok=True)
        mark.write_text(digest.hexdigest())
    except OSError:  # a read-only install: numba keeps its cache elsewhere, if at all
        pass
