"""Sensors: ray casting against known geometry, quantisation, NO_OBSTACLE, noise, object views."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from simhelpers import EXACT, ConstantController, make_scenario

from robotsim import BatchSim, Failure, SimConfig, observation_layout, run_episodes
from robotsim.sensors import apply_object_noise, apply_sonar_noise, object_view, quantise

LAYOUT = observation_layout(SimConfig())
CENTRE = LAYOUT.column("asonar_4")  # the central sonar cell


def first_obs(config: SimConfig, **kw: object) -> np.ndarray:
    sim = BatchSim("avoid", make_scenario(config, **kw), config)  # type: ignore[arg-type]
    return sim.observe()[0]


def test_sonar_reads_distance_to_cell_face() -> None:
    # Robot at x=100 facing +x; obstacle cell column 8 spans x 160..180 on row 5 (y 100..120).
    o = first_obs(EXACT, robot=(100.0, 110.0), heading=0.0, obstacles=((8, 5),))
    assert o[CENTRE] == 60
    # Its neighbours' inner rays (±7.5°) meet the same face at 60.5; ±17.5° and beyond miss.
    assert list(o[LAYOUT.sonar]) == [220, 220, 60, 60, 60, 220, 220]


def test_quantisation_rounds_to_step() -> None:
    # Face at x=160, robot at x=106.2 → 53.8 → 50; at 104.9 → 55.1 → 60 (rounded to nearest).
    assert first_obs(EXACT, robot=(106.2, 110.0), heading=0.0, obstacles=((8, 5),))[CENTRE] == 50
    assert first_obs(EXACT, robot=(104.9, 110.0), heading=0.0, obstacles=((8, 5),))[CENTRE] == 60
    d = np.array([0.0, 4.9, 5.1, 199.0, 204.0, 500.0])
    q = quantise(d, np.array([True] * 5 + [False]), EXACT, EXACT.range_of_sensor)
    assert list(q) == [0, 0, 10, 200, 200, 220]


def test_nothing_in_range_reads_no_obstacle() -> None:
    cfg = SimConfig(maxx=800, maxy=800).noiseless()
    o = first_obs(cfg, robot=(400.0, 400.0), heading=37.0)
    assert list(o[1:8]) == [cfg.no_obstacle] * 7


def test_walls_are_seen() -> None:
    o = first_obs(EXACT, robot=(300.0, 200.0), heading=0.0)
    assert o[4] == 100  # the east edge of the area is 100 units ahead


def test_swept_collision_with_thin_obstacle() -> None:
    """At speed 40 the endpoint lies beyond a 20-unit cell, yet the move is a collision."""
    cfg = SimConfig(initial_speed=40).noiseless()
    # Cell column 6 spans x 120..140; robot at x=105 → would end at x=145, a free cell.
    sc = make_scenario(cfg, robot=(105.0, 110.0), heading=0.0, obstacles=((6, 5),))
    assert not sc.occupancy[0, 5, int(145 // cfg.cell_size)]
    sim = BatchSim("avoid", sc, cfg, record=True)
    sim.observe()
    sim.step(np.zeros((1, 2), dtype=np.int64))
    res = sim.results()
    assert res.failure[0] == Failure.COLLISION
    assert res.steps_survived[0] == 0
    assert res.trajectories is not None
    np.testing.assert_allclose(res.trajectories.collision_point[0], [120.0, 110.0])


def test_leaving_the_area_is_a_collision() -> None:
    cfg = EXACT.replace(initial_speed=20)
    sc = make_scenario(cfg, robot=(390.0, 200.0), heading=0.0)
    sim = BatchSim("avoid", sc, cfg)
    sim.observe()
    sim.step(np.zeros((1, 2), dtype=np.int64))
    assert sim.results().failure[0] == Failure.COLLISION


def test_track_task_collision_only_stops_the_robot() -> None:
    cfg = SimConfig(initial_speed=40).noiseless()
    sc = make_scenario(
        cfg, robot=(105.0, 110.0), heading=0.0, obstacles=((6, 5),), obj=(112.0, 110.0)
    )
    sim = BatchSim("track", sc, cfg)
    sim.observe()
    sim.step(np.zeros((1, 2), dtype=np.int64))
    assert sim.active[0] and sim.speed[0] == 0 and sim.bumps[0] == 1
    assert sim.x[0] == 105.0


def test_sonar_noise_statistics() -> None:
    cfg = SimConfig(sonar_noise_sd=4.0, sonar_miss_prob=0.05, sonar_ghost_prob=0.03)
    rng = np.random.default_rng(7)
    n = 200_000
    d = np.where(np.arange(n) % 2 == 0, 100.0, np.inf)
    noisy, seen = apply_sonar_noise(
        d, rng.standard_normal(n), rng.random(n), rng.random(n), rng.random(n), cfg
    )
    real = np.isfinite(d)
    echoes = noisy[real & seen]
    assert abs(echoes.mean() - 100.0) < 0.05
    assert abs(echoes.std() - 4.0) < 0.05
    assert abs((~seen[real]).mean() - 0.05) < 0.003  # miss rate
    ghosts = noisy[~real & seen]
    assert abs(seen[~real].mean() - 0.03) < 0.002  # ghost rate
    assert ghosts.min() >= 0.0 and ghosts.max() <= cfg.range_of_sensor
    assert abs(ghosts.mean() - 100.0) < 3.0  # uniform over 0..range
    q = quantise(noisy, seen, cfg, cfg.range_of_sensor)
    assert set(np.unique(q)) <= set(range(0, 201, 10)) | {220}


def test_object_noise_statistics() -> None:
    cfg = SimConfig(object_noise_sd=3.0, object_miss_prob=0.1)
    rng = np.random.default_rng(8)
    n = 100_000
    noisy, seen = apply_object_noise(
        np.full(n, 80.0), np.ones(n, dtype=bool), rng.standard_normal(n), rng.random(n), cfg
    )
    assert abs((~seen).mean() - 0.1) < 0.005
    assert abs(noisy[seen].mean() - 80.0) < 0.05 and abs(noisy[seen].std() - 3.0) < 0.05


def test_noise_is_on_by_default_and_off_when_noiseless() -> None:
    cfg = SimConfig()
    assert cfg.sonar_noise_sd > 0 and cfg.sonar_miss_prob > 0 and cfg.sonar_ghost_prob > 0
    quiet = cfg.noiseless()
    assert quiet.sonar_noise_sd == quiet.sonar_miss_prob == quiet.sonar_ghost_prob == 0


@settings(max_examples=200, deadline=None)
@given(
    st.floats(0, 400),
    st.floats(0, 400),
    st.floats(0, 360),
    st.floats(0, 400),
    st.floats(0, 400),
    st.sampled_from([10.0, 20.0, 30.0, 45.0]),
)
def test_object_view_at_most_one_sensor(
    rx: float, ry: float, h: float, ox: float, oy: float, width: float
) -> None:
    cfg = SimConfig(object_sensor_width=width)
    a = [np.array([v]) for v in (rx, ry, h, ox, oy)]
    which, dist = object_view(a[0], a[1], a[2], a[3], a[4], cfg)
    assert -1 <= which[0] < cfg.no_of_object_sensors
    rel = (math.degrees(math.atan2(oy - ry, ox - rx)) - h + 180.0) % 360.0 - 180.0
    if which[0] >= 0:
        assert dist[0] <= cfg.object_sensor_range
        lo = cfg.object_offsets[which[0]] - width / 2
        assert lo - 1e-9 <= rel <= lo + width + 1e-9
    elif dist[0] <= cfg.object_sensor_range:
        assert abs(rel) >= 1.5 * width - 1e-9


@pytest.mark.parametrize("task", ["avoid", "track", "combined"])
def test_object_sensors_never_report_two_at_once(task: str) -> None:
    cfg = SimConfig()
    res = run_episodes(task, ConstantController(5, 10), range(60), cfg, record=True)
    assert res.trajectories is not None
    o = res.trajectories.obs[:, :, LAYOUT.objects]
    assert ((o < cfg.no_obstacle) & (o >= 0)).sum(axis=2).max() <= 1


def test_observations_are_on_the_schema_grid() -> None:
    cfg = SimConfig()
    res = run_episodes("combined", ConstantController(5, -10), range(40), cfg, record=True)
    assert res.trajectories is not None
    obs = res.trajectories.obs
    valid = obs[:, :, LAYOUT.speed] >= 0
    o = obs[valid]
    assert o.dtype == np.int64
    assert set(np.unique(o[:, LAYOUT.speed])) <= set(range(0, 41, 5))
    for part in (LAYOUT.sonar, LAYOUT.objects):
        assert set(np.unique(o[:, part])) <= set(range(0, 201, 10)) | {220}
    assert set(np.unique(o[:, LAYOUT.last_turn])) <= {-10, 0, 10}
    time, steps = o[:, LAYOUT.time], o[:, LAYOUT.steps]
    assert time.max() <= cfg.max_step and (steps <= time).all()


def test_noise_in_the_running_simulator() -> None:
    """Many copies of one scene with their own noise draws: rates and spread as configured."""
    cfg = SimConfig(sonar_noise_sd=6.0, sonar_miss_prob=0.1, sonar_ghost_prob=0.05)
    one = make_scenario(cfg, robot=(100.0, 110.0), heading=0.0, obstacles=((8, 5),))
    b = 4000
    rng = np.random.default_rng(3)
    sc = dataclasses.replace(
        one,
        **{
            f: np.repeat(getattr(one, f), b, axis=0)
            for f in ("occupancy", "robot_start", "robot_heading", "object_path", "object_heading")
        },
        normals=rng.standard_normal((b, *one.normals.shape[1:])),
        uniforms=rng.random((b, *one.uniforms.shape[1:])),
    )
    obs = BatchSim("avoid", sc, cfg).observe()
    centre = obs[:, CENTRE]  # true distance 60
    echo = centre[centre < cfg.no_obstacle]
    assert abs((centre == cfg.no_obstacle).mean() - 0.1) < 0.015
    assert abs(echo.mean() - 60.0) < 0.5
    assert 5.0 < echo.std() < 8.0  # 6.0 widened by the 10-unit quantisation
    empty = obs[:, LAYOUT.column("asonar_1")]  # it sees nothing in range
    assert abs((empty < cfg.no_obstacle).mean() - 0.05) < 0.012
