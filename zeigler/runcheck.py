"""Checks of what a run directory holds, made before any work is done with it.

``config.json`` and ``checkpoint.json`` are read back from disk, where anything
may have happened to them; every field ``zeigler evolve`` and ``zeigler show``
use is checked here for its type, its range, and its agreement with
``config.json`` (the checkpoint's generation with the plan, each species' saved
configuration, seed and rules with the run's), so that a damaged or hand-edited
run directory is an error naming the file and the field, never a traceback or a
run that computes something else (docs/usage.md, "The run directory").

A species' saved state is checked by the function :func:`state_checks` gives for
its ``format``; a learner with a state of its own adds its check there.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any, NoReturn

from rulelang.ast import Action, Condition, Rule, RuleSet, Setting
from rulelang.errors import ErrorList, SourceError, ZeiglerError, clip
from rulelang.schema import Schema
from rulelang.validate import find_errors

__all__ = [
    "MAX_EPISODES",
    "MAX_GENERATIONS",
    "MAX_POPULATION",
    "MAX_PROBLEMS",
    "MAX_SEED",
    "RunFacts",
    "StateContext",
    "check_checkpoint",
    "check_config",
    "check_restored",
    "check_species_state",
    "state_checks",
]

#: Bounds of ``zeigler evolve``'s options, and of the same fields in a run directory.
MAX_GENERATIONS = 1_000_000
MAX_POPULATION = 1_000_000
MAX_PROBLEMS = 100_000
MAX_EPISODES = 10_000_000
MAX_SEED = 2**64 - 1
#: Any other count in a configuration, and the length of a saved list.
_MAX_COUNT = 10_000_000
#: Any other number in a configuration, in absolute value.
_MAX_NUMBER = 1e9
#: Species of one run.
_MAX_SPECIES = 64
#: Cells of the simulator's obstacle grid, steps of an episode, sensors and rays.
_MAX_CELLS = 1_000_000
_MAX_STEPS = 100_000
_MAX_SENSORS = 1_000

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")
_DIGITS = re.compile(r"^[0-9]{1,40}$")


def _fail(where: str, path: str, message: str) -> NoReturn:
    raise ZeiglerError(f"{where}: {path}: {message}")


def _kind(v: object) -> str:
    return "null" if v is None else type(v).__name__


# -- value checks (``where`` is the file, ``path`` the field, for messages) ------------------


def _obj(
    v: Any, where: str, path: str, required: Iterable[str], optional: Iterable[str] = ()
) -> dict[str, Any]:
    if not isinstance(v, dict):
        _fail(where, path, f"expected an object, found {_kind(v)}")
    req = set(required)
    missing = sorted(req - set(v))
    if missing:
        _fail(where, path, "missing " + ", ".join(missing))
    extra = sorted(set(v) - req - set(optional))
    if extra:
        _fail(where, path, "unknown field(s) " + ", ".join(clip(str(k)) for k in extra[:5]))
    return v


def _list(v: Any, where: str, path: str, most: int = _MAX_COUNT) -> list[Any]:
    if not isinstance(v, list):
        _fail(where, path, f"expected a list, found {_kind(v)}")
    if len(v) > most:
        _fail(where, path, f"{len(v)} items (at most {most})")
    return v


def _fixed(v: Any, where: str, path: str, n: int, expected: str) -> list[Any]:
    """``v``, a list of exactly ``n`` items (``expected`` says what they are, for messages)."""
    t = _list(v, where, path, most=n)
    if len(t) != n:
        _fail(where, path, f"expected {expected}")
    return t


def _int(v: Any, where: str, path: str, lo: int = 0, hi: int = _MAX_COUNT) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        _fail(where, path, f"expected a whole number, found {_kind(v)}")
    if not lo <= v <= hi:
        _fail(where, path, f"{clip(str(v))} is out of range {lo}..{hi}")
    return v


def _num(v: Any, where: str, path: str, bound: float = _MAX_NUMBER) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        _fail(where, path, f"expected a number, found {_kind(v)}")
    if not math.isfinite(v) or abs(v) > bound:
        _fail(where, path, f"{clip(str(v))} is out of range -{bound:g}..{bound:g}")
    return float(v)


def _str(v: Any, where: str, path: str, choices: Sequence[str] | None = None) -> str:
    if not isinstance(v, str):
        _fail(where, path, f"expected a string, found {_kind(v)}")
    if choices is not None and v not in choices:
        _fail(where, path, f"{clip(v)!r} is not one of {', '.join(choices)}")
    return v


def _decimal(v: Any, where: str, path: str) -> int:
    """A big integer saved as a decimal string (the random generator's state, the entropy)."""
    if not isinstance(v, str) or not _DIGITS.match(v):
        _fail(where, path, "expected a decimal string of at most 40 digits")
    return int(v)


def _fields(
    d: Any, cls: type, where: str, path: str, bounds: Mapping[str, tuple[int, int]] = {}
) -> None:
    """A configuration object: the fields of dataclass ``cls``, each of its default's type
    (an int where the default is a number, a list for a tuple) and in range."""
    known = {f.name: f.default for f in fields(cls)}
    optional = {f.name for f in fields(cls) if "None" in str(f.type)}
    obj = _obj(d, where, path, (), known)
    for key, value in obj.items():
        default, at = known[key], f"{path}.{key}"
        if value is None and key in optional:
            continue  # a field of type ``X | None``: null is one of its values
        if isinstance(default, bool):
            if not isinstance(value, bool):
                _fail(where, at, f"expected true or false, found {_kind(value)}")
        elif isinstance(default, int):
            lo, hi = bounds.get(key, (-_MAX_COUNT, _MAX_COUNT))
            _int(value, where, at, lo, hi)
        elif isinstance(default, float):
            _num(value, where, at)
        elif isinstance(default, str):
            _str(value, where, at)
        elif isinstance(default, tuple):
            items = _list(value, where, at, most=len(default))
            if len(items) != len(default):
                _fail(where, at, f"expected {len(default)} numbers")
            for k, x in enumerate(items):
                _num(x, where, f"{at}[{k}]")


_ZEIGLER_BOUNDS = {
    "max_population": (1, MAX_POPULATION),
    "problem_space_size": (1, MAX_POPULATION),
    "p_best": (0, MAX_POPULATION),
    "p_random": (0, MAX_POPULATION),
    "crossover_pairs": (0, MAX_POPULATION),
    "problems": (1, MAX_PROBLEMS),
    "retest_problems": (0, MAX_PROBLEMS),
    "weeding_period": (1, _MAX_COUNT),
    "incubation": (0, _MAX_COUNT),
    "max_conditions": (0, _MAX_SENSORS),
    "max_span": (0, _MAX_COUNT),
}


_RACING_BOUNDS = {
    "screen_problems": (1, MAX_PROBLEMS),
    "confirm_problems": (1, MAX_PROBLEMS),
    "start_problems": (2, 2 * MAX_PROBLEMS),
    "fresh_problems": (0, MAX_PROBLEMS),
    "proposals": (1, _MAX_COUNT),
    "episodes": (1, MAX_EPISODES),
    "entrants": (1, _MAX_COUNT),
    "stages": (1, 64),
    "first_runs": (1, MAX_PROBLEMS),
    "finalists": (1, 1_000),
    "min_changed": (0, MAX_PROBLEMS),
    "max_rules": (1, MAX_POPULATION),
    "tabu_generations": (0, MAX_GENERATIONS),
}
#: racing fields that may be null (their default is None)
_RACING_OPTIONAL = {"start_problems": "int", "penalty": "number", "entrants": "int"}


def _racing(d: Any, where: str, path: str) -> None:
    from zeigler.config import RacingConfig

    if isinstance(d, dict):
        given = {k: v for k, v in d.items() if not (k in _RACING_OPTIONAL and v is None)}
        for key, kind in _RACING_OPTIONAL.items():
            if key in given:
                value = given.pop(key)
                if kind == "int":
                    lo, hi = _RACING_BOUNDS[key]
                    _int(value, where, f"{path}.{key}", lo, hi)
                else:
                    _num(value, where, f"{path}.{key}")
        d = given
    _fields(d, RacingConfig, where, path, _RACING_BOUNDS)


def _zeigler(d: Any, where: str, path: str) -> None:
    from zeigler.config import RETIRED_KEYS, ZeiglerConfig

    if isinstance(d, dict):
        d = {k: v for k, v in d.items() if k not in RETIRED_KEYS}
    if isinstance(d, dict) and "racing" in d:
        _racing(d["racing"], where, f"{path}.racing")
        d = {k: v for k, v in d.items() if k != "racing"}
    _fields(d, ZeiglerConfig, where, path, _ZEIGLER_BOUNDS)


def _sim(d: Any, where: str, path: str) -> None:
    from robotsim.config import SimConfig

    bounds = {
        "maxx": (1, 10**6),
        "maxy": (1, 10**6),
        "cell_size": (1, 10**6),
        "max_step": (2, _MAX_STEPS),
        "no_of_sensors": (1, _MAX_SENSORS),
        "no_of_object_sensors": (1, _MAX_SENSORS),
        "rays_per_cell": (1, _MAX_SENSORS),
    }
    _fields(d, SimConfig, where, path, bounds)
    if isinstance(d.get("cell_size"), int):
        cells = (d.get("maxx", 400) // d["cell_size"]) * (d.get("maxy", 400) // d["cell_size"])
        if cells > _MAX_CELLS:
            _fail(where, path, f"an obstacle grid of {cells} cells (at most {_MAX_CELLS})")


def _coevolution(d: Any, where: str, path: str) -> None:
    from zeigler.coevolve.config import CoevolutionConfig

    bounds = {"merge_problems": (1, MAX_PROBLEMS), "collaboration_entrants": (1, _MAX_COUNT)}
    _fields(d, CoevolutionConfig, where, path, bounds)


# -- config.json ------------------------------------------------------------------------------


def check_config(cfg: Any, where: str) -> None:
    """``config.json``'s configuration of a ``zeigler evolve`` run.

    Raises:
        ZeiglerError: naming ``where`` and the field.
    """
    from zeigler.species import COLLABORATION, SPECIES_TASKS

    c = _obj(
        cfg,
        where,
        "config",
        ("version", "species", "seed", "generations", "zeigler", "coevolution", "sim"),
    )
    names: set[str] = set()
    species = _list(c["species"], where, "config.species", most=_MAX_SPECIES)
    if not species:
        _fail(where, "config.species", "no species")
    for k, s in enumerate(species):
        at = f"config.species[{k}]"
        s = _obj(s, where, at, ("name", "task", "file", "text"))
        name = _str(s["name"], where, f"{at}.name")
        if not _NAME.match(name) or name == COLLABORATION or name in names:
            _fail(where, f"{at}.name", f"{clip(name)!r} is not a usable species name")
        names.add(name)
        _str(s["task"], where, f"{at}.task", SPECIES_TASKS)
        _str(s["file"], where, f"{at}.file")
        _str(s["text"], where, f"{at}.text")
    _int(c["seed"], where, "config.seed", 0, MAX_SEED)
    _int(c["generations"], where, "config.generations", 1, MAX_GENERATIONS)
    _zeigler(c["zeigler"], where, "config.zeigler")
    _coevolution(c["coevolution"], where, "config.coevolution")
    _sim(c["sim"], where, "config.sim")


# -- checkpoint.json --------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class RunFacts:
    """What ``config.json`` says about a run, that its checkpoint must agree with.

    Attributes:
        species: the species' names, in order.
        seeds: each species' seed rules (parsed from ``config.json``).
        seed: the run's seed.
        zeigler: the species' configuration (``ZeiglerConfig.to_json()``).
        schema: the robot's schema every saved rule must satisfy.
    """

    species: tuple[str, ...]
    seeds: Mapping[str, tuple[Rule, ...]]
    seed: int
    zeigler: Mapping[str, Any]
    schema: Schema


@dataclass(frozen=True, slots=True)
class StateContext:
    """What one saved species state must agree with.

    Attributes:
        where: the file, for messages; ``path`` the state's place in it.
        name: the instance's name.
        generations: the generation counts it may be at.
        seed: the run's seed (every instance's entropy).
        config: its configuration (``ZeiglerConfig.to_json()``), or None when only the
            restored instance can tell (the collaboration's; :func:`check_restored`).
        seed_rules: its seed rules, or None when they are not the run's (the collaboration).
        schema: the schema its rules must satisfy.
    """

    where: str
    path: str
    name: str
    generations: tuple[int, ...]
    seed: int
    config: Mapping[str, Any] | None
    seed_rules: tuple[Rule, ...] | None
    schema: Schema


def check_checkpoint(ck: Any, run: RunFacts, where: str) -> None:
    """``checkpoint.json`` of a ``zeigler evolve`` run (its version already checked).

    Raises:
        ZeiglerError: naming ``where`` and the field.
    """
    d = _obj(
        ck,
        where,
        "checkpoint",
        ("version", "coevolution", "history_lines"),
        ("planned_generations",),
    )
    planned = _int(
        d.get("planned_generations", 1), where, "planned_generations", 1, MAX_GENERATIONS
    )
    co = _obj(
        d["coevolution"],
        where,
        "coevolution",
        ("generation", "species", "collaboration", "provenance", "last_merge"),
    )
    g = _int(co["generation"], where, "coevolution.generation", 0, planned)
    _learner_states(co, g, run, where)
    _provenance(co["provenance"], set(run.species), where)
    if co["last_merge"] is not None:
        _last_merge(co["last_merge"], where)
    _history_lines(d["history_lines"], g, run, where)


def _learner_states(co: dict[str, Any], g: int, run: RunFacts, where: str) -> None:
    """Every species' saved state at generation ``g``, and the collaboration's, one behind
    or level."""
    from zeigler.species import COLLABORATION

    saved = _obj(co["species"], where, "coevolution.species", run.species)
    for name in run.species:
        check_species_state(
            saved[name],
            StateContext(
                where,
                f"coevolution.species.{name}",
                name,
                (g,),
                run.seed,
                run.zeigler,
                run.seeds.get(name),
                run.schema,
            ),
        )
    collab = co["collaboration"]
    if collab is None:
        return
    if len(run.species) < 2 or g == 0:
        _fail(where, "coevolution.collaboration", "a collaboration the run cannot have")
    check_species_state(
        collab,
        StateContext(
            where,
            "coevolution.collaboration",
            COLLABORATION,
            (g - 1, g),
            run.seed,
            None,
            None,
            run.schema,
        ),
    )


def _provenance(v: Any, known: set[str], where: str) -> None:
    """``[rule id, [[species, rule id], ...]]`` pairs naming the run's species."""
    for k, item in enumerate(_list(v, where, "coevolution.provenance")):
        at = f"coevolution.provenance[{k}]"
        pair = _fixed(item, where, at, 2, "[rule id, sources]")
        _int(pair[0], where, f"{at}[0]")
        for j, src in enumerate(_list(pair[1], where, f"{at}[1]", most=_MAX_SPECIES * 1000)):
            s = _list(src, where, f"{at}[1][{j}]", most=2)
            if len(s) != 2 or s[0] not in known:
                _fail(where, f"{at}[1][{j}]", "expected [a species of the run, rule id]")
            _int(s[1], where, f"{at}[1][{j}][1]", -1)


def _last_merge(v: Any, where: str) -> None:
    """The saved :class:`zeigler.coevolve.reports.MergeReport`."""
    at = "coevolution.last_merge"
    m = _obj(v, where, at, ("rules", "states", "silent", "kinds", "injected"), ("steps",))
    for key in ("rules", "states", "silent", "injected"):
        _int(m[key], where, f"{at}.{key}")
    if "steps" in m:
        _int(m["steps"], where, f"{at}.steps", 0, 2**62)
    for j, kind in enumerate(_list(m["kinds"], where, f"{at}.kinds", 100)):
        pair = _fixed(kind, where, f"{at}.kinds[{j}]", 2, "[kind, count]")
        _str(pair[0], where, f"{at}.kinds[{j}][0]")
        _int(pair[1], where, f"{at}.kinds[{j}][1]")


def _history_lines(v: Any, g: int, run: RunFacts, where: str) -> None:
    """At most a line per instance and generation, in generation order, of the run's
    instances."""
    from zeigler.species import COLLABORATION

    names = set(run.species) | ({COLLABORATION} if len(run.species) > 1 else set())
    lines = _list(v, where, "history_lines", most=(len(names) + 1) * (g + 1))
    last = 0
    for k, line in enumerate(lines):
        at = f"history_lines[{k}]"
        if not isinstance(line, dict):
            _fail(where, at, f"expected an object, found {_kind(line)}")
        gen = _int(line.get("generation"), where, f"{at}.generation", max(last, 1), max(g, 1))
        last = gen
        if line.get("species") not in names:
            _fail(where, f"{at}.species", "not a species of the run")


# -- one species' saved state -----------------------------------------------------------------


def _rule(v: Any, where: str, path: str) -> Rule:
    d = _obj(v, where, path, ("if", "then", "strength"))
    conditions = []
    for k, c in enumerate(_list(d["if"], where, f"{path}.if", most=_MAX_SENSORS)):
        t = _fixed(c, where, f"{path}.if[{k}]", 3, "[sensor, low, high]")
        conditions.append(
            Condition(
                _str(t[0], where, f"{path}.if[{k}][0]"),
                _int(t[1], where, f"{path}.if[{k}][1]", -_MAX_COUNT),
                _int(t[2], where, f"{path}.if[{k}][2]", -_MAX_COUNT),
            )
        )
    actions = []
    for j, a in enumerate(_list(d["then"], where, f"{path}.then", most=_MAX_SENSORS)):
        settings = []
        for k, s in enumerate(_list(a, where, f"{path}.then[{j}]", most=_MAX_SENSORS)):
            t = _fixed(s, where, f"{path}.then[{j}][{k}]", 2, "[variable, value]")
            settings.append(
                Setting(
                    _str(t[0], where, f"{path}.then[{j}][{k}][0]"),
                    _int(t[1], where, f"{path}.then[{j}][{k}][1]", -_MAX_COUNT),
                )
            )
        actions.append(Action(tuple(settings)))
    return Rule(tuple(conditions), tuple(actions), _num(d["strength"], where, f"{path}.strength"))


def _rules_valid(rules: Sequence[Rule], schema: Schema, where: str, path: str) -> None:
    """Saved rules hold only the schema's names and values (the engine assumes it)."""
    try:
        errors: Sequence[SourceError] = find_errors(RuleSet(tuple(rules)), schema)
    except ErrorList as e:  # pragma: no cover - find_errors returns its errors
        errors = e.errors
    if errors:
        _fail(where, path, f"{len(errors)} invalid rule(s): {errors[0].message}")


def _common_state(d: dict[str, Any], ctx: StateContext) -> tuple[int, int, list[Rule]]:
    """The fields both learners save alike: name, configuration, seeds and generator,
    generation, seed rules, master set and history. Returns the generation, the master
    set's next id and every rule read (to be checked against the schema)."""
    from zeigler.config import ZeiglerConfig

    w, p = ctx.where, ctx.path
    if d["name"] != ctx.name:
        _fail(w, f"{p}.name", f"{clip(str(d['name']))!r}, not {ctx.name!r}")
    _zeigler(d["config"], w, f"{p}.config")
    try:
        mine = ZeiglerConfig.from_json(d["config"]).to_json()
    except ZeiglerError as bad:
        _fail(w, f"{p}.config", bad.message)
    if ctx.config is not None and mine != dict(ctx.config):
        differ = sorted(k for k in mine if mine[k] != ctx.config.get(k))
        shown = ", ".join(f"{k} = {clip(str(mine[k]))}" for k in differ[:3])
        _fail(w, f"{p}.config", f"does not agree with config.json ({shown})")
    if _decimal(d["entropy"], w, f"{p}.entropy") != ctx.seed:
        _fail(w, f"{p}.entropy", f"does not agree with the run's seed {ctx.seed}")
    for k, key in enumerate(_list(d["spawn_key"], w, f"{p}.spawn_key", most=8)):
        _int(key, w, f"{p}.spawn_key[{k}]", 0, 2**32 - 1)
    rng = _obj(d["rng"], w, f"{p}.rng", ("bit_generator", "state", "inc", "has_uint32", "uinteger"))
    _str(rng["bit_generator"], w, f"{p}.rng.bit_generator", ("PCG64",))
    for key in ("state", "inc"):
        if _decimal(rng[key], w, f"{p}.rng.{key}") >= 2**128:
            _fail(w, f"{p}.rng.{key}", "out of range (a 128-bit number)")
    _int(rng["has_uint32"], w, f"{p}.rng.has_uint32", 0, 1)
    _int(rng["uinteger"], w, f"{p}.rng.uinteger", 0, 2**32 - 1)
    gen = _int(d["generation"], w, f"{p}.generation", 0, MAX_GENERATIONS)
    if gen not in ctx.generations:
        expected = " or ".join(str(x) for x in ctx.generations)
        _fail(w, f"{p}.generation", f"{gen}, not the run's {expected}")
    rules: list[Rule] = []
    seed = _obj(d["seed"], w, f"{p}.seed", ("rules",), ("species", "task", "sensors", "actions"))
    seed_rules = [
        _rule(r, w, f"{p}.seed.rules[{k}]")
        for k, r in enumerate(_list(seed["rules"], w, f"{p}.seed.rules"))
    ]
    if seed.get("sensors") or seed.get("actions"):
        _fail(w, f"{p}.seed", "declares sensors or actions; a run's rules use the robot's")
    if ctx.seed_rules is not None and tuple(seed_rules) != tuple(ctx.seed_rules):
        _fail(w, f"{p}.seed", "does not agree with the species' seed file in config.json")
    rules += seed_rules
    master = _obj(d["master"], w, f"{p}.master", ("next_id", "rules"))
    next_id = _int(master["next_id"], w, f"{p}.master.next_id")
    for k, item in enumerate(_list(master["rules"], w, f"{p}.master.rules", MAX_POPULATION)):
        at = f"{p}.master.rules[{k}]"
        e = _obj(
            item,
            w,
            at,
            ("id", "rule", "created", "credit", "selected", "fired", "origin"),
            ("use", "feedback"),
        )
        _int(e["id"], w, f"{at}.id", 0, next_id - 1)
        rules.append(_rule(e["rule"], w, f"{at}.rule"))
        _int(e["created"], w, f"{at}.created", 0, MAX_GENERATIONS)
        for key in ("credit", "use", "feedback"):
            if key in e:
                _num(e[key], w, f"{at}.{key}", math.inf)
        _int(e["selected"], w, f"{at}.selected")
        _int(e["fired"], w, f"{at}.fired", 0, 2**62)
        _str(e["origin"], w, f"{at}.origin")
    for k, h in enumerate(_list(d["history"], w, f"{p}.history", MAX_GENERATIONS)):
        at = f"{p}.history[{k}]"
        h = _obj(h, w, at, ("generation", "cr", "retest_cr", "rules"), ("rule_ids",))
        _int(h["generation"], w, f"{at}.generation", 0, gen)
        _num(h["cr"], w, f"{at}.cr", math.inf)
        _num(h["retest_cr"], w, f"{at}.retest_cr", math.inf)
        for j, r in enumerate(_list(h["rules"], w, f"{at}.rules")):
            rules.append(_rule(r, w, f"{at}.rules[{j}]"))
        for j, i in enumerate(_list(h.get("rule_ids", []), w, f"{at}.rule_ids")):
            _int(i, w, f"{at}.rule_ids[{j}]", -1, next_id)
    if d["best_cr"] is not None:
        _num(d["best_cr"], w, f"{p}.best_cr", math.inf)
    return gen, next_id, rules


_COMMON = (
    "format",
    "name",
    "config",
    "seed",
    "entropy",
    "spawn_key",
    "rng",
    "generation",
    "master",
    "history",
    "best_cr",
)


def _check_zeigler_state(state: dict[str, Any], ctx: StateContext) -> None:
    """The saved state of :class:`zeigler.evolve.Zeigler` (``Zeigler.state_dict``)."""
    w, p = ctx.where, ctx.path
    d = _obj(state, w, p, (*_COMMON, "mode", "best_ids", "best_sum", "best_n", "space_ids"))
    _, next_id, rules = _common_state(d, ctx)
    _str(d["mode"], w, f"{p}.mode", ("best", "experimental"))
    for key in ("best_ids", "space_ids"):
        for k, i in enumerate(_list(d[key], w, f"{p}.{key}", MAX_POPULATION)):
            _int(i, w, f"{p}.{key}[{k}]", 0, max(next_id - 1, 0))
    _num(d["best_sum"], w, f"{p}.best_sum", math.inf)
    _int(d["best_n"], w, f"{p}.best_n")
    _rules_valid(rules, ctx.schema, w, p)


_HEX = re.compile(r"^[0-9a-f]{1,64}$")


def _check_racer_state(state: dict[str, Any], ctx: StateContext) -> None:
    """The saved state of :class:`zeigler.racing.Racer` (``Racer.state_dict``): besides the
    common fields, its incumbent (rules and their master ids), its pools (problem
    numbers below ``next_problem``, within the pools' sizes), the offered rule sets, the
    repairs waiting for the next race, the rejected edits and the robot-steps so far."""
    from zeigler.config import ZeiglerConfig

    w, p = ctx.where, ctx.path
    keys = (*_COMMON, "rules", "rule_ids", "screen", "confirm", "next_problem", "offers")
    d = _obj(state, w, p, (*keys, "tabu", "steps"), ("repairs",))
    gen, next_id, rules = _common_state(d, ctx)
    rc = ZeiglerConfig.from_json(d["config"]).racing
    incumbent = [
        _rule(r, w, f"{p}.rules[{k}]")
        for k, r in enumerate(_list(d["rules"], w, f"{p}.rules", MAX_POPULATION))
    ]
    ids = _list(d["rule_ids"], w, f"{p}.rule_ids", MAX_POPULATION)
    if len(ids) != len(incumbent):
        _fail(w, f"{p}.rule_ids", f"{len(ids)} ids for {len(incumbent)} rules")
    for k, i in enumerate(ids):
        _int(i, w, f"{p}.rule_ids[{k}]", 0, max(next_id - 1, 0))
    rules += incumbent
    nxt = _int(d["next_problem"], w, f"{p}.next_problem", 0, 2**62)
    seen: set[int] = set()
    for key, most in (("screen", rc.screen_problems), ("confirm", rc.confirm_problems)):
        extra = rc.fresh_problems if key == "confirm" else 0
        for k, i in enumerate(_list(d[key], w, f"{p}.{key}", most + extra)):
            _int(i, w, f"{p}.{key}[{k}]", 0, max(nxt - 1, 0))
            if i in seen:
                _fail(w, f"{p}.{key}[{k}]", f"problem {i} is in a pool twice")
            seen.add(i)
    for k, o in enumerate(_list(d["offers"], w, f"{p}.offers", 64)):
        o = _obj(o, w, f"{p}.offers[{k}]", ("label", "rules"))
        _str(o["label"], w, f"{p}.offers[{k}].label")
        for j, r in enumerate(_list(o["rules"], w, f"{p}.offers[{k}].rules", MAX_POPULATION)):
            rules.append(_rule(r, w, f"{p}.offers[{k}].rules[{j}]"))
    for k, o in enumerate(_list(d.get("repairs", []), w, f"{p}.repairs", 64)):
        o = _obj(o, w, f"{p}.repairs[{k}]", ("at", "rule"))
        _int(o["at"], w, f"{p}.repairs[{k}].at", 0, rc.max_rules)
        rules.append(_rule(o["rule"], w, f"{p}.repairs[{k}].rule"))
    for k, t in enumerate(_list(d["tabu"], w, f"{p}.tabu")):
        t = _list(t, w, f"{p}.tabu[{k}]", 2)
        if len(t) != 2 or not isinstance(t[0], str) or not _HEX.match(t[0]):
            _fail(w, f"{p}.tabu[{k}]", "expected [digest, generation]")
        _int(t[1], w, f"{p}.tabu[{k}][1]", 0, gen)
    _int(d["steps"], w, f"{p}.steps", 0, 2**62)
    _rules_valid(rules, ctx.schema, w, p)


@functools.cache
def state_checks() -> dict[str, Callable[[dict[str, Any], StateContext], None]]:
    """The check of each saved species state format (its ``format`` field); a learner
    with a state of its own adds its check here."""
    from zeigler.evolve import STATE_FORMAT
    from zeigler.racing import STATE_FORMAT as RACER_FORMAT

    return {STATE_FORMAT: _check_zeigler_state, RACER_FORMAT: _check_racer_state}


def check_species_state(state: Any, ctx: StateContext) -> None:
    """One saved species state, by the check of its format (:func:`state_checks`).

    Raises:
        ZeiglerError: naming ``ctx.where`` and the field.
    """
    if not isinstance(state, dict):
        _fail(ctx.where, ctx.path, f"expected an object, found {_kind(state)}")
    checks = state_checks()
    fmt = state.get("format")
    check = checks.get(fmt) if isinstance(fmt, str) else None
    if check is None:
        _fail(
            ctx.where,
            f"{ctx.path}.format",
            f"{clip(str(fmt))!r} is not a saved state this version reads "
            f"({', '.join(sorted(checks))})",
        )
    check(state, ctx)


def check_restored(co: Any, where: str) -> None:
    """The restored coevolution's instances run with the configurations the run gives them
    (the collaboration's is derived from the species', ``Coevolution.collaboration_config``).

    Raises:
        ZeiglerError: naming ``where`` and the instance.
    """
    for name, z in co.species.items():
        if getattr(z, "config", co.config) != co.config:
            _fail(where, f"coevolution.species.{name}.config", "does not agree with config.json")
    c = co.collaboration
    if c is not None and getattr(c, "config", None) != co.collaboration_config():
        _fail(
            where,
            "coevolution.collaboration.config",
            "does not agree with config.json (the species' configuration, scaled)",
        )
