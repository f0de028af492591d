"""CMA-ES baselines for the combined task: a small neural policy learned from scratch, and
the reactive controller's thresholds tuned, judged on ``zeigler run``'s held-out maps.

Usage::

    .venv/bin/python experiments/cma_baselines.py neural --budget 20000000 --seed 1 --json a.json
    .venv/bin/python experiments/cma_baselines.py reactive --budget 20000000 --seed 1 --json b.json
    .venv/bin/python experiments/cma_baselines.py collect a.json b.json ... \\
        --out experiments/results/cma_baselines.json

Both learners are outside baselines for the rule learner: same task (``combined``), same
simulator (``SimConfig()``), same observations and actions, same held-out maps. Both are
pycma's ``CMAEvolutionStrategy`` driven by ask/tell:

- ``neural``: a 23-input, one-hidden-layer tanh network (:class:`NeuralPolicy`) whose
  weights start at zero (:func:`policy_inputs` says what the inputs are);
- ``reactive``: the thirteen integer thresholds of
  :class:`robotsim.controllers.ReactiveController`, starting from its defaults, searched
  in a scaled space and rounded to valid values (:data:`REACTIVE_SPACE`).

Training. Every generation, all ``popsize`` candidates run on the same
``maps_per_candidate`` fresh combined-task maps (one batch, candidate k on consecutive
rows); a candidate's fitness is its mean payoff on them (CMA-ES minimises minus it). The
maps of generation g are the g-th ``maps_per_candidate`` children of one
``SeedSequence(seed, spawn_key=(TRAIN_KEY, 1))``; CMA's normal draws come from
``SeedSequence(seed, spawn_key=(TRAIN_KEY, 0))``, so a run is a function of its seed. The
spawn key differs from every key ``zeigler`` uses, so no training map is ever a held-out one.

Budget. The cost of a run is its robot-steps: every step of every training episode (one
per episode the simulator steps, as ``bench/sim.py`` and ``bench/evolve.py`` count them;
held-out episodes are not counted). Training stops at the first generation that reaches
``budget``.

Held-out evaluation. At each checkpoint (the first generation at which the robot-steps
reach it) the current solution runs on ``zeigler.coevolve.held_out_seeds(maps_seed, maps)``
— the maps of ``zeigler run --task combined --maps 1000 --seed 5`` by default. The solution
judged is CMA-ES's distribution mean (``es.mean``, pycma's ``xfavorite``), not the best
candidate evaluated: each candidate's fitness is a 25-map estimate on maps that change every
generation, so the best of them is mostly the luckiest (maps easy for the whole generation,
or a candidate whose few maps happened to suit it), while the mean averages the selected
candidates over many generations and is what CMA-ES itself proposes as its estimate of the
optimum under noise. A checkpoint holds the success rate, its 95% Wilson interval, the mean
payoff and the per-map outcomes (0/1, in the order of the held-out seeds, for paired
comparisons with other controllers on the same maps), with the last generation's mean
training fitness, CMA-ES's step size, and the wall seconds so far (with and without the
held-out evaluations).

Cost. A 20M-robot-step run takes about 1 min (neural) and 4-6 min (reactive: 16
controllers' numpy code a simulator step) on the project's shared two-core machine.
``experiments/results/cma_baselines.json`` holds three seeds of each learner to 20M
(``collect`` of their ``--json`` files).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from robotsim.batch import run_episodes
from robotsim.config import SimConfig
from robotsim.controllers import BatchController, GroupedController, ReactiveController
from robotsim.observation import observation_layout
from robotsim.streams import EpisodeStreams
from zeigler.coevolve import held_out_seeds
from zeigler.heldout import wilson_interval

TASK = "combined"
#: Spawn key of this benchmark's seeds (zeigler uses 0, 1, 2 and 9).
TRAIN_KEY = 20
#: Default checkpoints, in robot-steps (0: the starting point, before any training).
CHECKPOINTS = (0, 500_000, 1_000_000, 2_000_000, 5_000_000, 10_000_000, 20_000_000)

# ----------------------------------------------------------------------------- neural policy

#: Inputs of the neural policy, in order (see :func:`policy_inputs`).
INPUT_NAMES: tuple[str, ...] = (
    "speed",
    *(f"asonar_{i}" for i in range(1, 8)),
    *(f"seen_{i}" for i in range(1, 4)),
    *(f"o_dist_{i}" for i in range(1, 4)),
    "last_turn",
    "time",
    *(f"prev_seen_{i}" for i in range(1, 4)),
    *(f"prev_o_dist_{i}" for i in range(1, 4)),
    "bias",
)
N_INPUTS = len(INPUT_NAMES)
#: Where the current step's object features lie in the input vector.
_OBJECT_INPUTS = slice(INPUT_NAMES.index("seen_1"), INPUT_NAMES.index("last_turn"))
#: A tanh output above this is +1 (one action step up), below minus this -1, else 0.
ACTION_THRESHOLD = 1.0 / 3.0


def object_features(obs: np.ndarray, config: SimConfig) -> np.ndarray:
    """``(B, 6)``: the object sensors' seen flags (1.0 when ``o_s_i < NO_OBSTACLE``), then
    their distances / NO_OBSTACLE (1.0 when not seen)."""
    o = obs[:, observation_layout(config).objects].astype(np.float64)
    return np.concatenate([(o < config.no_obstacle).astype(np.float64), o / config.no_obstacle], 1)


def policy_inputs(obs: np.ndarray, prev: np.ndarray, config: SimConfig) -> np.ndarray:
    """The ``(B, 23)`` input vector of :class:`NeuralPolicy` (order: :data:`INPUT_NAMES`).

    speed / MAX_SPEED (40), the 7 sonar cells / NO_OBSTACLE (220), the 3 object sensors'
    seen flags and distances (:func:`object_features`), last_turn / MAX_ANGLE_CHANGE (10),
    time / MAX_STEP (100), the previous step's 6 object features (``prev``), and 1.0.
    Inputs so scaled lie in [-1, 1], the range where a tanh unit with weights near 1 is
    neither flat nor saturated.
    """
    c, at = config, observation_layout(config)
    b = obs.shape[0]
    return np.concatenate(
        [
            obs[:, at.speed : at.speed + 1] / c.max_speed,
            obs[:, at.sonar] / c.no_obstacle,
            object_features(obs, c),
            obs[:, at.last_turn : at.last_turn + 1] / c.max_angle_change,
            obs[:, at.time : at.time + 1] / c.max_step,
            prev,
            np.ones((b, 1)),
        ],
        axis=1,
    )


def action_steps(out: np.ndarray) -> np.ndarray:
    """Network outputs in (-1, 1) → {-1, 0, +1}: -1 below -1/3, +1 above 1/3, 0 between."""
    return (out > ACTION_THRESHOLD).astype(np.int64) - (out < -ACTION_THRESHOLD)


def n_weights(hidden: int) -> int:
    """Parameters of a policy with ``hidden`` units: 23 weights a hidden unit (its bias is
    the bias input's), ``hidden`` + 1 an output (the last one its bias)."""
    return N_INPUTS * hidden + 2 * (hidden + 1)


class NeuralPolicy:
    """K tanh networks, 23 → ``hidden`` → 2, each driving an equal block of rows.

    ``weights`` is ``(K, n_weights(hidden))`` (or one vector, K = 1): row k is network
    k's hidden-layer matrix ``(hidden, 23)`` row-major, then its output matrix
    ``(2, hidden + 1)``. With B episodes, network k drives rows ``k*B/K … (k+1)*B/K - 1``.
    Output 0 is ``change_in_speed``, output 1 ``change_in_angle``, each mapped by
    :func:`action_steps` and multiplied by the action's step (5, 10). The previous step's
    object features are kept per episode; :meth:`reset` clears them to "nothing seen"
    (flags 0, distances 1.0), which is also what the first step sees.
    """

    def __init__(self, weights: np.ndarray, hidden: int, config: SimConfig) -> None:
        if (config.no_of_sensors, config.no_of_object_sensors) != (7, 3):
            raise ValueError("the policy's 23 inputs are for 7 sonar cells and 3 object sensors")
        w = np.atleast_2d(np.asarray(weights, dtype=np.float64))
        if w.shape[1] != n_weights(hidden):
            raise ValueError(f"{w.shape[1]} weights, expected {n_weights(hidden)}")
        k = w.shape[0]
        self.config = config
        self.hidden = hidden
        self.w1 = w[:, : N_INPUTS * hidden].reshape(k, hidden, N_INPUTS)
        self.w2 = w[:, N_INPUTS * hidden :].reshape(k, 2, hidden + 1)
        self.steps = np.array([config.change_in_speed, config.max_angle_change], dtype=np.int64)
        self._prev = np.zeros((0, 6))

    def reset(self, streams: EpisodeStreams) -> None:
        """Start ``len(streams)`` episodes (a multiple of K) with no object seen before."""
        b, k = len(streams), self.w1.shape[0]
        if b % k:
            raise ValueError(f"{b} episodes do not split into {k} equal blocks")
        self._prev = np.zeros((b, 6))
        self._prev[:, 3:] = 1.0

    def act(self, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        """``(B, 2)`` actions; the active rows' object features become the next "previous"."""
        k = self.w1.shape[0]
        x = policy_inputs(obs, self._prev, self.config)
        self._prev[active] = x[active, _OBJECT_INPUTS]
        xs = x.reshape(k, -1, N_INPUTS)
        h = np.tanh(xs @ self.w1.transpose(0, 2, 1))
        out = np.tanh(h @ self.w2[:, :, :-1].transpose(0, 2, 1) + self.w2[:, None, :, -1])
        out = out.reshape(-1, 2)
        return action_steps(out) * self.steps


# ----------------------------------------------------------------------------- reactive space


@dataclass(frozen=True, slots=True)
class Threshold:
    """One searched attribute of :class:`ReactiveController`.

    Attributes:
        name: the attribute.
        scale: world units per unit of the search space (a step of 1 there moves a
            distance by 10, a speed by one grid step).
        speed: a speed: on the 0..MAX_SPEED grid of CHANGE_IN_SPEED; else a distance ≥ 0.
    """

    name: str
    scale: float
    speed: bool = False


#: The searched attributes. Distances have scale 10 (the sonar's STEP_OF_RANGE: a change of
#: one sonar reading), speeds scale 5 so that their search coordinates are integers
#: (pycma's ``integer_variables``, which keeps their step size from collapsing onto one
#: plateau of the rounding).
REACTIVE_SPACE: tuple[Threshold, ...] = (
    Threshold("avoid_distance", 10.0),
    Threshold("side_distance", 10.0),
    Threshold("track_avoid_distance", 10.0),
    Threshold("track_stop_distance", 10.0),
    Threshold("track_margin", 10.0),
    Threshold("stop_distance", 10.0),
    Threshold("slow_distance", 10.0),
    Threshold("caution_distance", 10.0),
    Threshold("cruise_speed", 5.0, speed=True),
    Threshold("follow_near", 10.0),
    Threshold("follow_far", 10.0),
    Threshold("chase_speed", 5.0, speed=True),
    Threshold("match_speed", 5.0, speed=True),
)


def encode_thresholds(values: Mapping[str, int]) -> np.ndarray:
    """The search-space point of a set of thresholds."""
    return np.array([values[t.name] / t.scale for t in REACTIVE_SPACE])


def decode_thresholds(x: np.ndarray | Sequence[float], config: SimConfig) -> dict[str, int]:
    """The valid thresholds nearest a search-space point: distances rounded to integers and
    clipped at 0, speeds rounded to the CHANGE_IN_SPEED grid and clipped to 0..MAX_SPEED."""
    out: dict[str, int] = {}
    for t, v in zip(REACTIVE_SPACE, x, strict=True):
        if t.speed:
            step = config.change_in_speed
            out[t.name] = int(np.clip(round(v * t.scale / step) * step, 0, config.max_speed))
        else:
            out[t.name] = max(0, round(v * t.scale))
    return out


def default_thresholds(config: SimConfig) -> dict[str, int]:
    """:class:`ReactiveController`'s default thresholds."""
    r = ReactiveController(config)
    return {t.name: int(getattr(r, t.name)) for t in REACTIVE_SPACE}


# ----------------------------------------------------------------------------- learners


@dataclass(frozen=True, slots=True)
class Settings:
    """One run's parameters.

    Attributes:
        learner: a key of :data:`LEARNERS`.
        seed: the run's seed (training maps and CMA-ES's draws).
        budget: training robot-steps.
        checkpoints: robot-steps at which the mean is judged on the held-out maps (the
            budget always is one; larger ones are dropped).
        popsize: CMA-ES's population size (candidates a generation).
        maps_per_candidate: training maps a generation (every candidate runs on all).
        hidden: hidden units of the neural policy.
        sigma0: CMA-ES's initial step size (``None``: the learner's ``sigma0``).
        min_std: CMA-ES's floor on every coordinate's sampling spread (pycma's ``minstd``;
            ``None``: the learner's ``min_std``; 0: none).
        maps, maps_seed: the held-out maps, ``held_out_seeds(maps_seed, maps)``.
    """

    learner: str
    seed: int = 1
    budget: int = 20_000_000
    checkpoints: tuple[int, ...] = CHECKPOINTS
    popsize: int = 16
    maps_per_candidate: int = 25
    hidden: int = 12
    sigma0: float | None = None
    min_std: float | None = None
    maps: int = 1000
    maps_seed: int = 5


class NeuralLearner:
    """CMA-ES on the weights of a :class:`NeuralPolicy`, from all-zero weights.

    ``sigma0`` 0.5: with the inputs in [-1, 1], a hidden unit's summed input then has a
    spread of about 1 at the start (neither flat nor saturated).

    ``min_std`` 0.1: a floor on every weight's sampling spread. Without it the step size
    collapses under the noise of a 25-map fitness (0.5 → 0.01-0.04 by 20M robot-steps) and
    held-out success stalls after about 5M: at 20M, 55.6% on average over seeds 1-5
    without the floor, 62.0% with it (a gain of -1.6 to +16 points, seed by seed; on
    ``held_out_seeds(6, 500)``, maps apart from the reported ones). A floor of 0.2 gave
    64.7% on seeds 1-3 (0.1: 64.5%). Without the floor, popsize 32, 50 maps a candidate,
    a diagonal covariance (sep-CMA) or 16 hidden units did no better than the defaults
    (seeds 1 and 2: 62.0% and 52.6% with the defaults, 28-65% with these, the spread
    between seeds larger than between variants).
    """

    sigma0 = 0.5
    min_std = 0.1

    def __init__(self, settings: Settings, config: SimConfig) -> None:
        self.hidden = settings.hidden
        self.config = config

    def x0(self) -> np.ndarray:
        return np.zeros(n_weights(self.hidden))

    def options(self) -> dict[str, Any]:
        return {}

    def controller(self, xs: np.ndarray, episodes_each: int) -> BatchController:
        """Candidate k of ``xs`` on rows ``k*episodes_each …``."""
        return NeuralPolicy(xs, self.hidden, self.config)

    def describe(self, x: np.ndarray) -> dict[str, Any] | None:
        return None


class ReactiveLearner:
    """CMA-ES on :data:`REACTIVE_SPACE`, from :class:`ReactiveController`'s defaults.

    ``sigma0`` 1: about 10 world units on a distance, one grid step on a speed. No floor
    on the spread but pycma's for the integer (speed) coordinates.
    """

    sigma0 = 1.0
    min_std = 0.0

    def __init__(self, settings: Settings, config: SimConfig) -> None:
        self.config = config

    def x0(self) -> np.ndarray:
        return encode_thresholds(default_thresholds(self.config))

    def options(self) -> dict[str, Any]:
        return {"integer_variables": [i for i, t in enumerate(REACTIVE_SPACE) if t.speed]}

    def controller(self, xs: np.ndarray, episodes_each: int) -> BatchController:
        """Candidate k of ``xs`` on rows ``k*episodes_each …``."""
        parts = [ReactiveController(self.config, **decode_thresholds(x, self.config)) for x in xs]
        return GroupedController(parts, [episodes_each] * len(parts))

    def describe(self, x: np.ndarray) -> dict[str, Any] | None:
        return decode_thresholds(x, self.config)


LEARNERS: dict[str, type[NeuralLearner] | type[ReactiveLearner]] = {
    "neural": NeuralLearner,
    "reactive": ReactiveLearner,
}


# ----------------------------------------------------------------------------- the run


class CountingController:
    """A :class:`BatchController` counting its robot-steps (active episodes per step)."""

    def __init__(self, inner: BatchController) -> None:
        self.inner = inner
        self.steps = 0

    def reset(self, streams: EpisodeStreams) -> None:
        self.inner.reset(streams)

    def act(self, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        self.steps += int(np.count_nonzero(active))
        return self.inner.act(obs, active)


def evaluate(
    controller: BatchController, maps: int, maps_seed: int, config: SimConfig
) -> dict[str, Any]:
    """Held-out success of one controller on ``held_out_seeds(maps_seed, maps)``."""
    res = run_episodes(TASK, controller, held_out_seeds(maps_seed, maps), config)
    wins = int(res.success.sum())
    lo, hi = wilson_interval(wins, maps)
    return {
        "success_rate": wins / maps,
        "ci_low": lo,
        "ci_high": hi,
        "mean_payoff": round(float(res.payoff.mean()), 6),
        "successes": res.success.astype(int).tolist(),
    }


def run(settings: Settings, report: Callable[[dict[str, Any]], None] | None = None) -> dict:
    """One CMA-ES run to ``settings.budget`` robot-steps (see the module docstring).

    Returns the settings, the checkpoints (each also passed to ``report`` when reached)
    and the final distribution mean. Deterministic for the settings, but for the
    ``*_seconds`` fields. BLAS runs on one thread: CMA-ES's eigendecompositions (302 × 302
    for the default network) are then several times faster on a busy two-core machine,
    and their rounding does not depend on the thread count.
    """
    import cma
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        return _run(cma, settings, report)


def _run(cma: Any, settings: Settings, report: Callable[[dict[str, Any]], None] | None) -> dict:
    sim = SimConfig()
    learner = LEARNERS[settings.learner](settings, sim)
    x0 = learner.x0()
    rng = np.random.default_rng(np.random.SeedSequence(settings.seed, spawn_key=(TRAIN_KEY, 0)))
    maps_root = np.random.SeedSequence(settings.seed, spawn_key=(TRAIN_KEY, 1))
    opts = {
        "popsize": settings.popsize,
        "randn": lambda *shape: rng.standard_normal(shape),
        "seed": float("nan"),  # leave numpy's global generator alone: randn is ours
        "verbose": -9,
        "verb_log": 0,
        "verb_disp": 0,
        **learner.options(),
    }
    sigma0 = learner.sigma0 if settings.sigma0 is None else settings.sigma0
    min_std = learner.min_std if settings.min_std is None else settings.min_std
    if min_std > 0:
        opts["minstd"] = min_std
    es = cma.CMAEvolutionStrategy(x0, sigma0, opts)
    m = settings.maps_per_candidate
    pending = sorted({c for c in settings.checkpoints if c < settings.budget} | {settings.budget})
    checkpoints: list[dict[str, Any]] = []
    steps = generations = 0
    fitness: float | None = None  # the last generation's mean fitness
    start = time.perf_counter()
    held_out_seconds = 0.0

    def checkpoint(target: int) -> None:
        nonlocal held_out_seconds
        t0 = time.perf_counter()
        mean = np.array(es.mean)
        controller = learner.controller(mean[None, :], settings.maps)
        cp: dict[str, Any] = {
            "target": target,
            "robot_steps": steps,
            "generations": generations,
            **evaluate(controller, settings.maps, settings.maps_seed, sim),
            "train_fitness": None if fitness is None else round(fitness, 6),
            "sigma": round(float(es.sigma), 6),
        }
        if (d := learner.describe(mean)) is not None:
            cp["solution"] = d
        held_out_seconds += time.perf_counter() - t0
        wall = time.perf_counter() - start
        cp["wall_seconds"] = round(wall, 2)
        cp["train_seconds"] = round(wall - held_out_seconds, 2)
        checkpoints.append(cp)
        if report is not None:
            report(cp)

    if pending[0] == 0:
        checkpoint(pending.pop(0))
    while pending:
        xs = np.array(es.ask())
        maps = maps_root.spawn(m)
        counter = CountingController(learner.controller(xs, m))
        res = run_episodes(TASK, counter, maps * len(xs), sim)
        fit = res.payoff.reshape(len(xs), m).mean(axis=1)
        es.tell(list(xs), (-fit).tolist())
        steps += counter.steps
        generations += 1
        fitness = float(fit.mean())
        while pending and steps >= pending[0]:
            checkpoint(pending.pop(0))
    config = asdict(settings)
    config.update(
        task=TASK,
        sim="SimConfig() defaults",
        sigma0=sigma0,
        min_std=min_std,
        dimension=len(x0),
        judged="CMA-ES distribution mean (xfavorite)",
        cma_version=cma.__version__,
    )
    if settings.learner != "neural":
        del config["hidden"]
    return {
        "config": config,
        "checkpoints": checkpoints,
        "final_mean": [float(v) for v in es.mean],
    }


# ----------------------------------------------------------------------------- output

HEADER = (
    f"{'robot-steps':>12} {'gens':>5} {'held-out':>9} {'95% CI':>13} {'payoff':>7}"
    f" {'train fit':>9} {'train s':>8} {'wall s':>8}"
)


def row(cp: Mapping[str, Any]) -> str:
    """One checkpoint as a line under :data:`HEADER`."""
    ci = f"{100 * cp['ci_low']:.1f}-{100 * cp['ci_high']:.1f}%"
    fit = cp["train_fitness"]
    fit_s = "-" if fit is None else f"{fit:.3f}"
    return (
        f"{cp['robot_steps']:>12,} {cp['generations']:>5} {100 * cp['success_rate']:>8.1f}%"
        f" {ci:>13} {cp['mean_payoff']:>7.3f} {fit_s:>9} {cp['train_seconds']:>8.1f}"
        f" {cp['wall_seconds']:>8.1f}"
    )


def dumps(obj: Any) -> str:
    """JSON with one key a line, but each list of numbers on a single line."""
    text = json.dumps(obj, indent=1)
    return re.sub(
        r"\[\s*(-?[0-9.eE+-]+(?:,\s*-?[0-9.eE+-]+)*)\s*\]",
        lambda mt: "[" + re.sub(r",\s+", ", ", mt.group(1)) + "]",
        text,
    )


def collect(paths: Sequence[Path], keep_maps: Sequence[int]) -> dict[str, Any]:
    """Several runs' JSON in one object: per learner and seed, every checkpoint (the
    per-map outcomes only at the ``keep_maps`` targets) and the final distribution mean;
    and per learner, target and seed, the held-out success rate."""
    runs = []
    for p in paths:
        r = json.loads(p.read_text())
        cps = []
        for cp in r["checkpoints"]:
            c = {k: v for k, v in cp.items() if k != "successes"}
            if cp["target"] in keep_maps:
                c["successes"] = cp["successes"]
            cps.append(c)
        runs.append({"config": r["config"], "checkpoints": cps, "final_mean": r["final_mean"]})
    runs.sort(key=lambda r: (r["config"]["learner"], r["config"]["seed"]))
    summary: dict[str, dict[str, dict[str, float]]] = {}
    for r in runs:
        by_target = summary.setdefault(r["config"]["learner"], {})
        for cp in r["checkpoints"]:
            by_target.setdefault(str(cp["target"]), {})[str(r["config"]["seed"])] = cp[
                "success_rate"
            ]
    return {
        "description": (
            "CMA-ES baselines (experiments/cma_baselines.py) on the combined task: held-out "
            "success of the distribution mean at budget checkpoints (robot-steps), on "
            "zeigler.coevolve.held_out_seeds(maps_seed, maps); per-map outcomes (0/1, "
            f"in the seeds' order) kept at targets {list(keep_maps)}"
        ),
        "success_by_target": summary,
        "runs": runs,
    }


def collected_table(collected: Mapping[str, Any]) -> str:
    """Held-out success (95% interval) by target, one column per run, and each run's wall
    seconds."""
    runs = collected["runs"]
    names = [f"{r['config']['learner']} {r['config']['seed']}" for r in runs]
    targets = sorted({cp["target"] for r in runs for cp in r["checkpoints"]})
    lines = [f"{'target':>11} " + " ".join(f"{n:>19}" for n in names)]
    for t in targets:
        cells = []
        for r in runs:
            cp = next((c for c in r["checkpoints"] if c["target"] == t), None)
            cells.append(
                "-"
                if cp is None
                else f"{100 * cp['success_rate']:.1f} ({100 * cp['ci_low']:.1f}-"
                f"{100 * cp['ci_high']:.1f})"
            )
        lines.append(f"{t:>11,} " + " ".join(f"{c:>19}" for c in cells))
    walls = [f"{r['checkpoints'][-1]['wall_seconds']:.0f}" for r in runs]
    lines.append(f"{'wall s':>11} " + " ".join(f"{w:>19}" for w in walls))
    return "\n".join(lines)


# ----------------------------------------------------------------------------- command line

_DEFAULTS = Settings("neural")


def steps_arg(text: str) -> int:
    """A robot-step count: an integer, or a number with a ``k`` or ``M`` suffix (``0.5M``)."""
    mult = {"k": 1_000, "K": 1_000, "m": 1_000_000, "M": 1_000_000}.get(text[-1:], 1)
    try:
        value = float(text[:-1]) * mult if mult != 1 else int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a robot-step count: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"negative robot-step count: {text!r}")
    return round(value)


def positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1: {text!r}")
    return value


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="command", required=True)
    for name in LEARNERS:
        p = sub.add_parser(name, help=f"CMA-ES on the {name} learner")
        p.add_argument("--budget", type=steps_arg, default=_DEFAULTS.budget, help="robot-steps")
        p.add_argument("--seed", type=int, default=_DEFAULTS.seed, help="the run's seed")
        p.add_argument(
            "--checkpoints",
            type=steps_arg,
            nargs="+",
            default=list(CHECKPOINTS),
            help="robot-steps at which to judge the mean (e.g. 0 0.5M 1M 2M)",
        )
        p.add_argument("--popsize", type=positive, default=_DEFAULTS.popsize)
        p.add_argument(
            "--maps-per-candidate",
            type=positive,
            default=_DEFAULTS.maps_per_candidate,
            help="training maps a generation",
        )
        if name == "neural":
            p.add_argument("--hidden", type=positive, default=_DEFAULTS.hidden)
        p.add_argument("--sigma0", type=float, help="initial step size (default: the learner's)")
        p.add_argument(
            "--min-std",
            type=float,
            help="floor on each coordinate's spread (default: the learner's; 0: none)",
        )
        p.add_argument(
            "--maps", type=positive, default=_DEFAULTS.maps, help="held-out maps (zeigler run's)"
        )
        p.add_argument(
            "--maps-seed",
            type=int,
            default=_DEFAULTS.maps_seed,
            help="seed of the held-out maps (zeigler run's --seed)",
        )
        p.add_argument("--json", type=Path, metavar="OUT", help="write the run as JSON here")
    c = sub.add_parser("collect", help="several runs' JSON in one summary file")
    c.add_argument("runs", type=Path, nargs="+")
    c.add_argument("--out", type=Path, required=True)
    c.add_argument(
        "--keep-maps",
        type=steps_arg,
        nargs="*",
        default=[2_000_000, 20_000_000],
        help="targets whose per-map outcomes are kept",
    )
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.command == "collect":
        collected = collect(args.runs, args.keep_maps)
        args.out.write_text(dumps(collected) + "\n")
        print(collected_table(collected))
        return 0
    settings = Settings(
        learner=args.command,
        seed=args.seed,
        budget=args.budget,
        checkpoints=tuple(args.checkpoints),
        popsize=args.popsize,
        maps_per_candidate=args.maps_per_candidate,
        hidden=getattr(args, "hidden", _DEFAULTS.hidden),
        sigma0=args.sigma0,
        min_std=args.min_std,
        maps=args.maps,
        maps_seed=args.maps_seed,
    )
    print(
        f"{settings.learner}: seed {settings.seed}, budget {settings.budget:,} robot-steps,"
        f" popsize {settings.popsize} x {settings.maps_per_candidate} maps; held-out:"
        f" {settings.maps} maps, seed {settings.maps_seed}; judged: the distribution mean"
    )
    print(HEADER, flush=True)
    result = run(settings, report=lambda cp: print(row(cp), flush=True))
    if args.json:
        args.json.write_text(dumps(result) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
