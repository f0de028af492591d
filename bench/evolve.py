"""Benchmark: wall time and peak memory of the coevolution experiment, serial and with workers.

Usage: ``.venv/bin/python bench/evolve.py [--short 30] [--full 800 | --no-full]
[--points] [--quick] [--json]``

The experiment (docs/design.md §6, dissertation 4.4): two species (``rules/avoid.rule``,
``rules/track.rule``) and their collaboration, 1024-rule master sets, 800
generations, MAX_STEP 100, the default number of problems. This script

1. runs the **short version** through the real command line, ``zeigler evolve ...
   --generations 30 --out <temp dir>``, serially (``--workers 1``), with ``--workers 2``
   (two threads, every learner on its own) and with ``--workers 2 --processes``,
   alternately three times each in the same run (``--repeats``; the best of each is
   kept: the machine is shared), and checks that all give the same rule files:
   ``speedup_workers2`` (threads) and ``speedup_workers2_processes``; and the same ratio
   for the generations alone (their ``wall_s`` in ``history.jsonl``, generation 2 on: no
   start-up, first jobs or final picture): ``speedup_workers2_generations``;
2. runs the **full experiment** the same way, ``--generations 800``, serially:
   ``full_run_s`` (wall), its CPU seconds and peak memory (``peak_rss_mb``: the run's
   own ``wait4`` rusage and the sum over its process tree sampled from ``/proc``),
   and the cost per generation along the run (from its ``history.jsonl``);
3. with ``--points``, measures the **cost of a generation** in process at the default
   and with one factor changed at a time — problems, master-set size, problem-space
   size M, MAX_STEP — with the robot-steps simulated, and plain simulator batches of
   several sizes: how cost grows.

Every figure is also given as a ratio to a reference measured in the same run: one
plain robotsim step batch (``run_episodes`` of the hand-written reactive controller on
the default number of combined-task problems). ``--json`` prints one object with
``full_run_s``, ``peak_rss_mb``, ``speedup_workers2`` and the measured points.
"""

from __future__ import annotations

import argparse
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
FULL_GENERATIONS = 800  # NO_OF_GENERATION (docs/design.md §6)
SHORT_GENERATIONS = 30
#: In-process figures are CPU seconds of this process: on a shared machine they are far
#: steadier than wall time, and equal to it on an idle core (the runs are single-threaded).
_clock = time.process_time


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
        rules = {p.name: p.read_bytes() for p in sorted(out.glob("*.rule"))}
        per_gen: dict[int, float] = {}
        robot_steps = 0
        hist = out / "history.jsonl"
        for line in hist.read_text(encoding="utf-8").splitlines():
            d = json.loads(line)
            g = int(d["generation"])
            # every instance's generation and the merges (scripts/results/measure.py)
            robot_steps += int(d.get("steps", 0)) + int(d.get("merge_steps", 0))
            # the instances of a step share one phase (each line carries its wall time)
            per_gen[g] = max(per_gen.get(g, 0.0), float(d.get("wall_s") or 0.0))
        return {
            "generations": generations,
            "workers": workers,
            "wall_s": wall,
            "cpu_s": usage.ru_utime + usage.ru_stime,  # the run and the children it waited for
            "peak_rss_mb": usage.ru_maxrss / 1024.0,  # the run's main process (Linux: KiB)
            "peak_rss_tree_mb": peak_tree,  # all its processes together (sampled)
            "history_wall_s": [round(per_gen[g], 4) for g in sorted(per_gen)],
            "robot_steps": robot_steps,
            "rule_files": rules,
        }


# ------------------------------------------------------------ in-process generation cost


def _coevolution(zcfg: Any, sim: Any, seed: int = 1) -> Any:
    from zeigler.coevolve import Coevolution, CoevolutionConfig, RobotStateCollector
    from zeigler.robot_schema import robot_schema
    from zeigler.robot_task import RobotTask
    from zeigler.species import load_species

    species = load_species([str(p) for p in SEED_FILES], robot_schema(sim))
    names = sorted({s.task for s in species} | {"combined"})
    tasks = {t: RobotTask(t, sim) for t in names}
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
    zcfg = ZeiglerConfig().replace(**changes)
    sim = SimConfig(max_step=max_step)
    counter = StepCounter()
    with counter.installed():
        t0 = _clock()
        co = _coevolution(zcfg, sim)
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


