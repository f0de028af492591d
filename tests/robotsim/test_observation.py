"""The observation layout (robotsim.observation) against every reader of the observation:
the schema, the Gymnasium space, the noise draws, the batched simulator (kernels on and
off) and the plain reference, the controllers, covering and the racing operators."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pytest

from robotsim import (
    BatchFromSingle,
    ReactiveController,
    SimConfig,
    SingleFromBatch,
    generate_scenarios,
    obs_names,
    observation_layout,
    run_episode,
    run_episodes,
)
from robotsim.batch import BatchSim
from robotsim.observation import Sensor, _groups
from rulelang.schema import Domain
from zeigler.robot_schema import robot_schema
from zeigler.robot_task import RobotTask, default_engine_config

CONFIGS = [
    SimConfig(),
    SimConfig(no_of_sensors=5, no_of_object_sensors=2, object_sensor_width=45.0, max_step=40),
    SimConfig(no_of_sensors=1, no_of_object_sensors=1, object_sensor_width=60.0, rays_per_cell=3),
    SimConfig(no_of_sensors=9, no_of_object_sensors=4, object_sensor_width=90.0, max_step=30),
]
IDS = ["default", "5-2", "1-1", "9-4"]


@contextmanager
def kernels(on: bool) -> Iterator[None]:
    """The simulator's numba kernels on or off (``ROBOTSIM_JIT``)."""
    old = os.environ.get("ROBOTSIM_JIT")
    os.environ["ROBOTSIM_JIT"] = "1" if on else "0"
    try:
        yield
    finally:
        if old is None:
            del os.environ["ROBOTSIM_JIT"]
        else:
            os.environ["ROBOTSIM_JIT"] = old


@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_columns_and_draws_partition_the_vectors(cfg: SimConfig) -> None:
    """Every column is one sensor's, named once, its group's columns consecutive; the
    layout's positions are its groups'; the noise slices tile the draws; the kernels'
    positions are the slices' starts."""
    lay = observation_layout(cfg)
    assert lay.names == obs_names(cfg) and lay.n_obs == cfg.n_obs == len(set(lay.names))
    cols = np.arange(lay.n_obs)
    group = np.array([s.group for s in lay.sensors])
    for g in dict.fromkeys(group):
        where = np.flatnonzero(group == g)
        assert (np.diff(where) == 1).all(), g
    for g, pos in (
        ("speed", lay.speed),
        ("sonar", lay.sonar),
        ("object", lay.objects),
        ("last_turn", lay.last_turn),
        ("time", lay.time),
        ("steps", lay.steps),
    ):
        np.testing.assert_array_equal(np.atleast_1d(cols[pos]), np.flatnonzero(group == g))
    assert len(lay.sonar_names) == cfg.no_of_sensors
    assert len(lay.object_names) == cfg.no_of_object_sensors
    for n, parts in (
        (lay.n_normals, (lay.sonar_normals, lay.object_normals)),
        (lay.n_uniforms, (lay.sonar_miss, lay.sonar_ghost, lay.ghost_distance, lay.object_miss)),
    ):
        draws = np.zeros(n, dtype=int)
        for part in parts:
            draws[part] += 1
        assert (draws == 1).all()
    k = lay.columns
    assert (k.speed, k.sonar, k.objects) == (lay.speed, lay.sonar.start, lay.objects.start)
    assert (k.last_turn, k.time, k.steps) == (lay.last_turn, lay.time, lay.steps)
    assert (k.object_normals, k.object_miss) == (lay.object_normals.start, lay.object_miss.start)
    sc = generate_scenarios([1, 2], cfg)
    assert sc.normals.shape[2] == lay.n_normals and sc.uniforms.shape[2] == lay.n_uniforms
    assert hash(lay) == hash(observation_layout(cfg.replace()))


def test_a_group_must_be_consecutive() -> None:
    a, b = Sensor("a1", "a", 0, 1), Sensor("b", "b", 0, 1)
    assert _groups((a, Sensor("a2", "a", 0, 1), b))["a"] == slice(0, 2)
    with pytest.raises(ValueError, match="consecutive"):
        _groups((a, b, Sensor("a2", "a", 0, 1)))


@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_the_schema_is_the_layout(cfg: SimConfig) -> None:
    """The rule language's sensors: the layout's names and values, in its order."""
    lay = observation_layout(cfg)
    schema = robot_schema(cfg)
    assert schema.sensor_names == lay.names
    for v, s in zip(schema.sensors, lay.sensors, strict=True):
        assert v.domain == Domain(s.lo, s.hi, s.step, s.extra)
        assert (v.domain.min, v.domain.max) == (s.low, s.high)


@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_the_gym_space_is_the_layout(cfg: SimConfig) -> None:
    pytest.importorskip("gymnasium")
    from robotsim.gym_env import RobotSimEnv

    space = RobotSimEnv("combined", cfg).observation_space
    lay = observation_layout(cfg)
    assert space.shape == (lay.n_obs,)
    assert tuple(space.low) == lay.low and tuple(space.high) == lay.high


