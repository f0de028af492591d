"""numpy's PCG64 streams in numba (robotsim._pcg), the worlds without noise arrays
(robotsim.world.worlds_for) and the object view with libm's arctan2
(robotsim._jit.object_which_sure): every number as numpy's, bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from robotsim import _jit
from robotsim.config import SimConfig
from robotsim.streams import EpisodeStreams, pack_state, unpack_state
from robotsim.world import (
    CONTROL,
    NOISE_NORMALS,
    NOISE_UNIFORMS,
    WorldCache,
    scenarios_for,
    worlds_for,
)

pytestmark = pytest.mark.skipif(not _jit.AVAILABLE, reason="numba is not installed")

_DEG = math.pi / 180.0


def _draws(state: np.ndarray, kinds: np.ndarray, ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The kernels' draws (0: integers(n), 1: random(), 2: standard_normal()) and the
    stream's state after them."""
    from robotsim import _pcg

    st = state[None, :].copy()
    out = np.empty(kinds.size)
    _pcg._draw_all(st, ns, kinds, out)
    return out, st[0]


@pytest.mark.parametrize("seed", [0, 1, 12345, 2**40 + 7])
def test_mixed_draws_equal_numpy(seed: int) -> None:
    """Integers of many ranges (the buffered 32-bit halves shared with other draws),
    doubles and normals in a random interleaving, and the state after them."""
    mix = np.random.default_rng(seed)
    m = 30_000
    ns = mix.choice(np.array([1, 2, 3, 5, 9, 23, 101, 65_537, 2**31 + 11, 2**32 - 1]), size=m)
    kinds = mix.choice(np.array([0, 0, 1, 2]), size=m)
    bg = np.random.PCG64(seed)
    gen = np.random.Generator(bg)
    got, st = _draws(pack_state(bg), kinds, ns.astype(np.int64))
    want = []
    for n, k in zip(ns.tolist(), kinds.tolist(), strict=True):
        v = gen.integers(n) if k == 0 else gen.random() if k == 1 else gen.standard_normal()
        want.append(float(v))
    assert got.tobytes() == np.array(want).tobytes()
    assert st.tobytes() == pack_state(bg).tobytes()


def test_normals_equal_numpy_tails_included() -> None:
    bg = np.random.PCG64(7)
    want = np.random.Generator(bg).standard_normal(400_000)
    got, _ = _draws(
        pack_state(np.random.PCG64(7)), np.full(want.size, 2), np.zeros(want.size, np.int64)
    )
    assert got.tobytes() == want.tobytes()
    assert (np.abs(want) > 3.6541528853610088).sum() > 10  # the ziggurat's tail was drawn


def test_state_words_round_trip() -> None:
    bg = np.random.PCG64(3)
    np.random.Generator(bg).integers(5)  # a buffered half pending
    words = pack_state(bg)
    assert int(words[4]) == 1
    other = np.random.PCG64()
    other.state = unpack_state(words)
    assert other.state == bg.state
    with pytest.raises(TypeError, match="PCG64"):
        pack_state(np.random.MT19937(1))


def test_the_process_check_holds_here() -> None:
    from robotsim import _pcg

    assert _pcg.matches_numpy()


@pytest.mark.parametrize("noiseless", [False, True])
def test_worlds_are_the_scenarios_without_noise_arrays(noiseless: bool) -> None:
    """The maps, starts and paths of scenarios_for, and streams from which the noise
    arrays and the controller's stream come out again; cached or not."""
    from robotsim import _pcg

    cfg = SimConfig().noiseless() if noiseless else SimConfig()
    seeds: list[np.random.SeedSequence | int] = [*np.random.SeedSequence(99).spawn(6), 5, 5]
    for cache in (WorldCache(0), WorldCache(100), None):
        sc = scenarios_for(seeds, cfg, cache)
        w = worlds_for(seeds, cfg, cache)
        for name in ("occupancy", "robot_start", "robot_heading", "object_path"):
            assert np.array_equal(getattr(sc, name), getattr(w, name)), name
        n_n, n_u = sc.normals.shape[2], sc.uniforms.shape[2]
        t1 = cfg.max_step + 1
        for b in range(len(seeds)):
            normals, _ = _draws(
                w.streams[b, NOISE_NORMALS], np.full(t1 * n_n, 2), np.zeros(t1 * n_n, np.int64)
            )
            uniforms, _ = _draws(
                w.streams[b, NOISE_UNIFORMS], np.full(t1 * n_u, 1), np.zeros(t1 * n_u, np.int64)
            )
            assert normals.tobytes() == sc.normals[b].tobytes()
            assert uniforms.tobytes() == sc.uniforms[b].tobytes()
        streams = EpisodeStreams.from_seeds(seeds)
        for b in range(len(seeds)):
            assert w.streams[b, CONTROL].tobytes() == pack_state(streams[b].bit_generator).tobytes()
    assert _pcg.matches_numpy()
    empty = worlds_for([], cfg)
    assert empty.n_episodes == 0 and empty.streams.shape[0] == 0


