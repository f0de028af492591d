"""The numba kernels (robotsim._jit) against the numpy code they replace, bit for bit.

cast_rays and object_paths dispatch to the kernels when numba imports and
ROBOTSIM_JIT is not 0, and so do BatchSim.observe and BatchSim.step (the fused
kernels, also needing numba's cos/sin to be numpy's); every float downstream (the
scenarios, the sensor readings, the episodes' payoffs, trajectories and the whole
simulator state) must be the same either way.
"""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robotsim import _jit, world
from robotsim.batch import BatchSim, run_episodes
from robotsim.config import SimConfig
from robotsim.controllers import RandomController, ReactiveController
from robotsim.sensors import PaddedGrid, _merge_rays, _walk_rays, cast_rays
from robotsim.streams import EpisodeStreams
from robotsim.target import object_paths
from robotsim.world import generate_scenarios

needs_numba = pytest.mark.skipif(not _jit.AVAILABLE, reason="numba is not installed")
needs_trig = pytest.mark.skipif(
    not _jit.trig_matches_numpy(),
    reason="numba's cos/sin differ from numpy's here: object_paths stays in numpy",
)
needs_fused = pytest.mark.skipif(
    not (_jit.AVAILABLE and _jit.trig_matches_numpy()),
    reason="the fused observe/step kernels are off here (no numba or cos/sin differ)",
)

_DEG = math.pi / 180.0


