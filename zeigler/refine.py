"""Rule operators that change conditions and actions (docs/design.md, "Racing: operators").

SAMUEL's specialise and generalise are the model: a rule is made to match fewer states
(a bound moved in, a condition added, a state excluded) or more (a bound moved out, a
condition dropped, a state included). Every operator is a pure function of a rule, the
schema, a ``numpy.random.Generator`` and, where it aims at one, a recorded state
(sensor name -> reading); it returns a new, valid rule that differs from the one given,
or None when it has nothing to change. Bounds stay on the sensor's domain grid.

The operators do not know which rules fired; :mod:`zeigler.proposals` applies them only
to rules that fired on the recorded problems, as the racing learner requires.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import lru_cache
from itertools import product

import numpy as np

from rulelang.ast import Action, Condition, Rule, Setting
from rulelang.schema import Schema

__all__ = [
    "add_condition",
    "change_action",
    "drop_condition",
    "exclude_state",
    "hold_memory",
    "include_state",
    "narrow",
    "sensor_values",
    "shift_bound",
    "state_rule",
    "swap_sensor",
    "widen",
]

#: Grid steps a bound moves at most in one edit.
MAX_SHIFT = 3


def sensor_values(schema: Schema, sensor: str) -> tuple[int, ...]:
    """The grid of ``sensor``'s readings in ``schema`` (a bound of a condition is one)."""
    var = schema.sensor(sensor)
    if var is None:
        raise ValueError(f"sensor {sensor!r} is not in the schema")
    return var.domain.values


def _grid_index(values: Sequence[int], v: int) -> int:
    """Index of the domain value nearest ``v`` (a reading may fall between grid values)."""
    a = np.asarray(values)
    return int(np.argmin(np.abs(a - v)))


def _with_condition(rule: Rule, k: int, c: Condition | None) -> Rule:
    conds = list(rule.conditions)
    if c is None:
        del conds[k]
    else:
        conds[k] = c
    return Rule(tuple(conds), rule.actions, rule.strength)


def _moved(
    rule: Rule, schema: Schema, rng: np.random.Generator, directions: Sequence[str]
) -> Rule | None:
    """One condition's bound moved 1..MAX_SHIFT grid steps in one of ``directions``
    (``lo-``, ``lo+``, ``hi-``, ``hi+``), the interval kept non-empty and on the grid."""
    if not rule.conditions:
        return None
    options: list[tuple[int, Condition]] = []
    for k, c in enumerate(rule.conditions):
        vals = sensor_values(schema, c.sensor)
        lo, hi = _grid_index(vals, c.lo), _grid_index(vals, c.hi)
        for d in directions:
            step = int(rng.integers(1, MAX_SHIFT + 1))
            nlo, nhi = lo, hi
            if d == "lo-":
                nlo = max(0, lo - step)
            elif d == "lo+":
                nlo = min(hi, lo + step)
            elif d == "hi-":
                nhi = max(lo, hi - step)
            else:
                nhi = min(len(vals) - 1, hi + step)
            new = Condition(c.sensor, vals[nlo], vals[nhi])
            if new != c:
                options.append((k, new))
    if not options:
        return None
    k, new = options[int(rng.integers(len(options)))]
    return _with_condition(rule, k, new)


def shift_bound(rule: Rule, schema: Schema, rng: np.random.Generator) -> Rule | None:
    """One bound of one condition moved in or out by 1..3 grid steps."""
    return _moved(rule, schema, rng, ("lo-", "lo+", "hi-", "hi+"))


def widen(rule: Rule, schema: Schema, rng: np.random.Generator) -> Rule | None:
    """Generalise: one interval made wider by 1..3 grid steps at one end."""
    return _moved(rule, schema, rng, ("lo-", "hi+"))


def narrow(rule: Rule, schema: Schema, rng: np.random.Generator) -> Rule | None:
    """Specialise: one interval made narrower by 1..3 grid steps at one end."""
    return _moved(rule, schema, rng, ("lo+", "hi-"))


def drop_condition(rule: Rule, rng: np.random.Generator) -> Rule | None:
    """Generalise: one condition removed (a rule keeps at least one)."""
    if len(rule.conditions) < 2:
        return None
    return _with_condition(rule, int(rng.integers(len(rule.conditions))), None)


def _interval_around(
    values: Sequence[int], v: int, rng: np.random.Generator, max_span: int
) -> tuple[int, int]:
    i = _grid_index(values, v)
    below, above = (int(rng.integers(0, max_span + 1)) for _ in range(2))
    return values[max(0, i - below)], values[min(len(values) - 1, i + above)]


def add_condition(
    rule: Rule,
    schema: Schema,
    state: Mapping[str, int],
    rng: np.random.Generator,
    sensors: Sequence[str],
    *,
    max_span: int = 5,
) -> Rule | None:
    """Specialise toward ``state``: a condition on a sensor of ``sensors`` the rule does
    not test, an interval of up to ``max_span`` grid steps either side of the reading."""
    free = [s for s in sensors if rule.condition_for(s) is None and s in state]
    if not free:
        return None
    s = free[int(rng.integers(len(free)))]
    lo, hi = _interval_around(sensor_values(schema, s), state[s], rng, max_span)
    return Rule((*rule.conditions, Condition(s, lo, hi)), rule.actions, rule.strength)


