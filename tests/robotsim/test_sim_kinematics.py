"""Kinematic limits (design.md §2): speed and heading change per step, speed range, action grid."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from robotsim import ACTION_NAMES, OBS_NAMES, RandomController, SimConfig, run_episodes
from robotsim.robot import apply_action, clip_actions
from zeigler.robot_schema import robot_schema


@settings(max_examples=200, deadline=None)
@given(arrays(np.int64, st.tuples(st.integers(1, 20), st.just(2)), elements=st.integers(-99, 99)))
def test_clipped_actions_are_on_the_grid(actions: np.ndarray) -> None:
    a = clip_actions(actions, SimConfig())
    assert set(np.unique(a[:, 0])) <= {-5, 0, 5}
    assert set(np.unique(a[:, 1])) <= {-10, 0, 10}
    # Signs are kept; grid values pass unchanged.
    assert (np.sign(a) * np.sign(actions) >= 0).all()
    grid = np.array([[-5, -10], [0, 0], [5, 10]])
    np.testing.assert_array_equal(clip_actions(grid, SimConfig()), grid)


@settings(max_examples=200, deadline=None)
@given(
    st.integers(0, 8).map(lambda k: 5 * k),
    st.floats(0, 359.9),
    st.integers(-50, 50),
    st.integers(-50, 50),
)
def test_apply_action_limits(speed: int, heading: float, ds: int, da: int) -> None:
    cfg = SimConfig()
    sp, hd, turn = apply_action(np.array([speed]), np.array([heading]), np.array([[ds, da]]), cfg)
    assert 0 <= sp[0] <= cfg.max_speed and abs(sp[0] - speed) <= cfg.change_in_speed
    assert sp[0] % 5 == 0 and 0.0 <= hd[0] < 360.0
    dh = (hd[0] - heading + 180.0) % 360.0 - 180.0
    assert abs(dh - turn[0]) < 1e-9 and turn[0] in (-10, 0, 10)


@pytest.mark.parametrize("task", ["avoid", "track"])
def test_limits_hold_along_random_episodes(task: str) -> None:
    cfg = SimConfig()
    res = run_episodes(task, RandomController(cfg), range(80), cfg, record=True)
    tr = res.trajectories
    assert tr is not None
    for i in range(80):
        e = int(tr.end_step[i])
        sp = tr.speed[i, : e + 1]
        assert ((sp >= 0) & (sp <= 40)).all()
        step = np.hypot(*np.diff(tr.robot[i, : e + 1], axis=0).T)
        # On track a bump stops the robot where it was: speed 0, no move.
        bump = (np.abs(np.diff(sp)) > 5) & (sp[1:] == 0)
        assert task == "track" or not bump.any()
        assert (step[bump] == 0).all()
        assert (np.abs(np.diff(sp))[~bump] <= 5).all()
        dh = (np.diff(tr.heading[i, : e + 1]) + 180.0) % 360.0 - 180.0
        assert (np.abs(dh) <= 10 + 1e-9).all()
        assert (np.abs(step - sp[1:]) < 1e-9).all()


def test_names_match_the_robot_schema() -> None:
    schema = robot_schema()
    assert tuple(v.name for v in schema.sensors) == OBS_NAMES
    assert tuple(v.name for v in schema.actions) == ACTION_NAMES