def same(a: Any, b: Any) -> bool:
    """Equal bit for bit (shape, dtype, every byte: signed zeros and NaNs included)."""
    if isinstance(a, tuple):
        return all(same(u, v) for u, v in zip(a, b, strict=True))
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def numpy_only(fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(*args)`` with the kernels off (ROBOTSIM_JIT=0), restoring the environment."""
    old = os.environ.get("ROBOTSIM_JIT")
    os.environ["ROBOTSIM_JIT"] = "0"
    try:
        return fn(*args)
    finally:
        if old is None:
            del os.environ["ROBOTSIM_JIT"]
        else:
            os.environ["ROBOTSIM_JIT"] = old


@pytest.fixture(autouse=True)
def _jit_on(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("ROBOTSIM_JIT", raising=False)


def check_rays(
    occ: np.ndarray,
    cell: float,
    ep: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    ang: np.ndarray,
    length: np.ndarray | float,
) -> None:
    grid = PaddedGrid(occ, cell)
    got = cast_rays(grid, ep, x, y, ang, length)
    assert got.dtype == np.float64 and got.shape == x.shape
    want = _walk_rays(grid, ep, x, y, ang, length)
    assert same(got, want), np.flatnonzero(got.view(np.int64) != want.view(np.int64))
    assert same(numpy_only(cast_rays, grid, ep, x, y, ang, length), want)
    lmax = float(np.max(length)) if x.size else math.inf
    if cell.is_integer() and math.isfinite(lmax):
        k = math.ceil(max(lmax, 0.0) / cell) + 1
        assert same(_merge_rays(grid, ep, x, y, ang, length, k), want)


@needs_numba
@settings(max_examples=200, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    density=st.floats(0.0, 0.7),
    cell=st.sampled_from([20.0, 10.0, 25.0, 7.0, 1.0, 0.1, 0.3]),
    shape=st.tuples(st.integers(1, 9), st.integers(1, 9)),
    n=st.integers(0, 80),
    scalar_length=st.booleans(),
)
def test_cast_rays_jit_equals_numpy(
    seed: int,
    density: float,
    cell: float,
    shape: tuple[int, int],
    n: int,
    scalar_length: bool,
) -> None:
    """Corner and edge starts, axis-parallel and diagonal rays, per-ray or one length,
    integer and fractional cell sizes: where crossing times tie and zeros are signed."""
    rng = np.random.default_rng(seed)
    rows, cols = shape
    occ = rng.random((3, rows, cols)) < density
    ep = rng.integers(0, 3, n)
    gx = rng.integers(0, 2 * cols + 1, n) * (cell / 2)
    gy = rng.integers(0, 2 * rows + 1, n) * (cell / 2)
    fx = rng.uniform(0.0, cols * cell, n)
    fy = rng.uniform(0.0, rows * cell, n)
    pick = rng.choice([0, 0, 1, 2], n)
    x = np.where(pick == 0, gx, np.where(pick == 1, fx, gx))
    y = np.where(pick == 0, gy, np.where(pick == 1, fy, fy))
    ang = np.where(
        rng.random(n) < 0.7, rng.integers(-8, 17, n) * 45.0, rng.uniform(-360.0, 360.0, n)
    )
    lengths = np.where(
        rng.random(n) < 0.5,
        rng.integers(0, 11, n) * (cell / 2),
        rng.uniform(0.0, 1.5 * cell * max(rows, cols), n),
    )
    length: np.ndarray | float = float(lengths[0]) if scalar_length and n else lengths
    check_rays(occ, cell, ep, x, y, ang, length)


@needs_numba
def test_cast_rays_jit_on_generated_worlds() -> None:
    """Sonar-like and move-like rays over simulator worlds, incl. unbounded lengths."""
    cfg = SimConfig(obstacle_density=0.2)
    sc = generate_scenarios(list(range(8)), cfg)
    rng = np.random.default_rng(4)
    n = 5000
    ep = rng.integers(0, 8, n)
    x = rng.uniform(0.0, cfg.maxx, n)
    y = rng.uniform(0.0, cfg.maxy, n)
    ang = rng.uniform(-360.0, 720.0, n)
    for length in (200.0, rng.integers(0, 41, n).astype(float), math.inf, 1e6):
        check_rays(sc.occupancy, float(cfg.cell_size), ep, x, y, ang, length)


@needs_numba
@pytest.mark.parametrize("cell", [0.1, 0.3, 0.7, 1.1])
def test_cast_rays_jit_boundary_zero_ties(cell: float) -> None:
    """Starts exactly on a boundary ``k * c`` (in floats) where ``floor(x / c)`` is ``k`` or
    ``k - 1``: crossing times of +0.0 and -0.0 meet, and np.minimum's choice shows."""
    ks = np.arange(1, 60)
    on = ks * cell
    x = np.repeat(np.concatenate([on, on]), 8)
    y = np.repeat(np.concatenate([on, on[::-1]]), 8)
    ang = np.tile(np.arange(8) * 45.0, 2 * ks.size)
    size = 62
    occ = np.random.default_rng(int(cell * 10)).random((1, size, size)) < 0.5
    ep = np.zeros(x.size, dtype=np.int64)
    check_rays(occ, cell, ep, x, y, ang, np.full(x.size, 3.0 * cell))


@needs_numba
@needs_trig
@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    b=st.integers(1, 40),
    density=st.sampled_from([0.0, 0.1, 0.3, 0.5]),
    max_turn=st.sampled_from([8.0, 5.0, 45.0, 7.5]),
    probe=st.sampled_from([30.0, 10.0, 60.0]),
    margin=st.sampled_from([15.0, 0.0, 3.0]),
    cell=st.sampled_from([20, 10, 40]),
)
def test_object_paths_jit_equals_numpy(
    seed: int,
    b: int,
    density: float,
    max_turn: float,
    probe: float,
    margin: float,
    cell: int,
) -> None:
    cfg = SimConfig(
        obstacle_density=density,
        object_max_turn=max_turn,
        object_probe_angle=probe,
        object_wall_margin=margin,
        cell_size=cell,
    )
    seeds = [seed % 10_000 + i for i in range(b)]
    sc = numpy_only(generate_scenarios, seeds, cfg)
    rng = np.random.default_rng(seed)
    turn = rng.standard_normal((b, cfg.max_step)) * rng.choice([1.0, 5.0])
    side = rng.random((b, cfg.max_step))
    args = (sc.occupancy, sc.object_path[:, 0], sc.object_heading[:, 0], turn, side, cfg)
    got = object_paths(*args)
    want = numpy_only(object_paths, *args)
    assert same(got, want)