def joint_batch_points(co: Any, repeat: int = 5) -> list[dict[str, Any]]:
    """A generation's joint batch (the collaboration's and the species' training problems,
    ``evaluate_requests`` in process) whole and cut to a half and a sixth of each request:
    what a job costs whatever its size, which is what bounds workers (docs/scaling.md)."""
    from zeigler.task import EvalRequest, evaluate_requests

    zs = ([co.collaboration] if co.collaboration is not None else []) + list(co.species.values())
    reqs = [z.begin() for z in zs]
    for z in zs:  # only the requests are wanted: leave every instance as it was
        z._pending = None
    out = []
    for part in (1, 2, 6):
        rr = [EvalRequest(r.task, r.rules, r.r0, r.seeds[: len(r.seeds) // part]) for r in reqs]
        evaluate_requests(rr)  # warm-up (compiled kernels, caches)
        best = float("inf")
        for _ in range(repeat):
            t0 = _clock()
            evaluate_requests(rr)
            best = min(best, _clock() - t0)
        out.append({"share": f"1/{part}", "problems": sum(len(r.seeds) for r in rr), "s": best})
    return out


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
                "evaluate_s": round(best, 4),
                "ms_per_problem": round(1e3 * best / problems, 3),
                "robot_steps": counter.steps,
                "us_per_robot_step": round(1e6 * best / max(counter.steps, 1), 2),
                "success": round(float(np.mean(ev.payoff >= 1.0)), 3),
            }
        )
    return out


def along_the_run(run: dict[str, Any], buckets: int = 8) -> list[dict[str, Any]]:
    """Mean wall seconds per generation in consecutive stretches of a run (its history)."""
    per_gen = run["history_wall_s"]
    n = len(per_gen)
    out = []
    for k in range(buckets):
        lo, hi = k * n // buckets, (k + 1) * n // buckets
        if hi > lo:
            part = per_gen[lo:hi]
            out.append(
                {"generations": f"{lo + 1}-{hi}", "wall_s_per_generation": float(np.mean(part))}
            )
    return out


def _generations_ratio(runs: dict[int, list[dict[str, Any]]]) -> float:
    """Serial over --workers 2 time of the generations alone (generation 2 on), best runs."""
    best = [min(sum(r["history_wall_s"][1:]) for r in runs[w]) for w in (1, 2)]
    return best[0] / best[1] if best[1] > 0 else float("nan")


def _public(run: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in run.items() if k not in ("rule_files", "history_wall_s")}


# --------------------------------------------------------------------------------- main


def _print_table(res: dict[str, Any]) -> None:
    ref = res["reference"]
    print(
        f"reference: one plain robotsim step batch ({ref['problems']} combined problems, "
        f"reactive controller) {ref['batch_s'] * 1e3:.1f} ms CPU, "
        f"{ref['us_per_robot_step']:.1f} us per robot-step"
    )
    print(f"\nshort version ({res['short_generations']} generations) through `zeigler evolve`:")
    for run in res["short"]:
        print(
            f"  workers={run['workers']}  {run['wall_s']:.2f} s wall "
            f"({run['wall_s'] / ref['batch_s']:.0f} x ref), {run['cpu_s']:.2f} s CPU of the "
            f"main process, peak RSS {run['peak_rss_mb']:.0f} MB "
            f"(process tree {run['peak_rss_tree_mb']:.0f} MB)"
        )
    same = "identical" if res["workers_same_results"] else "DIFFERENT"
    print(
        f"  speedup --workers 2 (threads): {res['speedup_workers2']:.2f} (rule files "
        f"{same}); the generations alone: {res['speedup_workers2_generations']:.2f}; "
        f"--workers 2 --processes: {res['speedup_workers2_processes']:.2f}"
    )
    full = res.get("full")
    if full is not None:
        print(
            f"\nfull experiment ({full['generations']} generations, serial), measured: "
            f"{full['wall_s']:.1f} s wall ({full['wall_s'] / ref['batch_s']:.0f} x ref), "
            f"{full['cpu_s']:.1f} s CPU, peak RSS {full['peak_rss_mb']:.0f} MB "
            f"(tree {full['peak_rss_tree_mb']:.0f} MB)"
        )
        for b in res["full_along_the_run"]:
            print(
                f"  generations {b['generations']:>9}: {b['wall_s_per_generation']:.3f} s "
                "per generation (history wall_s)"
            )
    if res.get("points"):
        print("\nplain simulator batches (reactive controller, combined task, CPU):")
        for r in res["simulator_points"]:
            print(
                f"  problems {r['problems']:>4}  MAX_STEP {r['max_step']:>3}  "
                f"{r['batch_s'] * 1e3:7.1f} ms  ({r['batch_over_ref']:.2f} x ref)  "
                f"{r['robot_steps']:>6} robot-steps  {r['us_per_robot_step']:.1f} us/step"
            )
        print("\ncost of one generation (two species + collaboration), in process, CPU s:")
        print(
            f"  {'point':<12}{'problems':>9}{'master':>8}{'M':>5}{'steps':>6}"
            f"{'s/gen':>8}{'x ref':>7}{'robot-steps':>13}{'us/step':>9}"
        )
        for p in res["points"]:
            print(
                f"  {p['label']:<12}{p['problems']:>9}{p['population']:>8}"
                f"{p['problem_space']:>5}{p['max_step']:>6}{p['generation_s']:>8.3f}"
                f"{p['generation_over_ref']:>7.1f}{p['robot_steps_per_generation']:>13}"
                f"{p['us_per_robot_step']:>9.1f}"
            )
        print("\ncost of one evaluation (RobotTask.evaluate, combined task, a collaboration set):")
        print(
            f"  {'problems':>9}{'rules':>7}{'steps':>6}{'s':>8}{'x ref':>7}"
            f"{'ms/problem':>11}{'robot-steps':>13}{'us/step':>9}"
        )
        for e in res["evaluation_points"]:
            print(
                f"  {e['problems']:>9}{e['rules']:>7}{e['max_step']:>6}"
                f"{e['evaluate_s']:>8.3f}{e['evaluate_over_ref']:>7.2f}"
                f"{e['ms_per_problem']:>11.2f}{e['robot_steps']:>13}{e['us_per_robot_step']:>9.1f}"
            )
    if res.get("joint_batch_points"):
        print("\na generation's joint batch in process, whole and cut (CPU, best of 5):")
        for j in res["joint_batch_points"]:
            share, n, ms = j["share"], j["problems"], j["s"] * 1e3
            print(f"  {share:>4} of each request: {n:>4} problems  {ms:7.1f} ms")
    which = "the full run" if res.get("full") is not None else "the short runs"
    print(
        f"\npeak RSS: {res['peak_rss_mb']:.0f} MB ({which}; short runs, process trees "
        f"with --workers 2 included: {res['peak_rss_mb_short_runs']:.0f} MB)"
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--short", type=int, default=SHORT_GENERATIONS, help="short version's generations (30)"
    )
    p.add_argument(
        "--full", type=int, default=FULL_GENERATIONS, help="full experiment's generations (800)"
    )
    p.add_argument("--repeats", type=int, default=3, help="serial / --workers 2 alternations (3)")
    p.add_argument("--no-full", action="store_true", help="skip the full experiment")
    p.add_argument("--points", action="store_true", help="also measure the cost table's points")
    p.add_argument("--point-generations", type=int, default=8, help="generations per point (8)")
    p.add_argument("--quick", action="store_true", help="a tiny run (checks that it works)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    if args.quick:
        args.short, args.full, args.point_generations = 2, 3, 2
    from robotsim.config import SimConfig
    from zeigler.config import ZeiglerConfig

    default = ZeiglerConfig()
    problems = default.problems
    ref = reference(problems, 5)
    # Alternate serial, two threads and two processes; keep the best of each (a shared
    # machine).
    runs = {1: [], 2: []}  # type: dict[int, list[dict[str, Any]]]
    procs: list[dict[str, Any]] = []
    for _ in range(1 if args.quick else max(1, args.repeats)):
        for w in (1, 2):
            runs[w].append(cli_run(args.short, w))
        procs.append(cli_run(args.short, 2, ("--processes",)))
    short = [min(runs[w], key=lambda r: r["wall_s"]) for w in (1, 2)]
    best_procs = min(procs, key=lambda r: r["wall_s"])
    same = all(r["rule_files"] == runs[1][0]["rule_files"] for r in runs[1] + runs[2] + procs)
    res: dict[str, Any] = {
        "full_run_s": None,
        "full_run_extrapolated": False,
        "peak_rss_mb": 0.0,
        "speedup_workers2": short[0]["wall_s"] / short[1]["wall_s"],
        "speedup_workers2_processes": short[0]["wall_s"] / best_procs["wall_s"],
        "speedup_workers2_generations": _generations_ratio(runs),
        "workers_same_results": same,
        "short_generations": args.short,
        "experiment": {
            "species": [p.name for p in SEED_FILES],
            "generations": args.full,
            "max_population": default.max_population,
            "problems": problems,
            "retest_problems": default.retest_problems,
            "problem_space_size": default.problem_space_size,
            "max_step": SimConfig().max_step,
        },
        "reference": ref,
        "short": [_public(r) for r in short],
        "short_all_wall_s": {str(w): [r["wall_s"] for r in runs[w]] for w in (1, 2)},
        "short_processes_wall_s": [r["wall_s"] for r in procs],
    }
    # peak_rss_mb: the full experiment's (serial) run, main process and tree alike;
    # the short runs' (with --workers 2: main process, fork server, two workers) apart
    short_peaks = [r["peak_rss_mb"] for r in short] + [r["peak_rss_tree_mb"] for r in short]
    res["peak_rss_mb_short_runs"] = max(short_peaks)
    peaks: list[float] = []
    if not args.no_full:
        full = cli_run(args.full, 1)
        res["full"] = _public(full)
        res["full_run_s"] = full["wall_s"]
        res["full_run_cpu_s"] = full["cpu_s"]
        res["full_along_the_run"] = along_the_run(full)
        peaks += [full["peak_rss_mb"], full["peak_rss_tree_mb"]]
    if args.points:
        sim_grid = [(problems // 2, 100), (2 * problems, 100), (3 * problems, 100)]
        sim_grid += [(4 * problems, 100), (problems, 50), (problems, 200)]
        sim_points = [ref] + [reference(n, 2, m) for n, m in sim_grid]
        pg = args.point_generations
        base, base_co = measure_point("default", pg)
        variants: list[tuple[str, dict[str, int]]] = [
            ("problems/2", {"problems": max(problems // 2, 1)}),
            ("problems*2", {"problems": 2 * problems}),
            ("master/4", {"max_population": default.max_population // 4}),
            ("master*2", {"max_population": 2 * default.max_population}),
            ("M/2", {"problem_space_size": max(default.problem_space_size // 2, 1)}),
            ("M*2", {"problem_space_size": 2 * default.problem_space_size}),
            ("steps/2", {"max_step": 50}),
            ("steps*2", {"max_step": 200}),
        ]
        if args.quick:
            variants = variants[1:2]
        points = [base] + [measure_point(label, pg, **ch)[0] for label, ch in variants]
        res["simulator_points"] = [
            dict(r, batch_over_ref=round(r["batch_s"] / ref["batch_s"], 2)) for r in sim_points
        ]
        res["points"] = [pt.to_json(ref["batch_s"]) for pt in points]
        res["evaluation_points"] = [
            dict(e, evaluate_over_ref=round(e["evaluate_s"] / ref["batch_s"], 2))
            for e in eval_points(base_co, args.quick)
        ]
        res["joint_batch_points"] = joint_batch_points(base_co, 2 if args.quick else 5)
    self_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    res["peak_rss_mb"] = max(peaks or short_peaks)
    res["peak_rss_mb_bench_process"] = self_mb
    res["ratios"] = {
        "short_serial_over_ref": short[0]["wall_s"] / ref["batch_s"],
        **(
            {"full_run_over_ref": res["full_run_s"] / ref["batch_s"]}
            if res["full_run_s"] is not None
            else {}
        ),
    }
    if args.json:
        json.dump(res, sys.stdout, indent=2)
        print()
    else:
        _print_table(res)
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