@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_covering_and_racing_read_the_layout(cfg: SimConfig) -> None:
    lay = observation_layout(cfg)
    assert {"last_turn", *lay.clock_names} <= set(lay.internal_names)
    assert {"time", "steps"} <= set(lay.clock_names)
    for task, skipped in (("avoid", lay.object_names), ("track", lay.sonar_names)):
        assert default_engine_config(task, cfg).cover.exclude == lay.internal_names + skipped
        rt = RobotTask(task, cfg)
        assert rt.memory_sensors == lay.memory == {"last_turn": "change_in_angle"}
        assert set(rt.memory_sensors.values()) <= set(rt.schema.action_names)
        assert not set(rt.condition_sensors) & set(lay.clock_names)
    assert default_engine_config("combined", cfg).cover.exclude == lay.internal_names
    assert set(RobotTask("avoid", cfg).condition_sensors) == set(lay.names) - {
        *lay.clock_names,
        *lay.object_names,
    }
    assert RobotTask("track", cfg).condition_sensors == tuple(
        n for n in lay.names if n not in lay.clock_names
    )


@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_the_reactive_controller_reads_the_layout(cfg: SimConfig) -> None:
    """At rest, nothing near, the object far off in o_s_1: speed up, turn toward it. A
    return right ahead and the object out of view: stay, turn on as ``last_turn`` says."""
    lay = observation_layout(cfg)
    state = dict.fromkeys(lay.names, cfg.no_obstacle)
    state.update(speed=0, last_turn=0, time=3, steps=1)
    state[lay.object_names[0]] = 150
    toward = int(np.sign(cfg.object_offsets[0])) * cfg.max_angle_change
    row = np.array([[state[n] for n in lay.names]], dtype=np.int64)
    act = ReactiveController(cfg).act(row, np.ones(1, dtype=bool))
    assert act.tolist() == [[cfg.change_in_speed, toward]]
    single = SingleFromBatch(ReactiveController(cfg), cfg)
    assert dict(single(state)) == {
        "change_in_speed": cfg.change_in_speed,
        "change_in_angle": toward,
    }
    state[lay.object_names[0]] = cfg.no_obstacle
    state[lay.sonar_names[cfg.no_of_sensors // 2]] = 10
    state["last_turn"] = -cfg.max_angle_change
    row = np.array([[state[n] for n in lay.names]], dtype=np.int64)
    act = BatchFromSingle(single, cfg).act(row, np.ones(1, dtype=bool))
    assert act.tolist() == [[0, -cfg.max_angle_change]]


def _recorded(cfg: SimConfig, seeds: list[int], jit: bool) -> Any:
    with kernels(jit):
        res = run_episodes("combined", ReactiveController(cfg), seeds, cfg, record=True)
    assert res.trajectories is not None
    return res


@pytest.mark.parametrize("noisy", [True, False], ids=["noise", "noiseless"])
@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_batch_kernels_and_reference_fill_the_same_columns(cfg: SimConfig, noisy: bool) -> None:
    """The batched simulator (numba kernels on and off) and the plain reference give the
    same observation, column by column; the state columns hold the robot's state."""
    cfg = cfg if noisy else cfg.noiseless()
    lay = observation_layout(cfg)
    seeds = [3, 14, 15, 92]
    fast, plain = _recorded(cfg, seeds, True), _recorded(cfg, seeds, False)
    tr = fast.trajectories
    np.testing.assert_array_equal(tr.obs, plain.trajectories.obs)
    for i, s in enumerate(seeds):
        ref = run_episode("combined", ReactiveController(cfg), s, cfg)
        n = len(ref.observations)
        obs = tr.obs[i, :n]
        np.testing.assert_array_equal(np.array(ref.observations), obs)
        np.testing.assert_array_equal(obs[:, lay.speed], tr.speed[i, :n])
        np.testing.assert_array_equal(obs[:, lay.time], np.arange(n))
        np.testing.assert_array_equal(obs[1:, lay.last_turn], tr.actions[i, : n - 1, 1])
        moves = np.cumsum(np.any(np.diff(tr.robot[i, :n], axis=0) != 0, axis=1))
        np.testing.assert_array_equal(obs[1:, lay.steps], moves)
        assert obs[0, lay.last_turn] == obs[0, lay.steps] == 0
        for name, col in (("sonar", lay.sonar), ("objects", lay.objects)):
            assert ((obs[:, col] <= cfg.no_obstacle) & (obs[:, col] >= 0)).all(), name
    for col in (lay.sonar, lay.objects):
        seen = tr.obs[..., col]
        assert ((seen >= 0) & (seen < cfg.no_obstacle)).any()


def test_write_state_is_the_kernels() -> None:
    """BatchSim.observe's state columns, numpy and fused, from the same state."""
    cfg = SimConfig(obstacle_density=0.0)
    lay = observation_layout(cfg)
    sc = generate_scenarios(list(range(6)), cfg)
    rng = np.random.default_rng(0)
    speed, turn, moved = (
        rng.integers(0, 9, 6) * 5,
        rng.integers(-1, 2, 6) * 10,
        rng.integers(0, 50, 6),
    )
    got = []
    for jit in (True, False):
        sim = BatchSim("track", sc, cfg)
        sim.speed[:], sim.last_turn[:], sim.moved[:], sim.t = speed, turn, moved, 7
        with kernels(jit):
            got.append(sim.observe().copy())
    np.testing.assert_array_equal(got[0], got[1])
    np.testing.assert_array_equal(got[0][:, lay.speed], speed)
    np.testing.assert_array_equal(got[0][:, lay.last_turn], turn)
    np.testing.assert_array_equal(got[0][:, lay.steps], moved)
    assert (got[0][:, lay.time] == 7).all()
