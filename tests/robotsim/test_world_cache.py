"""The world cache: cached worlds are the drawn ones bit for bit, also when threads
share a cache that is too small to hold them all (entries leave while others look)."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

from robotsim.config import SimConfig
from robotsim.world import WorldCache, worlds_for


def test_threads_sharing_a_small_cache_get_the_drawn_worlds() -> None:
    cfg = SimConfig()
    seeds = np.random.SeedSequence(11).spawn(24)
    alone = worlds_for(seeds, cfg, WorldCache(0))
    cache = WorldCache(8)
    jobs = [seeds[k : k + 12] for k in range(0, 13, 3)] * 4  # overlapping, repeated

    with ThreadPoolExecutor(4) as pool:
        got = list(pool.map(lambda part: worlds_for(part, cfg, cache), jobs))
    for part, w in zip(jobs, got, strict=True):
        lo = seeds.index(part[0])
        assert np.array_equal(w.occupancy, alone.occupancy[lo : lo + len(part)])
        assert np.array_equal(w.object_path, alone.object_path[lo : lo + len(part)])
        assert np.array_equal(w.streams, alone.streams[lo : lo + len(part)])
    assert len(cache) <= 8
    assert cache.hits + cache.misses == sum(len(p) for p in jobs)