def exclude_state(rule: Rule, schema: Schema, state: Mapping[str, int]) -> Rule | None:
    """Specialise away from ``state``: the condition whose interval can lose the state's
    reading at least cost (the fewest grid values) is cut just short of it. None when
    the rule does not match ``state`` or every interval is that one reading."""
    best: tuple[int, int, Condition] | None = None
    for k, c in enumerate(rule.conditions):
        v = state.get(c.sensor)
        if v is None or not c.lo <= v <= c.hi:
            return None
        vals = sensor_values(schema, c.sensor)
        lo, hi = _grid_index(vals, c.lo), _grid_index(vals, c.hi)
        i = _grid_index(vals, v)
        for new_lo, new_hi in ((i + 1, hi), (lo, i - 1)):
            if new_lo <= new_hi and (new_lo, new_hi) != (lo, hi):
                lost = (hi - lo) - (new_hi - new_lo)
                if best is None or lost < best[0]:
                    best = (lost, k, Condition(c.sensor, vals[new_lo], vals[new_hi]))
    if best is None:
        return None
    return _with_condition(rule, best[1], best[2])


def include_state(rule: Rule, schema: Schema, state: Mapping[str, int]) -> Rule | None:
    """Generalise toward ``state``: every interval stretched just enough to hold the
    state's reading. None when the rule already matches it or cannot read it."""
    conds = []
    changed = False
    for c in rule.conditions:
        v = state.get(c.sensor)
        if v is None:
            return None
        vals = sensor_values(schema, c.sensor)
        g = vals[_grid_index(vals, v)]
        lo, hi = min(c.lo, g), max(c.hi, g)
        changed |= (lo, hi) != (c.lo, c.hi)
        conds.append(Condition(c.sensor, lo, hi))
    if not changed:
        return None
    return Rule(tuple(conds), rule.actions, rule.strength)


@lru_cache(maxsize=16)
def _all_actions(schema: Schema) -> tuple[Action, ...]:
    """Every action setting every control variable (the grid of their domains); made once
    per schema (proposals ask for it thousands of times a generation)."""
    names = schema.action_names
    domains = [schema.actions[k].domain.values for k in range(len(names))]
    return tuple(
        Action(tuple(Setting(n, int(v)) for n, v in zip(names, combo, strict=True)))
        for combo in product(*domains)
    )


def _effective(action: Action, schema: Schema) -> tuple[int, ...]:
    d = action.as_dict()
    return tuple(int(d.get(a, 0)) for a in schema.action_names)


def _compact(action: Action) -> Action:
    """The action without settings to 0 (no change), as a person would write it; at
    least one setting is kept."""
    kept = tuple(s for s in action.settings if s.value != 0)
    return Action(kept or action.settings[:1])


def change_action(rule: Rule, schema: Schema, rng: np.random.Generator) -> Rule | None:
    """The rule doing something else: a uniformly drawn action (every control variable
    on its grid) whose effect differs from the rule's first action."""
    if not rule.actions:
        return None
    old = _effective(rule.actions[0], schema)
    others = [a for a in _all_actions(schema) if _effective(a, schema) != old]
    if not others:
        return None
    new = _compact(others[int(rng.integers(len(others)))])
    return Rule(rule.conditions, (new,), rule.strength)


def swap_sensor(
    rule: Rule, schema: Schema, rng: np.random.Generator, sensors: Sequence[str]
) -> Rule | None:
    """One condition reads another sensor of ``sensors`` with the same domain (e.g. the
    next sonar cell), same interval."""
    options = []
    for k, c in enumerate(rule.conditions):
        dom = sensor_values(schema, c.sensor)
        for s in sensors:
            if s != c.sensor and rule.condition_for(s) is None and sensor_values(schema, s) == dom:
                options.append((k, Condition(s, c.lo, c.hi)))
    if not options:
        return None
    k, new = options[int(rng.integers(len(options)))]
    return _with_condition(rule, k, new)


def state_rule(
    state: Mapping[str, int],
    schema: Schema,
    rng: np.random.Generator,
    sensors: Sequence[str],
    *,
    max_conditions: int = 3,
    max_span: int = 5,
) -> Rule | None:
    """A new rule for ``state`` (covering, dissertation 4.2.2): 1..``max_conditions``
    conditions on ``sensors`` around its readings and a random action."""
    usable = [s for s in sensors if s in state]
    if not usable:
        return None
    k = int(rng.integers(1, min(max_conditions, len(usable)) + 1))
    chosen = [usable[int(j)] for j in rng.choice(len(usable), size=k, replace=False)]
    conds = tuple(
        Condition(s, *_interval_around(sensor_values(schema, s), state[s], rng, max_span))
        for s in chosen
    )
    actions = _all_actions(schema)
    return Rule(conds, (_compact(actions[int(rng.integers(len(actions)))]),), 0.0)


def hold_memory(
    rule: Rule, schema: Schema, state: Mapping[str, int], memory: Mapping[str, str]
) -> Rule | None:
    """A rule that keeps doing what was just done: ``rule`` with a condition that a
    memory sensor (``memory``: sensor -> the control variable it remembers, e.g.
    ``last_turn`` -> ``change_in_angle``) reads its value in ``state``, and that value
    set again. It holds a detour: the turn goes on while the rule's situation lasts.
    None when the value is 0 (nothing to hold) or not a value of the variable, the rule
    already tests the sensor, or the rule already sets that value."""
    for sensor, variable in memory.items():
        v = state.get(sensor)
        if v is None or v == 0 or rule.condition_for(sensor) is not None or not rule.actions:
            continue
        var = schema.action(variable)
        if schema.sensor(sensor) is None or var is None or v not in var.domain:
            continue
        settings = rule.actions[0].as_dict()
        if settings.get(variable) == v:
            continue
        settings[variable] = int(v)
        action = Action(tuple(Setting(n, val) for n, val in settings.items()))
        conds = (*rule.conditions, Condition(sensor, int(v), int(v)))
        return Rule(conds, (action,), rule.strength)
    return None