@needs_numba
@needs_trig
def test_object_paths_jit_from_odd_starts() -> None:
    """Starts at the margin box's edges, on cell boundaries and headings off 0..360."""
    cfg = SimConfig(obstacle_density=0.3, object_wall_margin=0.0)
    b = 64
    sc = numpy_only(generate_scenarios, list(range(b)), cfg)
    rng = np.random.default_rng(9)
    start = np.stack(
        [
            rng.integers(0, cfg.maxx // 10 + 1, b) * 10.0,
            rng.integers(0, cfg.maxy // 10 + 1, b) * 10.0,
        ],
        axis=1,
    )
    heading = rng.choice([-720.0, -90.0, 0.0, 45.0, 359.0, 360.0, 1000.5], b)
    turn = rng.standard_normal((b, cfg.max_step)) * 3.0
    side = rng.random((b, cfg.max_step))
    args = (sc.occupancy, start, heading, turn, side, cfg)
    assert same(object_paths(*args), numpy_only(object_paths, *args))


@needs_numba
@needs_trig
def test_numba_trig_equals_numpy_on_a_million_angles() -> None:
    rng = np.random.default_rng(123)
    deg = np.concatenate([rng.uniform(-60.0, 420.0, 600_000), rng.uniform(-1e4, 1e4, 400_000)])
    a = deg * _DEG
    got = np.empty((2, a.size))
    _jit._cos_sin(a, got)
    assert same(got, np.stack([np.cos(a), np.sin(a)]))


@needs_numba
def test_kernel_mod_and_floor_divide_follow_numpy() -> None:
    rng = np.random.default_rng(2)
    v = np.concatenate(
        [
            rng.uniform(-1000.0, 1000.0, 20_000),
            np.arange(-1080.0, 1080.5, 0.5),
            [0.0, -0.0, 5e-324, -5e-324, 360.0 - 2**-44, -(2**-60)],
        ]
    )
    mod = np.array([_jit.numpy_mod(float(u), 360.0) for u in v])
    assert same(mod, np.mod(v, 360.0))
    for c in (20.0, 0.1, 7.0, 0.3):
        fd = np.array([_jit._floor_divide(float(u), c) for u in v])
        assert same(fd, np.floor_divide(v, c)), c


RESULT_FIELDS = ("payoff", "success", "steps_survived", "failure", "distance", "bumps")


def assert_same_results(got: Any, want: Any) -> None:
    """Every field of two EpisodeResults (and their trajectories) equal bit for bit."""
    for name in (*RESULT_FIELDS, "max_displacement"):
        assert same(getattr(got, name), getattr(want, name)), name
    assert (got.trajectories is None) == (want.trajectories is None)
    if want.trajectories is not None:
        names = [f.name for f in dataclasses.fields(want.trajectories)]
        assert {"robot", "heading", "obs", "object", "collision_point"} <= set(names)
        for name in names:
            assert same(getattr(got.trajectories, name), getattr(want.trajectories, name)), name


NOISY = SimConfig(
    sonar_miss_prob=0.2, sonar_ghost_prob=0.3, object_miss_prob=0.2, obstacle_density=0.2
)


@needs_numba
@pytest.mark.parametrize("task", ["avoid", "track", "combined"])
@pytest.mark.parametrize(
    "cfg",
    [SimConfig(), SimConfig().noiseless(), NOISY],
    ids=["default", "noiseless", "noisy"],
)
def test_run_episodes_jit_equals_numpy(task: str, cfg: SimConfig) -> None:
    """120 episodes, recorded: payoffs, steps and every trajectory array the same."""
    seeds = list(range(500, 620))

    def run() -> Any:
        return run_episodes(task, ReactiveController(cfg), seeds, cfg, record=True)

    assert_same_results(run(), numpy_only(run))


@needs_numba
@pytest.mark.parametrize("record", [True, False])
def test_mixed_task_batches_jit_equals_numpy(record: bool) -> None:
    """One task per episode in a batch, the reactive and the random controller."""
    cfg = SimConfig(obstacle_density=0.15)
    seeds = list(range(40, 190))
    tasks = ["avoid", "track", "combined"] * 50
    for ctl in (ReactiveController(cfg), RandomController(cfg)):

        def run(ctl: Any = ctl) -> Any:
            return run_episodes(tasks, ctl, seeds, cfg, record=record)

        assert_same_results(run(), numpy_only(run))


STATE = (
    "x", "y", "heading", "speed", "last_turn", "moved", "t", "active", "failure", "survived",
    "distance", "max_disp", "bumps", "obs", "collision_point", "end_step",
)  # fmt: skip
RECORDS = ("rec_robot", "rec_heading", "rec_speed", "rec_obs", "rec_actions")


def assert_same_state(got: BatchSim, want: BatchSim) -> None:
    for name in STATE + (RECORDS if want.record else ()):
        assert same(getattr(got, name), getattr(want, name)), name


def odd_actions(rng: np.random.Generator, b: int) -> np.ndarray:
    """Actions off the grid, beyond the limits, on rounding ties (±2.5, ±5, ±7.5 ...),
    signed zeros, as floats or ints."""
    kind = rng.integers(0, 4)
    if kind == 0:
        return rng.integers(-12, 13, (b, 2)) * 2.5
    if kind == 1:
        return rng.uniform(-40.0, 40.0, (b, 2)) * rng.choice([1.0, 1e-3, 1e6], (b, 2))
    if kind == 2:
        return rng.integers(-25, 26, (b, 2))
    return rng.choice([0.0, -0.0, 5.0, -10.0, 2.5, -7.5, 1e300, -1e300], (b, 2))


@needs_fused
@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    b=st.integers(1, 30),
    density=st.sampled_from([0.0, 0.1, 0.3, 0.6]),
    cell=st.sampled_from([20, 10, 40]),
    rays=st.integers(1, 3),
    sensors=st.sampled_from([(7, 3, 30.0), (5, 2, 45.0), (1, 1, 60.0), (9, 4, 90.0)]),
    noisy=st.booleans(),
    record=st.booleans(),
)
def test_batchsim_steps_jit_equals_numpy(
    seed: int,
    b: int,
    density: float,
    cell: int,
    rays: int,
    sensors: tuple[int, int, float],
    noisy: bool,
    record: bool,
) -> None:
    """Two BatchSims stepped side by side with the same odd actions (one of them with
    ROBOTSIM_JIT=0): the whole state after every observe and step is the same."""
    ns, no, width = sensors
    cfg = SimConfig(
        obstacle_density=density,
        cell_size=cell,
        rays_per_cell=rays,
        no_of_sensors=ns,
        no_of_object_sensors=no,
        object_sensor_width=width,
        initial_speed=10,
        max_step=30,
    )
    if noisy:
        cfg = cfg.replace(sonar_ghost_prob=0.3, sonar_miss_prob=0.2, object_miss_prob=0.2)
    else:
        cfg = cfg.noiseless()
    rng = np.random.default_rng(seed)
    tasks = [str(rng.choice(["avoid", "track", "combined"])) for _ in range(b)]
    sc = numpy_only(generate_scenarios, [seed + i for i in range(b)], cfg)
    got = BatchSim(tasks, sc, cfg, record=record)
    want = BatchSim(tasks, sc, cfg, record=record)
    while not want.done:
        assert same(got.observe(), numpy_only(want.observe))
        assert_same_state(got, want)
        acts = odd_actions(rng, b)
        got.step(acts)
        numpy_only(want.step, acts)
        assert_same_state(got, want)
    assert got.done
    assert_same_results(got.results(), want.results())


@needs_fused
def test_observe_given_rows_jit_equals_numpy() -> None:
    """observe(rows) with inactive, repeated and negative rows (the last: numpy's indexing)."""
    cfg = SimConfig(obstacle_density=0.3)
    sc = numpy_only(generate_scenarios, list(range(12)), cfg)
    got, want = BatchSim("combined", sc, cfg), BatchSim("combined", sc, cfg)
    ctl = RandomController(cfg)
    ctl.reset(EpisodeStreams.from_seeds(list(range(12))))
    for _ in range(40):
        acts = np.asarray(ctl.act(numpy_only(want.observe), want.active.copy()))
        got.observe()
        got.step(acts)
        numpy_only(want.step, acts)
    assert not want.active.all()
    for rows in (np.arange(12), np.array([3, 3, 0, 11]), np.array([-1, 2, -12]), np.array([5])):
        assert same(got.observe(rows), numpy_only(want.observe, rows))
        assert_same_state(got, want)


@needs_numba
@pytest.mark.parametrize("jit", ["1", "0"])
def test_bad_actions_raise_the_same(jit: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROBOTSIM_JIT", jit)
    cfg = SimConfig()
    sc = generate_scenarios([1, 2, 3], cfg)
    sim = BatchSim("avoid", sc, cfg)
    sim.observe()
    with pytest.raises(ValueError, match="shape"):
        sim.step(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="shape"):
        sim.step(np.zeros(6))
    with pytest.raises(IndexError):
        sim.step(np.zeros((2, 2)))
    assert sim.t == 0


@needs_numba
def test_dispatch_follows_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    names = ("walk_rays_kernel", "object_paths_kernel", "observe_kernel", "step_kernel")
    calls = dict.fromkeys(names, 0)

    def counting(name: str) -> Callable[..., None]:
        kernel = getattr(_jit, name)

        def count(*a: Any) -> None:
            calls[name] += 1
            kernel(*a)

        return count

    for name in names:
        monkeypatch.setattr(_jit, name, counting(name))
    monkeypatch.setattr(world, "WORLD_CACHE", world.WorldCache(0))  # every world drawn here
    cfg = SimConfig()
    from robotsim.world import WORLD_CACHE

    WORLD_CACHE.clear()  # the worlds are drawn (the object paths computed) in this run
    run_episodes("avoid", ReactiveController(cfg), [1, 2], cfg)
    fused = _jit.fused_enabled()
    assert calls["object_paths_kernel"] == (1 if _jit.trig_matches_numpy() else 0)
    # Fused: one observe and one step kernel call a step, no separate ray walks.
    assert calls["observe_kernel"] == calls["step_kernel"] == (100 if fused else 0)
    assert (calls["walk_rays_kernel"] > 0) != fused
    # Without the fused kernels (cos/sin not numpy's), the ray walk kernel alone.
    monkeypatch.setattr(_jit, "fused_enabled", lambda: False)
    before = dict(calls)
    run_episodes("avoid", ReactiveController(cfg), [1, 2], cfg)
    assert calls["walk_rays_kernel"] > before["walk_rays_kernel"]
    assert calls["observe_kernel"] == before["observe_kernel"]
    monkeypatch.setenv("ROBOTSIM_JIT", "0")
    before = dict(calls)
    run_episodes("avoid", ReactiveController(cfg), [1, 2], cfg)
    assert calls == before
    monkeypatch.setenv("ROBOTSIM_JIT", "1")
    monkeypatch.setattr(_jit, "AVAILABLE", False)
    run_episodes("avoid", ReactiveController(cfg), [1, 2], cfg)
    assert calls == before


@needs_fused
def test_fused_kernels_have_no_fma(tmp_path: Path) -> None:
    """Compiled afresh (no cache), the fused kernels' machine code has no FMA instruction
    (numba without fastmath: LLVM may not contract ``a * b + c``)."""
    code = (
        "import re, numpy as np\n"
        "from robotsim import SimConfig, ReactiveController, run_episodes, _jit\n"
        "cfg = SimConfig()\n"
        "run_episodes('combined', ReactiveController(cfg), [1, 2, 3], cfg)\n"
        "for name in ('observe_kernel', 'object_obs_kernel', 'step_kernel', 'loss_kernel'):\n"
        "    k = getattr(_jit, name)\n"
        "    assert k.signatures, name\n"
        "    for sig in k.signatures:\n"
        "        asm = k.inspect_asm(sig)\n"
        "        assert re.search(r'v?(mul|div|sqrt)sd', asm), name\n"
        "        assert not re.search(r'vf(n)?m(add|sub)', asm), name\n"
        # The check can fail: with fastmath, a * b + c becomes one FMA on this CPU.
        "import numba\n"
        "ctl = numba.njit(fastmath=True)(lambda a, b, c: a * b + c)\n"
        "ctl(1.0, 2.0, 3.0)\n"
        "fma = re.search(r'vf(n)?m(add|sub)', ctl.inspect_asm(ctl.signatures[0]))\n"
        "print('ok' if fma else 'no fma on this CPU')\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "ROBOTSIM_JIT"}
    env["NUMBA_CACHE_DIR"] = str(tmp_path)  # compiled afresh, so inspect_asm works
    out = subprocess.run(
        [sys.executable, "-W", "ignore", "-c", code],
        capture_output=True,
        text=True,
        env=env,
        check=False,
        cwd=Path(__file__).resolve().parents[2],
    )
    assert out.returncode == 0, out.stderr
    if out.stdout.strip() != "ok":
        pytest.skip(out.stdout.strip())


def test_without_numba_the_numpy_code_runs() -> None:
    """numba missing (its import fails): no error, the same results as ROBOTSIM_JIT=0."""
    code = (
        "import sys; sys.modules['numba'] = None\n"
        "import numpy as np\n"
        "from robotsim import SimConfig, ReactiveController, run_episodes, _jit\n"
        "assert not _jit.AVAILABLE and not _jit.kernels_enabled()\n"
        "cfg = SimConfig()\n"
        "r = run_episodes('combined', ReactiveController(cfg), list(range(20)), cfg)\n"
        "sys.stdout.write(r.payoff.tobytes().hex())\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "ROBOTSIM_JIT"}
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=env,
        check=True,
        cwd=Path(__file__).resolve().parents[2],
    )
    cfg = SimConfig()
    want = numpy_only(
        lambda: run_episodes("combined", ReactiveController(cfg), list(range(20)), cfg)
    )
    assert out.stdout == want.payoff.tobytes().hex()
