"""Importing this module warms a worker process up: it loads everything an evaluation uses.

``zeigler.parallel`` names it as the fork server's preload: the server imports
it once, in parallel with the main process's own start-up, and every local worker is
forked from that warm server. A fresh worker then needs no imports and no loading of the
compiled kernels (numba's on-disk cache) before its first job — nor does a replacement
for a worker that died. The warm-up runs one short rule-controlled episode per task on
fixed seeds; nothing it does is kept or affects any result.
"""

from __future__ import annotations

import contextlib

import numpy as np


def warm_up() -> None:
    """Run a two-step episode of each task with a one-rule controller (loads the kernels)."""
    from robotsim.batch import run_episodes
    from robotsim.config import SimConfig
    from rulelang.ast import Action, Condition, Rule, Setting
    from zeigler.controller import RuleController
    from zeigler.robot_schema import robot_schema
    from zeigler.robot_task import default_engine_config
    from zeigler.species import SPECIES_TASKS

    sim = SimConfig().replace(max_step=2)
    schema = robot_schema(sim)
    rule = Rule((Condition("speed", 0, 5),), (Action((Setting("change_in_speed", 5),)),), 0.5)
    for task in SPECIES_TASKS:
        ctl = RuleController((rule,), (rule,), schema, default_engine_config(task, sim))
        run_episodes(task, ctl, [np.random.SeedSequence(0)], sim)


with contextlib.suppress(Exception):  # a warm-up must never stop a worker from starting
    warm_up()
