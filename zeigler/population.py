"""The first population: the seed rules plus random rules up to MAX_POPULATION (design.md §5).

Random rules draw their conditions from the sensors the seed rules mention
(all sensors when the seed mentions none), so a species seeded for avoidance
explores sonar conditions rather than object sensors; each condition is an
interval between two uniformly drawn domain values, and the action sets the
control variables the seed uses to uniform domain values.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rulelang.ast import Action, Condition, Rule, Setting
from rulelang.schema import Schema

__all__ = ["initial_population", "random_rule", "seed_variables"]


def seed_variables(seed: Sequence[Rule], schema: Schema) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Sensors and action variables mentioned by ``seed``, in schema order (all if none)."""
    sens = {c.sensor for r in seed for c in r.conditions}
    acts = {s.variable for r in seed for a in r.actions for s in a.settings}
    sensors = tuple(n for n in schema.sensor_names if n in sens) or schema.sensor_names
    actions = tuple(n for n in schema.action_names if n in acts) or schema.action_names
    return sensors, actions


def random_rule(
    schema: Schema,
    rng: np.random.Generator,
    *,
    sensors: Sequence[str] | None = None,
    actions: Sequence[str] | None = None,
    max_conditions: int = 3,
    max_span: int = 0,
) -> Rule:
    """A random rule with 1..max_conditions interval conditions and one action, strength 0.

    An interval runs between two uniformly drawn domain values, or, with
    ``max_span`` > 0, from a uniform value over at most ``max_span`` further values.
    """
    pool = list(sensors if sensors is not None else schema.sensor_names)
    names = list(actions if actions is not None else schema.action_names)
    k = int(rng.integers(1, min(max_conditions, len(pool)) + 1)) if pool and max_conditions else 0
    chosen = sorted(int(x) for x in rng.choice(len(pool), size=k, replace=False)) if k else []
    conditions = []
    for j in chosen:
        var = schema.sensor(pool[j])
        if var is None:
            raise ValueError(f"sensor {pool[j]!r} is not in the schema")
        values = var.domain.values
        if max_span > 0:
            a = int(rng.integers(len(values)))
            b = min(a + int(rng.integers(max_span + 1)), len(values) - 1)
        else:
            a, b = sorted(int(x) for x in rng.integers(len(values), size=2))
        conditions.append(Condition(var.name, values[a], values[b]))
    settings = []
    for n in names:
        var = schema.action(n)
        if var is None:
            raise ValueError(f"action {n!r} is not in the schema")
        values = var.domain.values
        settings.append(Setting(var.name, values[int(rng.integers(len(values)))]))
    return Rule(tuple(conditions), (Action(tuple(settings)),), 0.0)


def initial_population(
    seed: Sequence[Rule],
    schema: Schema,
    max_population: int,
    rng: np.random.Generator,
    *,
    max_conditions: int = 3,
    max_span: int = 0,
) -> list[Rule]:
    """Seed rules first, then random rules until there are ``max_population`` (design.md §5)."""
    sensors, actions = seed_variables(seed, schema)
    out = list(seed)
    while len(out) < max_population:
        rule = random_rule(
            schema,
            rng,
            sensors=sensors,
            actions=actions,
            max_conditions=max_conditions,
            max_span=max_span,
        )
        out.append(rule)
    return out