def test_libm_arctan2_is_within_the_margin_of_numpys() -> None:
    """The assumption object_which_sure rests on: on a spread of offsets (the arena's,
    tiny and exact ones), libm's arctan2 is at most one unit in the last place from
    numpy's, far inside ATAN2_MARGIN."""
    import numba

    @numba.njit
    def libm(dy: np.ndarray, dx: np.ndarray, out: np.ndarray) -> None:
        for i in range(dy.shape[0]):
            out[i] = np.arctan2(dy[i], dx[i])

    rng = np.random.default_rng(5)
    parts = [
        (rng.uniform(-400, 400, 400_000), rng.uniform(-400, 400, 400_000)),
        (rng.integers(-400, 400, 200_000) * 0.5, rng.integers(-400, 400, 200_000) * 1.0),
        (rng.uniform(-1e-6, 1e-6, 100_000), rng.uniform(-400, 400, 100_000)),
        (np.array([0.0, -0.0, 0.0, -0.0, 1.0, -1.0]), np.array([1.0, 1.0, -1.0, -1.0, 0.0, 0.0])),
    ]
    for dy, dx in parts:
        got = np.empty_like(dy)
        libm(dy, dx, got)
        assert np.abs(got - np.arctan2(dy, dx)).max() <= 5e-16 < _jit.ATAN2_MARGIN


@pytest.mark.parametrize("margin", [_jit.ATAN2_MARGIN, 1e-3])
def test_object_which_sure_agrees_with_numpys_arctan2(margin: float) -> None:
    """Certain answers are numpy's; uncertain ones (-2) only near a sensor's edge or
    the wrap, where numpy's arctan2 is needed. Headings and offsets are put on and
    next to the edges."""
    cfg = SimConfig()
    n, w = cfg.no_of_object_sensors, cfg.object_sensor_width
    half, rng_ = 0.5 * n * w, float(cfg.object_sensor_range)
    gen = np.random.default_rng(11)
    m = 60_000
    dist = gen.uniform(1.0, 260.0, m)
    edges = np.array([-half, -half + w, half - w, half, 180.0, -180.0])
    rel = np.where(gen.random(m) < 0.5, gen.uniform(-180, 180, m), gen.choice(edges, m))
    rel += gen.choice(np.array([0.0, 1e-13, -1e-13, 1e-9, -1e-9, 1e-4]), m)
    heading = gen.uniform(0, 360, m)
    ang = (heading + rel) * _DEG
    dx, dy = dist * np.cos(ang), dist * np.sin(ang)
    d = np.sqrt(dx * dx + dy * dy)
    want = np.empty(m, dtype=np.int64)
    got = np.empty(m, dtype=np.int64)
    atan = np.arctan2(dy, dx)
    for i in range(m):
        want[i] = _jit._object_which(atan[i], heading[i], d[i], n, w, half, rng_)
        got[i] = _jit.object_which_sure(dy[i], dx[i], heading[i], d[i], n, w, half, rng_, margin)
    sure = got != -2
    assert np.array_equal(got[sure], want[sure])
    assert sure.mean() > 0.5
    if margin > 1e-6:
        assert (~sure).sum() > 100  # the wide margin hands many rows to numpy
