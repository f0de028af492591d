"""Where a run's problems come from: fixed ``SeedSequence`` spawn keys under the run's seed
(docs/design.md §6, §7, §8.9).

Species *i* draws under ``(0, i)``, the collaboration under ``(1,)``, the merge problems
of generation *g* under ``(2, g)``. Held-out evaluation (``zeigler run``, ``zeigler
compare``) uses ``(9, …)``, so it never meets a training problem.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "COLLABORATION_KEY",
    "HELD_OUT_KEY",
    "MERGE_KEY",
    "SPECIES_KEY",
    "held_out_seeds",
    "merge_seeds",
]

SPECIES_KEY = 0
COLLABORATION_KEY = 1
MERGE_KEY = 2
#: Spawn key of held-out evaluation problems (never used in training).
HELD_OUT_KEY = 9


def held_out_seeds(seed: int, n: int) -> list[np.random.SeedSequence]:
    """``n`` problem seeds disjoint from every training seed of a run seeded with any value."""
    return np.random.SeedSequence(seed, spawn_key=(HELD_OUT_KEY,)).spawn(n)


def merge_seeds(seed: int, generation: int, n: int) -> list[np.random.SeedSequence]:
    """The ``n`` merge problems of ``generation`` (the representatives run on them after it)."""
    return np.random.SeedSequence(seed, spawn_key=(MERGE_KEY, generation)).spawn(n)
