"""Tasks and payoff (docs/design.md §4), the D9 loopholes, and the calibrated default world (D3)."""

from __future__ import annotations

import numpy as np
import pytest

from robotsim import (
    CircleController,
    Failure,
    RandomController,
    ReactiveController,
    SimConfig,
    StopController,
    get_task,
    payoff,
    progress,
    run_episodes,
)


@pytest.mark.parametrize(
    ("n", "success", "expected"),
    [
        (0, False, 0.0),
        (50, False, 0.5 * 50 / 99),
        (99, False, 0.5),
        (100, True, 1.0),
        (100, False, 0.5),
        (37, True, 1.0),
    ],
    ids=["n0", "n50", "n99", "success", "survived-but-failed", "success-any-n"],
)
def test_payoff_formula(n: int, success: bool, expected: float) -> None:
    got = payoff(np.array([n]), np.array([success]), SimConfig())
    assert got[0] == pytest.approx(expected, abs=1e-15)


def test_unknown_task() -> None:
    with pytest.raises(ValueError, match="unknown task 'fly'"):
        get_task("fly")


def test_results_payoff_matches_formula() -> None:
    cfg = SimConfig()
    res = run_episodes("combined", RandomController(cfg), range(50), cfg)
    share = progress(res.max_displacement, get_task("combined"), cfg)
    np.testing.assert_array_equal(
        res.payoff, payoff(res.steps_survived, res.success, cfg, progress=share)
    )
    assert ((share > 0) & (share <= 1)).all()
    plain = SimConfig(distance_shaping=False)
    res_plain = run_episodes("combined", RandomController(plain), range(50), plain)
    np.testing.assert_array_equal(
        res_plain.payoff, payoff(res_plain.steps_survived, res_plain.success, plain)
    )
    assert (res.steps_survived[res.success] == cfg.max_step).all()
    assert (res.failure[res.success] == Failure.NONE).all()


@pytest.mark.parametrize("task", ["avoid", "combined"])
@pytest.mark.parametrize("loophole", [StopController, CircleController], ids=["stop", "circle"])
def test_loophole_controllers_never_succeed(task: str, loophole: type) -> None:
    """D9: stopping or circling in place survives but does not travel min_distance."""
    cfg = SimConfig()
    res = run_episodes(task, loophole(cfg), range(200), cfg)
    assert res.success.sum() == 0
    assert (res.payoff <= 0.5).all()


def test_stopping_earns_less_than_moving_and_crashing() -> None:
    """Distance shaping: surviving in place must not be the best way to fail (fidelity.md)."""
    cfg = SimConfig()
    stop = run_episodes("avoid", StopController(cfg), range(100), cfg)
    assert stop.payoff.max() < 0.05
    shaped = payoff(np.array([60]), np.array([False]), cfg, progress=np.array([1.0]))
    assert shaped[0] == pytest.approx(0.5 * 60 / 99)
    plain = SimConfig(distance_shaping=False)
    stop_plain = run_episodes("avoid", StopController(plain), range(20), plain)
    assert (stop_plain.payoff == 0.5).all()


def test_stop_controller_survives_avoid_without_the_distance_rule() -> None:
    """Without D9 the stopping robot would 'succeed' — the rule is what stops it."""
    cfg = SimConfig(min_distance=0.0)
    res = run_episodes("avoid", StopController(cfg), range(50), cfg)
    assert res.success.all()
    res9 = run_episodes("avoid", StopController(), range(50))
    assert (res9.failure == Failure.TOO_CLOSE).all()


def test_reactive_controller_is_a_serious_avoider() -> None:
    """Issue 3: >= 95% on avoid in the default world (calibration: docs/calibration.md)."""
    cfg = SimConfig()
    res = run_episodes("avoid", ReactiveController(cfg), range(5000, 5600), cfg)
    assert res.success_rate >= 0.95


def test_default_world_is_calibrated_for_combined() -> None:
    """docs/design.md D3: the hand-written controller succeeds on combined 50–80% of the time."""
    cfg = SimConfig()
    res = run_episodes("combined", ReactiveController(cfg), range(6000, 6600), cfg)
    assert 0.5 <= res.success_rate <= 0.8


def test_random_controller_is_much_worse() -> None:
    cfg = SimConfig()
    rnd = run_episodes("avoid", RandomController(cfg), range(300), cfg)
    assert rnd.success_rate < 0.2
