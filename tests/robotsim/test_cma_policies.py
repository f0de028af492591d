"""experiments/cma_baselines.py: the neural policy's inputs and actions, the reactive thresholds'
search space, and a tiny CMA-ES run being a function of its seed."""

from __future__ import annotations

import numpy as np
import pytest

from experiments import cma_baselines as cb
from robotsim.config import SimConfig, obs_names
from robotsim.controllers import ReactiveController
from robotsim.streams import EpisodeStreams

SIM = SimConfig()


def streams(n: int) -> EpisodeStreams:
    return EpisodeStreams.from_seeds(list(range(n)))


def obs_row(**values: int) -> np.ndarray:
    """One observation row, every column 0 unless given (sonar and objects: nothing seen)."""
    base = {n: 0 for n in obs_names(SIM)}
    base.update({n: SIM.no_obstacle for n in base if n.startswith(("asonar_", "o_s_"))})
    base.update(values)
    return np.array([[base[n] for n in obs_names(SIM)]], dtype=np.int64)


def policy(hidden: int, **weights: float) -> np.ndarray:
    """A weight vector, zero but for ``h<unit>_<input>``, ``speed_<unit|bias>`` and
    ``angle_<unit|bias>`` entries."""
    w1 = np.zeros((hidden, cb.N_INPUTS))
    w2 = np.zeros((2, hidden + 1))
    for key, v in weights.items():
        head, _, tail = key.partition("_")
        if head.startswith("h"):
            w1[int(head[1:]), cb.INPUT_NAMES.index(tail)] = v
        else:
            w2[("speed", "angle").index(head), hidden if tail == "bias" else int(tail)] = v
    return np.concatenate([w1.ravel(), w2.ravel()])


def test_input_vector_is_as_documented() -> None:
    sonar = {f"asonar_{i}": v for i, v in enumerate([220, 100, 50, 30, 220, 200, 10], 1)}
    obs = obs_row(speed=20, **sonar, o_s_2=80, last_turn=-10, time=50, steps=3)
    prev = np.array([[1.0, 0.0, 0.0, 0.5, 1.0, 1.0]])
    x = cb.policy_inputs(obs, prev, SIM)
    expected = [
        *[0.5, 1.0, 100 / 220, 50 / 220, 30 / 220, 1.0, 200 / 220, 10 / 220],
        *[0.0, 1.0, 0.0, 1.0, 80 / 220, 1.0],
        *[-1.0, 0.5],
        *[1.0, 0.0, 0.0, 0.5, 1.0, 1.0],
        1.0,
    ]
    assert len(cb.INPUT_NAMES) == cb.N_INPUTS == 23
    np.testing.assert_allclose(x, [expected])


@pytest.mark.parametrize(
    ("out", "step"),
    [(-0.9, -1), (-0.34, -1), (-1 / 3, 0), (-0.2, 0), (0.0, 0), (1 / 3, 0), (0.34, 1), (0.99, 1)],
    ids=lambda v: f"{v:g}",
)
def test_action_mapping_thresholds_at_a_third(out: float, step: int) -> None:
    assert cb.action_steps(np.array([out]))[0] == step


def test_weight_layout_and_row_blocks() -> None:
    # network 0 speeds up and keeps its heading; network 1 holds its speed and turns right
    a = policy(3, speed_bias=2.0, angle_bias=-0.2)
    b = policy(3, angle_bias=-2.0)
    assert a.size == cb.n_weights(3) == 23 * 3 + 2 * 4
    ctl = cb.NeuralPolicy(np.stack([a, b]), 3, SIM)
    ctl.reset(streams(4))
    acts = ctl.act(np.repeat(obs_row(), 4, axis=0), np.ones(4, dtype=bool))
    assert acts.tolist() == [[5, 0], [5, 0], [0, -10], [0, -10]]
    with pytest.raises(ValueError, match="equal blocks"):
        ctl.reset(streams(3))


def test_previous_object_features_are_per_episode_memory() -> None:
    # turn left exactly when the centre object sensor saw the object on the step before
    w = policy(1, h0_prev_seen_2=10.0, angle_0=2.0)
    ctl = cb.NeuralPolicy(w, 1, SIM)
    seen = np.repeat(obs_row(o_s_2=80), 2, axis=0)
    for _ in range(2):  # a reset forgets the previous episode
        ctl.reset(streams(2))
        first = ctl.act(seen, np.array([True, False]))
        second = ctl.act(seen, np.ones(2, dtype=bool))
        assert first[:, 1].tolist() == [0, 0]
        assert second[:, 1].tolist() == [10, 0]  # row 1 was not active on the first step


def test_thresholds_round_trip_and_rounding() -> None:
    defaults = cb.default_thresholds(SIM)
    assert set(defaults) == {t.name for t in cb.REACTIVE_SPACE}
    assert cb.decode_thresholds(cb.encode_thresholds(defaults), SIM) == defaults
    ReactiveController(SIM, **defaults)
    x = cb.encode_thresholds(defaults)
    names = [t.name for t in cb.REACTIVE_SPACE]
    x[names.index("avoid_distance")] = -0.7
    x[names.index("side_distance")] = 2.26
    x[names.index("cruise_speed")] = 2.6
    x[names.index("chase_speed")] = 9.3
    x[names.index("match_speed")] = -1.0
    d = cb.decode_thresholds(x, SIM)
    assert (d["avoid_distance"], d["side_distance"]) == (0, 23)
    assert (d["cruise_speed"], d["chase_speed"], d["match_speed"]) == (15, 40, 0)


@pytest.mark.parametrize("learner", ["neural", "reactive"])
def test_tiny_run_is_a_function_of_its_seed(learner: str) -> None:
    pytest.importorskip("cma")
    pytest.importorskip("threadpoolctl")

    def tiny(seed: int) -> dict:
        s = cb.Settings(
            learner, seed=seed, budget=1500, checkpoints=(0,), popsize=4,
            maps_per_candidate=2, hidden=3, maps=6,
        )  # fmt: skip
        out = cb.run(s)
        for cp in out["checkpoints"]:
            del cp["wall_seconds"], cp["train_seconds"]
        return out

    a, b, other = tiny(3), tiny(3), tiny(4)
    assert a == b
    assert a["final_mean"] != other["final_mean"]
    assert [cp["target"] for cp in a["checkpoints"]] == [0, 1500]
    last = a["checkpoints"][-1]
    assert last["robot_steps"] >= 1500 and last["generations"] >= 1
    assert len(last["successes"]) == 6
