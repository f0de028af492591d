"""One random stream per episode for the controller: no result depends on the batch (design.md §4).

An episode's world, start, object path and sensor noise come from children 0-3 of
its seed (:mod:`robotsim.world`); the controller's stream is child 4. A controller
that draws episode ``i``'s numbers from ``streams[i]`` gives every episode the same
result whether it runs alone, in a batch of 10 or of 1000, or on another worker.
Generators are made on first use: most controllers never draw.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["CONTROL_CHILD", "STATE_WORDS", "EpisodeStreams", "pack_state", "unpack_state"]

#: spawn-key index of the controller's stream among an episode seed's children
CONTROL_CHILD = 4

#: uint64 words of a PCG64 stream's state: the 128-bit state (hi, lo) and increment (hi,
#: lo), and the buffered 32-bit half (``has_uint32``, ``uinteger``)
STATE_WORDS = 6

_M64 = (1 << 64) - 1


class EpisodeStreams:
    """Lazily made per-episode generators; ``streams[i]`` is episode ``i``'s stream.

    Build with :meth:`from_seeds` (the simulator's episodes) or :meth:`of` (given
    generators, e.g. one for a single episode).
    """

    __slots__ = ("_gens", "_parents", "_seqs")

    def __init__(
        self,
        seqs: Sequence[np.random.SeedSequence | None],
        gens: Sequence[np.random.Generator | None] | None = None,
    ) -> None:
        self._parents = False  # _seqs hold the episode seeds, not yet their control child
        self._seqs = list(seqs)
        self._gens: list[np.random.Generator | None] = (
            [None] * len(self._seqs) if gens is None else list(gens)
        )
        if len(self._gens) != len(self._seqs):
            raise ValueError("seqs and gens differ in length")

    @classmethod
    def from_seeds(cls, seeds: Sequence[int | np.random.SeedSequence]) -> EpisodeStreams:
        """Child :data:`CONTROL_CHILD` of each episode seed (ints become ``SeedSequence(int)``);
        the child is derived when the episode first draws."""
        from robotsim.world import seed_sequences

        out = cls([])
        out._seqs = list(seed_sequences(seeds))
        out._gens = [None] * len(out._seqs)
        out._parents = True
        return out

    @classmethod
    def of(cls, generators: Sequence[np.random.Generator]) -> EpisodeStreams:
        """Streams that are the given generators (episode ``i`` draws from ``generators[i]``)."""
        return cls([None] * len(generators), list(generators))

    def __len__(self) -> int:
        return len(self._seqs)

    def __getitem__(self, i: int) -> np.random.Generator:
        g = self._gens[i]
        if g is None:
            seq = self._seqs[i]
            assert seq is not None
            if self._parents:
                seq = control_seed(seq)
            g = self._gens[i] = np.random.default_rng(seq)
        return g

    def slice(self, lo: int, hi: int) -> EpisodeStreams:
        """Episodes ``lo .. hi-1`` as their own streams (generators made so far are shared)."""
        out = EpisodeStreams(self._seqs[lo:hi], self._gens[lo:hi])
        out._parents = self._parents
        return out


def control_seed(ss: np.random.SeedSequence) -> np.random.SeedSequence:
    """The controller's child of an episode seed, without mutating it (unlike ``spawn``)."""
    return np.random.SeedSequence(
        ss.entropy, spawn_key=(*ss.spawn_key, CONTROL_CHILD), pool_size=ss.pool_size
    )


def pack_state(bit_generator: np.random.BitGenerator) -> np.ndarray:
    """A PCG64's state as :data:`STATE_WORDS` uint64 words (what ``robotsim._pcg`` steps)."""
    s = bit_generator.state
    if s.get("bit_generator") != "PCG64":
        raise TypeError(f"a PCG64 state is needed, not {s.get('bit_generator')!r}")
    st, inc = int(s["state"]["state"]), int(s["state"]["inc"])
    return np.array(
        (st >> 64, st & _M64, inc >> 64, inc & _M64, int(s["has_uint32"]), int(s["uinteger"])),
        dtype=np.uint64,
    )


def unpack_state(words: np.ndarray) -> dict[str, object]:
    """The ``PCG64.state`` dict of :data:`STATE_WORDS` words (the inverse of :func:`pack_state`)."""
    w = [int(v) for v in words]
    return {
        "bit_generator": "PCG64",
        "state": {"state": (w[0] << 64) | w[1], "inc": (w[2] << 64) | w[3]},
        "has_uint32": w[4],
        "uinteger": w[5],
    }
