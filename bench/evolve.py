"""Benchmark: wall time and peak memory of the dissertation's coevolution experiment (issue 7).

Usage: ``.venv/bin/python bench/evolve.py [--generations 5] [--trend 12] [--point-generations 6]
[--quick] [--json]``

The experiment (SPEC §6, dissertation 4.4): two species (``rules/avoid.rule``,
``rules/track.rule``) and their collaboration, 1024-rule master sets, 800
generations, MAX_STEP 100, the default number of problems. It takes far longer
than a benchmark may, so this script

1. runs the **short version** through the real command line, ``zeigler evolve ...
   --generations G --out <temp dir>``, serially and with ``--workers 2``, in the same
   run: wall time, peak RSS of the run (its own ``wait4`` rusage, and the sum over
   the run's process tree sampled from ``/proc``), and ``speedup_workers2``;
2. measures the **cost of a generation** in process (``zeigler.coevolve.Coevolution``,
   serial) at several points: the default, and one factor changed at a time —
   problems, master-set size (rules), problem-space size M (rules run), MAX_STEP —
   with the robot-steps simulated, and the cost of what the command line writes
   per generation (checkpoint with its growing history, rule files, a curves plot
   every 10 generations);
3. **extrapolates** ``full_run_s``, 800 generations of the default, from those measured
   points: a straight-line fit of the default's per-generation cost over the
   generations measured, plus the per-generation writes (which grow with the
   history), plus the command's fixed start-up cost. The output says so
   (``full_run_extrapolated: true``).

Every figure is also given as a ratio to a reference measured in the same run: one
plain robotsim step batch (``run_episodes`` of the hand-written reactive controller on
the default number of combined-task problems). ``--json`` prints one object with
``full_run_s``, ``peak_rss_mb``, ``speedup_workers2`` and the measured points.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import resource
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parent.parent
SEED_FILES = (REPO / "rules" / "avoid.rule", REPO / "rules" / "track.rule")
FULL_GENERATIONS = 800  # NO_OF_GENERATION (SPEC §6)
CURVES_EVERY = 10  # zeigler evolve redraws curves.png every 10 generations
MIN_TREND_POINTS = 6
#: In-process figures are CPU seconds of this process: on a shared machine they are far
#: steadier than wall time, and equal to it on an idle core (the runs are single-threaded).
_clock = time.process_time  # fewer measured generations: the per-generation cost is taken as flat


# ----------------------------------------------------------------------------- helpers


@dataclass(slots=True)
class StepCounter:
    """Counts robot-steps (active episodes per simulator step) while installed."""

    steps: int = 0

    @contextmanager
    def installed(self) -> Iterator[StepCounter]:
        from robotsim.batch import BatchSim

        orig = BatchSim.step
        counter = self

        def step(sim: BatchSim, actions: np.ndarray) -> None:
            if not sim.done and sim.t < sim.config.max_step:
                counter.steps += int(np.count_nonzero(sim.active))
            orig(sim, actions)

        BatchSim.step = step  # type: ignore[method-assign,assignment]
        try:
            yield self
        finally:
            BatchSim.step = orig  # type: ignore[method-assign]


def _rss_tree_mb(root: int) -> float:
    """Sum of VmRSS over ``root`` and its descendants (Linux /proc), in MB; 0 if unknown."""
    try:
        parents: dict[int, int] = {}
        for d in os.listdir("/proc"):
            if d.isdigit():
                try:
                    with open(f"/proc/{d}/stat", encoding="ascii", errors="replace") as f:
                        parents[int(d)] = int(f.read().rsplit(")", 1)[1].split()[1])
                except (OSError, ValueError, IndexError):
                    continue
        tree, frontier = {root}, [root]
        while frontier:
            p = frontier.pop()
            for c, pp in parents.items():
                if pp == p and c not in tree:
                    tree.add(c)
                    frontier.append(c)
        total = 0
        for p in tree:
            try:
                with open(f"/proc/{p}/status", encoding="ascii", errors="replace") as f:
                    for line in f:
                        if line.startswith("VmRSS:"):
                            total += int(line.split()[1])
            except OSError:
                continue
        return total / 1024.0
    except OSError:
        return 0.0


def reference(problems: int, repeats: int = 3, max_step: int = 100) -> dict[str, float]:
    """One plain robotsim step batch: the reactive baseline on ``problems`` combined episodes."""
    from robotsim import ReactiveController, SimConfig, run_episodes

    cfg = SimConfig(max_step=max_step)
    seeds = [np.random.SeedSequence(2024, spawn_key=(i,)) for i in range(problems)]
    run_episodes("combined", ReactiveController(cfg), seeds[:2], cfg)  # warm-up, untimed
    best = float("inf")
    counter = StepCounter()
    for _ in range(repeats):
        counter.steps = 0
        with counter.installed():
            t0 = _clock()
            run_episodes("combined", ReactiveController(cfg), seeds, cfg)
            best = min(best, _clock() - t0)
    return {
        "problems": problems,
        "max_step": max_step,
        "batch_s": best,
        "robot_steps": counter.steps,
        "us_per_robot_step": 1e6 * best / max(counter.steps, 1),
    }


# ------------------------------------------------------------------ the command line run


def cli_run(generations: int, workers: int, extra: tuple[str, ...] = ()) -> dict[str, Any]:
    """``zeigler evolve`` on the two seed files into a temporary directory, timed."""
    with tempfile.TemporaryDirectory(prefix="bench-evolve-") as tmp:
        out = Path(tmp) / "run"
        cmd = [
            sys.executable,
            "-m",
            "zeigler",
            "evolve",
            *map(str, SEED_FILES),
            "--generations",
            str(generations),
            "--workers",
            str(workers),
            "--out",
            str(out),
            "--quiet",
            *extra,
        ]
        log = Path(tmp) / "log.txt"
        with open(log, "w", encoding="utf-8") as logf:
            t0 = time.perf_counter()
            proc = subprocess.Popen(cmd, stdout=logf, stderr=subprocess.STDOUT, cwd=REPO)
            peak_tree = 0.0
            stop = threading.Event()

            def sample() -> None:
                nonlocal peak_tree
                while not stop.wait(0.2):
                    peak_tree = max(peak_tree, _rss_tree_mb(proc.pid))

            sampler = threading.Thread(target=sample, daemon=True)
            sampler.start()
            _, status, usage = os.wait4(proc.pid, 0)
            wall = time.perf_counter() - t0
            stop.set()
            sampler.join()
            proc.returncode = os.waitstatus_to_exitcode(status)
        text = log.read_text(encoding="utf-8")
        if proc.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{text}")
        per_gen: dict[int, float] = {}
        hist = out / "history.jsonl"
        for line in hist.read_text(encoding="utf-8").splitlines():
            d = json.loads(line)
            g = int(d["generation"])
            per_gen[g] = per_gen.get(g, 0.0) + float(d.get("wall_s") or 0.0)
        return {
            "generations": generations,
            "workers": workers,
            "wall_s": wall,
            "cpu_s": usage.ru_utime + usage.ru_stime,  # the run and the children it waited for
            "peak_rss_mb": usage.ru_maxrss / 1024.0,  # the run's main process (Linux: KiB)
            "peak_rss_tree_mb": peak_tree,  # all its processes together (sampled)
            "history_wall_s": [round(per_gen[g], 4) for g in sorted(per_gen)],
        }


# ------------------------------------------------------------ in-process generation cost


def _coevolution(zcfg: Any, sim: Any, seed: int = 1, batch_size: int | None = None) -> Any:
    from zeigler.coevolve import Coevolution, CoevolutionConfig, RobotStateCollector
    from zeigler.robot_schema import robot_schema
    from zeigler.robot_task import RobotTask
    from zeigler.species import load_species

    species = load_species([str(p) for p in SEED_FILES], robot_schema(sim))
    names = sorted({s.task for s in species} | {"combined"})
    if batch_size is None:
        tasks = {t: RobotTask(t, sim) for t in names}
    else:
        tasks = {t: RobotTask(t, sim, batch_size=batch_size) for t in names}
    return Coevolution(species, tasks, zcfg, CoevolutionConfig(), seed, RobotStateCollector(sim))


@dataclass(slots=True)
class Point:
    """Per-generation cost of the coevolution at one configuration (generation 1 apart)."""

    label: str
    problems: int
    population: int
    space: int
    max_step: int
    init_s: float
    gen_s: list[float]
    robot_steps: list[int]
    lines: list[dict[str, Any]] = field(default_factory=list)  # the history.jsonl lines

    def mean_s(self) -> float:
        later = self.gen_s[1:] or self.gen_s
        return float(np.mean(later))

    def to_json(self, ref_s: float) -> dict[str, Any]:
        later = self.gen_s[1:] or self.gen_s
        steps = self.robot_steps[1:] or self.robot_steps
        mean = float(np.mean(later))
        return {
            "label": self.label,
            "problems": self.problems,
            "population": self.population,
            "problem_space": self.space,
            "max_step": self.max_step,
            "init_s": round(self.init_s, 4),
            "first_generation_s": round(self.gen_s[0], 4),
            "generation_s": round(mean, 4),
            "generation_over_ref": round(mean / ref_s, 2),
            "robot_steps_per_generation": int(np.mean(steps)),
            "us_per_robot_step": round(1e6 * sum(later) / max(sum(steps), 1), 2),
            "per_generation_s": [round(x, 4) for x in self.gen_s],
        }


def measure_point(label: str, generations: int, **changes: int) -> tuple[Point, Any]:
    """Run ``generations`` coevolution generations with one configuration, timing each;
    returns the point and the coordinator."""
    from robotsim.config import SimConfig
    from zeigler.coevolve import history_lines
    from zeigler.config import ZeiglerConfig

    max_step = changes.pop("max_step", 100)
    batch_size = changes.pop("batch_size", None)
    zcfg = ZeiglerConfig().replace(max_step=max_step, **changes)
    sim = SimConfig(max_step=max_step)
    counter = StepCounter()
    with counter.installed():
        t0 = _clock()
        co = _coevolution(zcfg, sim, batch_size=batch_size)
        init = _clock() - t0
        times: list[float] = []
        steps: list[int] = []
        lines: list[dict[str, Any]] = []
        for _ in range(generations):
            counter.steps = 0
            t0 = _clock()
            report = co.step()
            times.append(_clock() - t0)
            steps.append(counter.steps)
            lines.extend(history_lines(report))
    point = Point(
        label,
        zcfg.problems,
        zcfg.max_population,
        zcfg.problem_space_size,
        max_step,
        init,
        times,
        steps,
        lines,
    )
    return point, co


def eval_points(co: Any, quick: bool) -> list[dict[str, Any]]:
    """Controlled cost of one evaluation (``RobotTask.evaluate``, the bulk of a generation):
    the collaboration's best-so-far set on combined-task problems, one factor at a time —
    problems, rules in the set (padded with random first-population rules), MAX_STEP."""
    from robotsim.config import SimConfig
    from zeigler.population import random_rule
    from zeigler.robot_schema import robot_schema
    from zeigler.robot_task import RobotTask

    z = co.collaboration if co.collaboration is not None else next(iter(co.species.values()))
    base_rules = tuple(z.best.rules)
    rng = np.random.default_rng(7)
    schema = robot_schema(SimConfig())

    def rules_of(n: int) -> tuple[Any, ...]:
        extra = [random_rule(schema, rng) for _ in range(max(n - len(base_rules), 0))]
        return base_rules[:n] + tuple(extra)

    grid = [(60, len(base_rules), 100)]
    grid += [(p, len(base_rules), 100) for p in ((30, 120) if quick else (30, 120, 240))]
    grid += [(60, n, 100) for n in ((1024,) if quick else (128, 1024))]
    grid += [(60, len(base_rules), m) for m in ((200,) if quick else (50, 200))]
    out = []
    for problems, n_rules, max_step in grid:
        sim = SimConfig(max_step=max_step)
        task = RobotTask("combined", sim)
        rules = rules_of(n_rules)
        seeds = np.random.SeedSequence(99).spawn(problems)
        counter = StepCounter()
        best = float("inf")
        for _ in range(2 if quick else 3):
            counter.steps = 0
            with counter.installed():
                t0 = _clock()
                ev = task.evaluate(rules, z.r0, seeds)
                best = min(best, _clock() - t0)
        out.append(
            {
                "problems": problems,
                "rules": n_rules,
                "max_step": max_step,
                "batches": -(-problems // task.batch_size),
                "evaluate_s": round(best, 4),
                "ms_per_problem": round(1e3 * best / problems, 3),
                "robot_steps": counter.steps,
                "us_per_robot_step": round(1e6 * best / max(counter.steps, 1), 2),
                "success": round(float(np.mean(ev.payoff >= 1.0)), 3),
            }
        )
    return out


def _history(lines: list[dict[str, Any]], generations: int) -> list[dict[str, Any]]:
    """``lines`` repeated and renumbered to a history of ``generations`` generations."""
    per_gen = max(len({line["species"] for line in lines}), 1)
    out = list(itertools.islice(itertools.cycle(lines), per_gen * generations))
    return [dict(line, generation=1 + k // per_gen) for k, line in enumerate(out)]


def io_costs(co: Any, lines: list[dict[str, Any]], generations_full: int) -> dict[str, float]:
    """What ``zeigler evolve`` writes per generation, timed on a real state: the checkpoint
    (now and with a history as long as the full run's), rule files, one curves plot.
    Wall seconds: the writes wait for the disk (fsync)."""
    from zeigler.cli.evolve import CHECKPOINT_VERSION
    from zeigler.coevolve import rule_file_text
    from zeigler.curves import plot_curves
    from zeigler.rundir import RunDirectory
    from zeigler.species import COLLABORATION

    state = co.state_dict()
    names = list(co.species)
    n_now = len(lines) // max(int(lines[-1]["generation"]), 1) if lines else 0
    with tempfile.TemporaryDirectory(prefix="bench-io-") as tmp:
        rd = RunDirectory.create(Path(tmp) / "run", {"bench": True})

        def save(history: list[dict[str, Any]]) -> float:
            t0 = time.perf_counter()
            rd.save_checkpoint(
                {"version": CHECKPOINT_VERSION, "coevolution": state, "history_lines": history}
            )
            return time.perf_counter() - t0

        ck_now = min(save(lines[:n_now]) for _ in range(3))
        full = _history(lines, generations_full)
        ck_full = min(save(full) for _ in range(2))
        t0 = time.perf_counter()
        for n in names:
            rd.write_rule_file(f"{n}.rule", rule_file_text(n, co.species[n]))
        if co.collaboration is not None:
            rd.write_rule_file(
                f"{COLLABORATION}.rule",
                rule_file_text(COLLABORATION, co.collaboration, provenance=co.provenance),
            )
        rules_s = time.perf_counter() - t0
        plot_curves(lines, rd.path / "warm.png")  # the matplotlib import, once
        t0 = time.perf_counter()
        plot_curves(full, rd.path / "curves.png")
        plot_s = time.perf_counter() - t0
    return {
        "checkpoint_s_first": ck_now,
        "checkpoint_s_at_full_history": ck_full,
        "rule_files_s": rules_s,
        "curves_plot_s": plot_s,
    }


# ------------------------------------------------------------------------- extrapolation


def extrapolate(
    base: Point, io: dict[str, float], cli_serial: dict[str, Any], generations: int
) -> dict[str, Any]:
    """``full_run_s`` for ``generations`` generations of the default, from measured points."""
    g = np.arange(1, len(base.gen_s) + 1, dtype=float)
    y = np.asarray(base.gen_s)
    later_g, later_y = (g[1:], y[1:]) if len(y) > 2 else (g, y)
    slope, icpt = 0.0, float(later_y.mean())
    if len(later_y) >= MIN_TREND_POINTS:
        fit_slope, fit_icpt = np.polyfit(later_g, later_y, 1)
        if fit_slope > 0.0:  # a falling trend is not extrapolated to 800 generations
            slope, icpt = float(fit_slope), float(fit_icpt)
    gens = np.arange(1, generations + 1, dtype=float)
    compute = float(y[0] + np.sum(icpt + slope * gens[1:]))
    compute_flat = float(y[0] + later_y.mean() * (generations - 1))
    # The checkpoint carries the whole history: its cost grows linearly to the last generation.
    ck0, ck1 = io["checkpoint_s_first"], io["checkpoint_s_at_full_history"]
    writes = generations * (0.5 * (ck0 + ck1) + io["rule_files_s"])
    plots = (generations // CURVES_EVERY + 1) * io["curves_plot_s"]
    # Fixed cost of the command: its wall time minus what its generations cost in process.
    n = cli_serial["generations"]
    in_proc = float(np.sum(y[:n])) + n * (ck0 + io["rule_files_s"])
    fixed = max(cli_serial["cpu_s"] - in_proc, 0.0)
    total = fixed + compute + writes + plots
    load = max(cli_serial["wall_s"] / max(cli_serial["cpu_s"], 1e-9), 1.0)
    return {
        "full_run_s": total,
        "full_run_s_at_measured_load": total * load,
        "machine_load_factor": load,
        "full_run_extrapolated": True,
        "extrapolation": (
            f"{generations} generations of the default two-species coevolution, from "
            f"{len(y)} measured generations: per-generation cost {icpt:.3f} s + "
            f"{slope:.5f} s x generation (least squares over generations 2..{len(y)}; "
            f"flat when falling or fewer than {MIN_TREND_POINTS} points), plus measured "
            "per-generation writes "
            "(checkpoint growing with the history, rule files, a curves plot every "
            f"{CURVES_EVERY}) and the command's fixed start-up cost; CPU seconds, i.e. the "
            "wall time on an idle core"
        ),
        "full_run_s_flat": fixed + compute_flat + writes + plots,
        "compute_s": compute,
        "writes_s": writes + plots,
        "fixed_s": fixed,
        "per_generation_fit": {"intercept_s": icpt, "slope_s_per_generation": slope},
    }


# --------------------------------------------------------------------------------- main


def _print_table(res: dict[str, Any]) -> None:
    ref = res["reference"]
    print(
        f"reference: one plain robotsim step batch ({ref['problems']} combined problems, "
        f"reactive controller) {ref['batch_s'] * 1e3:.1f} ms, "
        f"{ref['us_per_robot_step']:.1f} us per robot-step"
    )
    print("plain simulator batches (reactive controller, combined task, one batch each, CPU):")
    for r in res["simulator_points"]:
        print(
            f"  problems {r['problems']:>4}  MAX_STEP {r['max_step']:>3}  "
            f"{r['batch_s'] * 1e3:7.1f} ms"
            f"  ({r['batch_over_ref']:.2f} x ref)  {r['robot_steps']:>6} robot-steps"
            f"  {r['us_per_robot_step']:.1f} us/step"
        )
    print("\nshort version through `zeigler evolve` (same run):")
    for run in res["short"]:
        print(
            f"  workers={run['workers']}  {run['generations']} generations  "
            f"{run['wall_s']:.2f} s wall, {run['cpu_s']:.2f} s CPU of the main process "
            f"({run['wall_s'] / ref['batch_s']:.0f} x ref)  "
            f"peak RSS {run['peak_rss_mb']:.0f} MB (process tree {run['peak_rss_tree_mb']:.0f} MB)"
        )
    print(f"  speedup --workers 2: {res['speedup_workers2']:.2f}")
    print("\ncost of one generation (two species + collaboration), in process, serial, CPU s:")
    hdr = (
        f"  {'point':<14}{'problems':>9}{'master':>8}{'M':>5}{'steps':>6}"
        f"{'s/gen':>8}{'x ref':>7}{'robot-steps':>13}{'us/step':>9}"
    )
    print(hdr)
    for p in res["points"]:
        print(
            f"  {p['label']:<14}{p['problems']:>9}{p['population']:>8}{p['problem_space']:>5}"
            f"{p['max_step']:>6}{p['generation_s']:>8.3f}{p['generation_over_ref']:>7.1f}"
            f"{p['robot_steps_per_generation']:>13}{p['us_per_robot_step']:>9.1f}"
        )
    print("\ncost of one evaluation (RobotTask.evaluate, combined task, collaboration's best set):")
    print(
        f"  {'problems':>9}{'rules':>7}{'steps':>6}{'batches':>8}{'s':>8}{'x ref':>7}"
        f"{'ms/problem':>11}{'robot-steps':>13}{'us/step':>9}"
    )
    for e in res["evaluation_points"]:
        print(
            f"  {e['problems']:>9}{e['rules']:>7}{e['max_step']:>6}{e['batches']:>8}"
            f"{e['evaluate_s']:>8.3f}{e['evaluate_over_ref']:>7.2f}{e['ms_per_problem']:>11.2f}"
            f"{e['robot_steps']:>13}{e['us_per_robot_step']:>9.1f}"
        )
    io = res["writes"]
    print(
        "\nper-generation writes of `zeigler evolve`: checkpoint "
        f"{io['checkpoint_s_first']:.3f} s (with an {FULL_GENERATIONS}-generation history "
        f"{io['checkpoint_s_at_full_history']:.3f} s)"
        f", rule files {io['rule_files_s']:.3f} s, curves plot {io['curves_plot_s']:.3f} s "
        f"every {CURVES_EVERY}"
    )
    ex = res["extrapolation"]
    print(
        f"\nfull experiment ({FULL_GENERATIONS} generations), EXTRAPOLATED from the points above: "
        f"{res['full_run_s']:.0f} s = {res['full_run_s'] / 60:.1f} min "
        f"(flat per-generation cost: {ex['full_run_s_flat'] / 60:.1f} min; "
        f"{res['full_run_s'] / ref['batch_s']:.0f} x ref)"
    )
    print(f"  {ex['extrapolation']}")
    print(
        f"  at this run's machine load (wall/CPU {ex['machine_load_factor']:.2f}): "
        f"{ex['full_run_s_at_measured_load'] / 60:.1f} min wall"
    )
    print(f"peak RSS: {res['peak_rss_mb']:.0f} MB")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--generations", type=int, default=5, help="short version's generations (5)")
    p.add_argument("--trend", type=int, default=12, help="generations of the default point (12)")
    p.add_argument(
        "--point-generations", type=int, default=6, help="generations of every other point (6)"
    )
    p.add_argument("--quick", action="store_true", help="a tiny run (checks that it works)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    if args.quick:
        args.generations, args.trend, args.point_generations = 2, 3, 2
    from zeigler.config import ZeiglerConfig

    default = ZeiglerConfig()
    problems = default.problems
    ref = reference(problems, 5)
    sim_grid = [(problems // 2, 100), (2 * problems, 100), (4 * problems, 100)]
    sim_grid += [(problems, 50), (problems, 200)]
    sim_points = [ref] + [
        reference(p, 2, m) for p, m in (sim_grid[1:2] if args.quick else sim_grid)
    ]
    short = [cli_run(args.generations, w) for w in (1, 2)]
    base, base_co = measure_point("default", args.trend)
    pg = args.point_generations
    variants: list[tuple[str, dict[str, int]]] = [
        ("problems/2", {"problems": max(problems // 2, 1)}),
        ("problems*2", {"problems": 2 * problems}),
        ("master/4", {"max_population": default.max_population // 4}),
        ("master*2", {"max_population": 2 * default.max_population}),
        ("M/2", {"problem_space_size": max(default.problem_space_size // 2, 1)}),
        ("M*2", {"problem_space_size": 2 * default.problem_space_size}),
        ("steps/2", {"max_step": 50}),
        ("steps*2", {"max_step": 200}),
        # not a scaling factor: every evaluation in one lock-step batch (results differ,
        # as covering rules join their batch's rule set) - what batching is worth
        ("one-batch", {"batch_size": 10_000}),
    ]
    if args.quick:
        variants = [v for v in variants if v[0] in ("problems*2", "steps*2")]
    points = [base] + [measure_point(label, pg, **ch)[0] for label, ch in variants]
    io = io_costs(base_co, base.lines, FULL_GENERATIONS)
    evals = eval_points(base_co, args.quick)
    ex = extrapolate(base, io, short[0], FULL_GENERATIONS)
    self_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    children_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    peak = max(
        [self_mb, children_mb]
        + [r["peak_rss_mb"] for r in short]
        + [r["peak_rss_tree_mb"] for r in short]
    )
    res: dict[str, Any] = {
        "full_run_s": ex["full_run_s"],
        "full_run_extrapolated": True,
        "peak_rss_mb": peak,
        "speedup_workers2": short[0]["wall_s"] / short[1]["wall_s"],
        "experiment": {
            "species": [p.name for p in SEED_FILES],
            "generations": FULL_GENERATIONS,
            "max_population": default.max_population,
            "problems": problems,
            "retest_problems": default.retest_problems,
            "problem_space_size": default.problem_space_size,
            "max_step": default.max_step,
        },
        "reference": ref,
        "simulator_points": [
            dict(r, batch_over_ref=round(r["batch_s"] / ref["batch_s"], 2)) for r in sim_points
        ],
        "short": short,
        "points": [pt.to_json(ref["batch_s"]) for pt in points],
        "evaluation_points": [
            dict(e, evaluate_over_ref=round(e["evaluate_s"] / ref["batch_s"], 2)) for e in evals
        ],
        "writes": io,
        "extrapolation": ex,
        "peak_rss_mb_bench_process": self_mb,
        "ratios": {
            "full_run_over_ref": ex["full_run_s"] / ref["batch_s"],
            "default_generation_over_ref": base.mean_s() / ref["batch_s"],
            "short_serial_over_ref": short[0]["wall_s"] / ref["batch_s"],
        },
    }
    if args.json:
        json.dump(res, sys.stdout, indent=2)
        print()
    else:
        _print_table(res)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
