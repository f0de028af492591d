"""A learner's numpy ``Generator`` (PCG64) as checkpoint JSON and back (docs/design.md §8.9).

The 128-bit state and increment are decimal strings, so that the JSON holds no
integer beyond what every reader parses exactly; ``zeigler.runcheck`` checks the
fields before a state is loaded.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["generator_from_json", "generator_to_json"]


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
