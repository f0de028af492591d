"""A learner's randomness as checkpoint JSON and back (docs/design.md §8.9): its numpy
``Generator`` (PCG64) and the run's ``SeedSequence`` key every problem seed derives from.

The 128-bit state and increment, and the entropy, are decimal strings, so that the JSON
holds no integer beyond what every reader parses exactly; ``zeigler.runcheck`` checks the
fields before a state is loaded.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["SeedKey", "generator_from_json", "generator_to_json"]


@dataclass(frozen=True, slots=True)
class SeedKey:
    """A learner's place in the run's ``SeedSequence``: its entropy and spawn key.
    Every seed it draws is a child of it (:meth:`derive`), so its problems depend on
    the run's seed and its own place alone, never on the order of the learners."""

    entropy: int
    spawn_key: tuple[int, ...]

    @classmethod
    def of(cls, seq: np.random.SeedSequence) -> SeedKey:
        return cls(int(seq.entropy), tuple(int(k) for k in seq.spawn_key))  # type: ignore[arg-type]

    def derive(self, *key: int) -> np.random.SeedSequence:
        """The seed sequence at ``key`` below this one."""
        return np.random.SeedSequence(self.entropy, spawn_key=(*self.spawn_key, *key))

    def to_json(self) -> dict[str, Any]:
        return {"entropy": str(self.entropy), "spawn_key": list(self.spawn_key)}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> SeedKey:
        return cls(int(d["entropy"]), tuple(int(k) for k in d["spawn_key"]))


def generator_to_json(rng: np.random.Generator) -> dict[str, Any]:
    """The generator's bit-generator state as JSON-able data."""
    st = rng.bit_generator.state
    return {
        "bit_generator": st["bit_generator"],
        "state": str(st["state"]["state"]),
        "inc": str(st["state"]["inc"]),
        "has_uint32": int(st["has_uint32"]),
        "uinteger": int(st["uinteger"]),
    }


def generator_from_json(r: dict[str, Any]) -> np.random.Generator:
    """The generator :func:`generator_to_json` saved, continuing its stream exactly."""
    bg = np.random.PCG64()
    bg.state = {
        "bit_generator": r["bit_generator"],
        "state": {"state": int(r["state"]), "inc": int(r["inc"])},
        "has_uint32": int(r["has_uint32"]),
        "uinteger": int(r["uinteger"]),
    }
    return np.random.Generator(bg)
