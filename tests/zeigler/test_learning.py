"""The robot task adapter and learning on the ``avoid`` task (issue 5: "learning is real").

The slow test runs 50 generations on ``avoid`` at the default density and
compares the evolved set with its seed, a random rule set of the same size and
the hand-written reactive controller on 200 held-out maps (docs/design.md D10: held-out
figures only). The full measurement is in docs/results.md.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from robotsim.batch import run_episodes
from robotsim.config import SimConfig
from robotsim.controllers import ReactiveController
from rulelang.ast import Action, Condition, Rule, Setting
from rulelang.parser import parse, parse_file
from zeigler.config import ZeiglerConfig
from zeigler.controller import RuleController
from zeigler.evolve import Zeigler
from zeigler.parallel import make_executor
from zeigler.population import random_rule, seed_variables
from zeigler.robot_task import RobotTask

ROOT = Path(__file__).resolve().parents[2]
AHEAD = Rule((Condition("asonar_4", 150, 220),), (Action((Setting("change_in_speed", 5),)),), 0.5)
TURN = Rule((Condition("asonar_4", 0, 140),), (Action((Setting("change_in_angle", 10),)),), 0.4)


def test_rule_controller_counts_firings_like_the_task() -> None:
    task = RobotTask("avoid")
    seeds = np.random.SeedSequence(1).spawn(6)
    ctl = RuleController([AHEAD, TURN], [], task.schema, task.engine_config)
    res = run_episodes("avoid", ctl, seeds, task.sim_config)
    ev = task.evaluate([AHEAD, TURN], [], seeds)
    assert np.array_equal(ev.payoff, res.payoff)
    st = ctl.stats
    assert np.array_equal(ev.total, st.total)
    assert np.array_equal(ev.firings[:, :2], st.firings[:, :2])
    assert ev.firings.shape == (6, 2 + len(ev.new_rules))
    assert (ev.firings.sum(axis=1) <= ev.total).all()


def test_robot_task_results_do_not_depend_on_the_executor() -> None:
    seeds = np.random.SeedSequence(2).spawn(10)
    serial = RobotTask("avoid", batch_size=4).evaluate([AHEAD, TURN], [TURN], seeds)
    with make_executor(workers=2) as pool:
        par = RobotTask("avoid", batch_size=4, executor=pool).evaluate([AHEAD, TURN], [TURN], seeds)
    assert np.array_equal(serial.payoff, par.payoff)
    assert np.array_equal(serial.firings, par.firings)
    assert serial.new_rules == par.new_rules and serial.reintroduced == par.reintroduced


def test_the_seed_file_parses() -> None:
    seed = parse_file(ROOT / "rules" / "avoid.rule", RobotTask("avoid").schema)
    assert seed.rules and seed.header.task == "avoid"


def test_the_shaped_payoff_takes_standing_still_to_zero() -> None:
    seeds = np.random.SeedSequence(3).spawn(8)
    still = Rule(
        (),
        (
            Action(
                (Setting("change_in_speed", 0), Setting("change_in_angle", 0)),
            ),
        ),
    )
    spec = RobotTask("avoid", sim_config=SimConfig(distance_shaping=False))
    shaped = RobotTask("avoid", sim_config=SimConfig(distance_shaping=True))
    # design.md §4: 0.5 for surviving
    assert np.allclose(spec.evaluate([still], [], seeds).payoff, 0.5)
    assert np.allclose(shaped.evaluate([still], [], seeds).payoff, 0.0)


HELD_OUT = 200

#: The first version of rules/avoid.rule: a weak seed (held-out CR about 27, success
#: about 9%) that leaves the evolution room to show learning. The current
#: rules/avoid.rule is nearly as good as the reactive controller (docs/results.md).
WEAK_SEED = """\
species avoider
task avoid

if ((asonar_3 is [150 220])
    (asonar_4 is [150 220])
    (asonar_5 is [150 220]))
then ((change_in_speed is [5]))
strength 0.5

if ((asonar_1 is [0 100]))
then ((change_in_angle is [-10]))
strength 0.5

if ((asonar_2 is [0 100]))
then ((change_in_angle is [-10]))
strength 0.5

if ((asonar_6 is [0 100]))
then ((change_in_angle is [10]))
strength 0.5

if ((asonar_7 is [0 100]))
then ((change_in_angle is [10]))
strength 0.5

if ((asonar_4 is [0 100])
    (speed is [15 40]))
then ((change_in_angle is [10]) (change_in_speed is [-5]))
strength 0.6

if ((asonar_4 is [0 100])
    (speed is [0 10]))
then ((change_in_angle is [10]))
strength 0.6
"""


def held_out(task: RobotTask, rules: Sequence[Rule], r0: Sequence[Rule]) -> tuple[float, float]:
    """CR (SPEC payoff scale) and success rate on the held-out maps."""
    seeds = np.random.SeedSequence(20261212).spawn(HELD_OUT)
    ev = task.evaluate(rules, r0, seeds)
    assert ev.success is not None
    return float(ev.credit.mean()), float(ev.success.mean())


@pytest.mark.slow
def test_avoid_learning_is_real() -> None:
    train = RobotTask("avoid")  # the simulator's distance-shaped payoff (its default)
    spec = RobotTask("avoid", sim_config=SimConfig(distance_shaping=False))
    seed = parse(WEAK_SEED, file="weak_avoid.rule", schema=train.schema)
    z = Zeigler("avoider", seed, train, ZeiglerConfig(), np.random.SeedSequence(2026))
    first = z.step().best_cr
    for _ in range(49):
        z.step()
    best, best_ok = held_out(spec, z.best.rules, seed.rules)
    seeded, seed_ok = held_out(spec, seed.rules, seed.rules)
    rng = np.random.default_rng(0)
    sens, acts = seed_variables(seed.rules, spec.schema)
    randoms = [random_rule(spec.schema, rng, sensors=sens, actions=acts) for _ in z.best.rules]
    rand, rand_ok = held_out(spec, randoms, seed.rules)
    seeds = np.random.SeedSequence(20261212).spawn(HELD_OUT)
    reactive = run_episodes("avoid", ReactiveController(), seeds, spec.sim_config)
    react, react_ok = float(100 * reactive.payoff.mean()), float(reactive.success.mean())
    print(
        f"best-so-far {first:.1f} -> {z.best_cr:.1f}; held-out CR (success): "
        f"evolved {best:.1f} ({best_ok:.3f}) seed {seeded:.1f} ({seed_ok:.3f}) "
        f"random {rand:.1f} ({rand_ok:.3f}) reactive {react:.1f} ({react_ok:.3f})"
    )
    assert z.best_cr > first + 15
    assert best > seeded + 15 and best_ok > seed_ok + 0.05
    assert best > rand + 5 and best_ok > rand_ok + 0.05
    assert best > 0.5 * react
