"""The coevolution coordinator with the racing learner (the default model), on the toy
pursuit task: the first merge seeds the collaboration, later merges race against its
incumbent, credit flows back, and runs are reproducible and resume exactly."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rulelang.errors import ZeiglerError
from tests.zeigler.test_coevolve import PursuitStates, move_rule, spec
from zeigler.coevolve import Coevolution, CoevolutionConfig, held_out_seeds
from zeigler.config import RacingConfig, ZeiglerConfig
from zeigler.racing import Racer
from zeigler.runcheck import _coevolution
from zeigler.task import PursuitTask

#: weak species: each stands still over part of the offsets (they learn for a few
#: generations, so there are later merges)
LEFT = spec("left", [move_rule(-2, 0, 0)])
RIGHT = spec("right", [move_rule(0, 2, 0)])

CONFIG = ZeiglerConfig(
    max_population=60,
    racing=RacingConfig(
        screen_problems=30,
        confirm_problems=60,
        fresh_problems=6,
        proposals=40,
        episodes=200,
        stages=3,
        first_runs=4,
        min_changed=3,
    ),
)


def make(seed: int = 3, *, concurrent: bool = False) -> Coevolution:
    task = PursuitTask(max_step=10)
    return Coevolution(
        [LEFT, RIGHT],
        {"pursuit": task, "combined": task},
        CONFIG,
        CoevolutionConfig(merge_problems=3),
        seed,
        PursuitStates(),
        concurrent=concurrent,
    )


def test_every_instance_is_a_racer_and_the_first_merge_seeds_the_collaboration() -> None:
    co = make()
    assert all(isinstance(z, Racer) for z in co.species.values())
    rep = co.step()
    assert rep.collaboration is None and co.collaboration is not None
    assert isinstance(co.collaboration, Racer)
    assert co.provenance and all(i in co.collaboration.master for i in co.provenance)
    # the collaboration's race gets the scaled budget
    assert co.collaboration.config.racing.episodes == 8 * CONFIG.racing.episodes
    # ... and the bound on its entrants; the species race as many as their budget pays
    assert co.collaboration.config.racing.entrants == 24
    assert all(z.config.racing.entrants is None for z in co.species.values())
    rep = co.step()
    assert rep.collaboration is not None and rep.collaboration.mode == "race"
    assert all(r.steps > 0 for _, r in rep.species)


def test_the_collaboration_confirms_at_its_own_z() -> None:
    co = make()
    co.step()
    assert co.collaboration is not None
    assert co.collaboration.config.racing.accept_z == 0.5
    assert all(z.config.racing.accept_z == 2.0 for z in co.species.values())
    task = PursuitTask(max_step=10)
    species_z = Coevolution(
        [LEFT, RIGHT],
        {"pursuit": task, "combined": task},
        CONFIG,
        CoevolutionConfig(merge_problems=3, collaboration_confirm_z=None),
        3,
        PursuitStates(),
    )
    assert species_z.collaboration_config().racing.accept_z == 2.0
    # a run directory saved before the option existed confirmed at the species' z
    old = CoevolutionConfig().to_json()
    del old["collaboration_confirm_z"]
    assert CoevolutionConfig.from_json(old).collaboration_confirm_z is None
    for bad in (-1.0, True, "1"):
        with pytest.raises(ZeiglerError):
            CoevolutionConfig(collaboration_confirm_z=bad)  # type: ignore[arg-type]
    # config.json may hold null (the species' z), but not a string
    saved = dataclasses.replace(CoevolutionConfig(), collaboration_confirm_z=None).to_json()
    _coevolution(saved, "config.json", "config.coevolution")
    with pytest.raises(ZeiglerError, match="collaboration_confirm_z"):
        _coevolution({**saved, "collaboration_confirm_z": "1"}, "config.json", "c")


def test_a_later_merge_is_offered_to_the_collaborations_race() -> None:
    """A merge made after generation g (g > 1) races in the collaboration's generation g,
    which runs in step g + 1 and reports it."""
    co = make()
    seen = 0
    for _ in range(8):
        rep = co.step()
        if rep.merge is not None and rep.collaboration is not None and rep.generation > 2:
            assert rep.collaboration.race is not None
            assert "merge" in rep.collaboration.race["operators"]
            seen += 1
    assert seen


def test_runs_are_reproducible_and_resume_exactly() -> None:
    a, b = make(5), make(5)
    for _ in range(3):
        a.step()
        b.step()
    assert a.state_dict() == b.state_dict()
    saved = a.state_dict()
    task = PursuitTask(max_step=10)
    back = Coevolution.from_state_dict(
        saved,
        [LEFT, RIGHT],
        {"pursuit": task, "combined": task},
        CONFIG,
        CoevolutionConfig(merge_problems=3),
        5,
        PursuitStates(),
    )
    for _ in range(2):
        a.step()
        back.step()
    assert back.state_dict() == a.state_dict()


def test_learners_on_their_own_threads_give_the_same_run() -> None:
    a, b = make(5), make(5, concurrent=True)
    for _ in range(4):
        a.step()
        b.step()
        assert a.state_dict() == b.state_dict()


def test_an_error_on_a_learner_thread_reaches_the_caller() -> None:
    co = make(5, concurrent=True)
    co.step()
    assert co.collaboration is not None

    def broken() -> list[object]:
        raise ZeiglerError("the tracker broke")

    co.species["right"].ask = broken  # type: ignore[method-assign]
    with pytest.raises(ZeiglerError, match="the tracker broke"):
        co.step()


def test_held_out_maps_are_no_racer_problems() -> None:
    held = {tuple(s.generate_state(2)) for s in held_out_seeds(3, 50)}
    co = make(3)
    co.step()
    used = set()
    for z in co.species.values():
        assert isinstance(z, Racer)
        used |= {tuple(z.problem_seed(k).generate_state(2)) for k in range(200)}
    assert held and not held & used


def test_feedback_reaches_the_species_rules() -> None:
    co = make(4)
    for _ in range(3):
        co.step()
    fed = [e.feedback for z in co.species.values() for e in z.master]
    assert np.any(np.asarray(fed) != 0.0)
