"""Regenerate docs/results.md from measurements (issue 6 item 9; the dissertation's §4.4.2).

Everything goes through the command line (``python -m zeigler evolve|run``, and
``bench/avoid_learning.py --json``); nothing in docs/results.md is written by hand.

1. ``zeigler evolve rules/avoid.rule rules/track.rule --seed S --quiet`` for every
   ``--seeds`` S at ``--default-generations``, and once the full experiment
   (``--generations``, seed ``--full-seed``); each run's wall time, CPU time and peak
   memory are measured from outside (``os.wait4`` rusage of the child, and the RSS of
   its process tree sampled every ``SAMPLE_S`` seconds).
2. ``zeigler run … --task combined --json`` on ``--maps`` held-out maps (SPEC D10) at
   the simulator's default density and at every ``--densities``: the seed files jointly
   (merged as ``zeigler evolve`` merges: the fitter on the combined task decides
   contradictions), each evolved species alone, the collaboration, a random rule set of
   the collaboration's size, and the reactive and random baselines.
3. Learning curves from each run's ``history.jsonl`` (pictures under docs/results/).
4. ``bench/avoid_learning.py --json`` for the issue-5 section (``--skip-avoid`` keeps
   the previous section's text).
5. docs/results.md and docs/results/results.json (every number the page shows),
   written atomically.

    .venv/bin/python scripts/make_results.py [--generations 800] [--default-generations 100]
        [--seeds 1 2 3 4] [--maps 200] [--densities 0.05 0.10 0.15 0.20] [--quick]
        [--out docs/results.md] [--runs DIR] [--reuse] [--no-full] [--skip-avoid]
        [--from-json docs/results/results.json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from rulelang.errors import ZeiglerError

ROOT = Path(__file__).resolve().parents[1]
SEED_FILES = ("rules/avoid.rule", "rules/track.rule")
WEAK_AVOID_SEED = "bench/avoid_weak_seed.rule"
AVOID_BENCH = "bench/avoid_learning.py"
COLLABORATION = "collaboration"
#: format tag of results.json
FORMAT = "zeigler-results/1"
#: process-tree RSS sampling period while a run goes on (seconds)
SAMPLE_S = 0.25
#: entropy of the random rule sets' generators (with the run seed as second word)
RANDOM_SET_ENTROPY = 20261212
#: markers around the avoid-learning section, so --skip-avoid can keep it
AVOID_START = "<!-- avoid-learning:start -->"
AVOID_END = "<!-- avoid-learning:end -->"
AVOID_HEADING = "## Learning on the `avoid` task"
KEPT_NOTE = "<!-- kept from the previous results.md: the avoid-learning runs were skipped -->"

NORMAL = {
    "generations": 800,
    "default_generations": 100,
    "seeds": [1, 2, 3, 4],
    "maps": 200,
    "densities": [0.05, 0.10, 0.15, 0.20],
    "avoid_seeds": [1, 2, 3, 4, 5, 6, 7, 8],
    "avoid_generations": 50,
}
QUICK = {
    "generations": 3,
    "default_generations": 3,
    "seeds": [1],
    "maps": 10,
    "densities": [0.05],
    "avoid_seeds": [1],
    "avoid_generations": 2,
}


class ResultsError(ZeiglerError):
    """Raised when a measurement cannot be made (a command failed or printed nonsense)."""


# -- running commands --------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Measured:
    """What one child process cost: wall and CPU seconds, peak memory (MiB), load average."""

    wall_s: float
    user_s: float
    sys_s: float
    maxrss_mib: float  # ru_maxrss of the child (os.wait4)
    tree_rss_mib: float  # largest sampled RSS sum of the child and its descendants
    load_before: float
    load_after: float


def _children_table() -> dict[int, list[int]]:
    """Parent pid -> child pids, from /proc (empty where /proc is missing)."""
    table: dict[int, list[int]] = {}
    try:
        entries = os.listdir("/proc")
    except OSError:
        return table
    for name in entries:
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat", encoding="ascii", errors="replace") as f:
                stat = f.read()
        except OSError:
            continue
        fields = stat[stat.rfind(")") + 2 :].split()
        if len(fields) > 1 and fields[1].isdigit():
            table.setdefault(int(fields[1]), []).append(int(name))
    return table


def _rss_kib(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/status", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        pass
    return 0


def tree_rss_kib(pid: int) -> int:
    """RSS of ``pid`` and all its descendants now (KiB; 0 without /proc)."""
    table = _children_table()
    total, todo, seen = 0, [pid], set()
    while todo:
        p = todo.pop()
        if p in seen:
            continue
        seen.add(p)
        total += _rss_kib(p)
        todo.extend(table.get(p, ()))
    return total


def run_measured(argv: Sequence[str], log: Path, *, cwd: Path = ROOT) -> tuple[int, Measured]:
    """Run ``argv`` with stdout and stderr to ``log``; its exit code and what it cost."""
    load_before = os.getloadavg()[0]
    peak = 0
    with open(log, "wb") as out:
        t0 = time.perf_counter()
        proc = subprocess.Popen(list(argv), cwd=cwd, stdout=out, stderr=subprocess.STDOUT)
        try:
            while True:
                pid, status, ru = os.wait4(proc.pid, os.WNOHANG)
                if pid:
                    break
                peak = max(peak, tree_rss_kib(proc.pid))
                time.sleep(SAMPLE_S)
        except BaseException:
            proc.kill()
            proc.wait()
            raise
        wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)  # reaped here, not by Popen
    return proc.returncode, Measured(
        wall_s=wall,
        user_s=ru.ru_utime,
        sys_s=ru.ru_stime,
        maxrss_mib=ru.ru_maxrss / 1024.0,  # KiB on Linux
        tree_rss_mib=max(peak / 1024.0, ru.ru_maxrss / 1024.0),
        load_before=load_before,
        load_after=os.getloadavg()[0],
    )


def run_checked(argv: Sequence[str], *, cwd: Path = ROOT) -> str:
    """Run ``argv`` and return its stdout; a failure is a ResultsError with its stderr."""
    proc = subprocess.run(list(argv), cwd=cwd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise ResultsError(
            f"command failed (exit {proc.returncode}): {shlex.join(argv)}\n{proc.stderr.strip()}"
        )
    return proc.stdout


def zeigler_argv(*args: str) -> list[str]:
    return [sys.executable, "-m", "zeigler", *args]


def shown(argv: Sequence[str]) -> str:
    """A command as the page shows it: ``zeigler …`` and paths relative to the repository."""
    parts = list(argv)
    if parts[:3] == [sys.executable, "-m", "zeigler"]:
        parts = ["zeigler", *parts[3:]]
    elif parts and parts[0] == sys.executable:
        parts = [".venv/bin/python", *parts[1:]]
    return shlex.join(_relative(p) for p in parts)


def _relative(p: str) -> str:
    try:
        return str(Path(p).resolve().relative_to(ROOT)) if os.path.isabs(p) else p
    except ValueError:
        return p


# -- held-out evaluations ------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Evaluation:
    """One ``zeigler run --json`` answer (SPEC D10 held-out maps)."""

    success_rate: float
    ci_low: float
    ci_high: float
    mean_payoff: float
    maps: int
    density: float
    seed: int
    #: failed episodes by reason (collision, lost, too_close)
    failures: dict[str, int]

    @classmethod
    def from_json(cls, d: Mapping[str, Any], where: str) -> Evaluation:
        try:
            return cls(
                success_rate=float(d["success_rate"]),
                ci_low=float(d["ci_low"]),
                ci_high=float(d["ci_high"]),
                mean_payoff=float(d["mean_payoff"]),
                maps=int(d["maps"]),
                density=float(d["density"]),
                seed=int(d["seed"]),
                failures={str(k): int(v) for k, v in d["failures"].items()},
            )
        except (KeyError, TypeError, ValueError) as e:
            raise ResultsError(f"{where}: unexpected JSON ({e!r}): {dict(d)}") from None


def run_argv(
    controller: Sequence[str], maps: int, map_seed: int, density: float | None
) -> list[str]:
    """The ``zeigler run`` command line of one evaluation."""
    argv = zeigler_argv("run", *controller, "--task", "combined", "--maps", str(maps))
    argv += ["--seed", str(map_seed), "--json"]
    if density is not None:
        argv += ["--density", repr(density)]
    return argv


def evaluate(
    controller: Sequence[str], maps: int, map_seed: int, density: float | None
) -> Evaluation:
    """``zeigler run CONTROLLER --task combined --maps M --seed S [--density D] --json``."""
    argv = run_argv(controller, maps, map_seed, density)
    out = run_checked(argv).strip()
    try:
        data = json.loads(out.splitlines()[-1])
    except (json.JSONDecodeError, IndexError):
        raise ResultsError(f"{shown(argv)}: no JSON on stdout: {out[:200]!r}") from None
    return Evaluation.from_json(data, shown(argv))


@dataclass(frozen=True, slots=True)
class Row:
    """A controller of the held-out tables: what it is and the arguments `zeigler run` gets."""

    key: str
    label: str
    kind: str  # reactive | random-baseline | seed-files | species | collaboration | random-set
    run: str | None  # the run it comes from (None: independent of the runs)
    rules: int | None
    controller: tuple[str, ...]


def count_rules(path: Path) -> int:
    """Rules in a rule file (or a run directory's collaboration.rule), as `zeigler run` reads it."""
    from rulelang.parser import read_text
    from zeigler.robot_schema import robot_schema
    from zeigler.species import parse_robot_source

    if path.is_dir():
        path = path / f"{COLLABORATION}.rule"
    return len(parse_robot_source(read_text(path), str(path), robot_schema()).rules)


def random_rule_file(path: Path, size: int, seed: int, seed_files: Sequence[Path]) -> None:
    """A random rule set of ``size`` rules over the seed files' variables (SPEC §5's random rules).

    The rules are ``zeigler.population.random_rule``'s, as in a first population (strength
    0: conflicts go by file order, itself random), drawn from
    ``SeedSequence([RANDOM_SET_ENTROPY, seed])``; printed by ``rulelang.printer``.
    """
    from rulelang.ast import Header, RuleSet
    from rulelang.parser import read_text
    from rulelang.printer import format_rule_set
    from zeigler.population import random_rule, seed_variables
    from zeigler.robot_schema import robot_schema
    from zeigler.species import parse_robot_source

    schema = robot_schema()
    seed_rules = [
        r for f in seed_files for r in parse_robot_source(read_text(f), str(f), schema).rules
    ]
    sensors, actions = seed_variables(seed_rules, schema)
    rng = np.random.default_rng(np.random.SeedSequence([RANDOM_SET_ENTROPY, seed]))
    rules = [random_rule(schema, rng, sensors=sensors, actions=actions) for _ in range(size)]
    text = format_rule_set(RuleSet(tuple(rules), Header("random", "combined")))
    head = f"# {size} random rules (scripts/make_results.py, generator seed {seed})\n"
    write_atomic(path, head + text)


# -- runs ----------------------------------------------------------------------------------


def read_history(run_dir: Path) -> list[dict[str, Any]]:
    path = run_dir / "history.jsonl"
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise ResultsError(f"{path}: cannot read the run's history: {e}") from None
    lines = []
    for n, line in enumerate(text.splitlines(), 1):
        if line.strip():
            try:
                lines.append(json.loads(line))
            except json.JSONDecodeError:
                raise ResultsError(f"{path}:{n}: not a JSON line") from None
    return lines


def curve_data(lines: Iterable[Mapping[str, Any]]) -> dict[str, dict[str, list[Any]]]:
    """Per species (first appearance order): generation, training CR, best-so-far CR, accepted."""
    out: dict[str, dict[str, list[Any]]] = {}
    for line in lines:
        c = out.setdefault(
            str(line["species"]), {"generation": [], "cr": [], "best_cr": [], "accepted": []}
        )
        c["generation"].append(int(line["generation"]))
        c["cr"].append(_num(line.get("cr")))
        c["best_cr"].append(_num(line.get("best_cr")))
        c["accepted"].append(bool(line.get("accepted")))
    return out


def _num(x: Any) -> float | None:
    return None if x is None else round(float(x), 4)


def curve_lines(curves: Mapping[str, Mapping[str, Sequence[Any]]]) -> list[dict[str, Any]]:
    """History lines again (for ``zeigler.curves.plot_curves``) from :func:`curve_data`."""
    lines = []
    for name, c in curves.items():
        for g, cr, best in zip(c["generation"], c["cr"], c["best_cr"], strict=True):
            lines.append(
                {
                    "species": name,
                    "generation": g,
                    "cr": math.nan if cr is None else cr,
                    "best_cr": math.nan if best is None else best,
                }
            )
    return lines


def evolve_run(
    runs_root: Path, seed: int, generations: int, workers: int, reuse: bool
) -> dict[str, Any]:
    """One ``zeigler evolve`` of the seed files, measured; reused only with ``reuse``."""
    name = f"seed{seed}-g{generations}"
    run_dir = runs_root / name
    record = runs_root / f"{name}.json"
    argv = zeigler_argv("evolve", *SEED_FILES, "--seed", str(seed))
    argv += ["--generations", str(generations), "--out", str(run_dir), "--quiet"]
    if workers != 1:
        argv += ["--workers", str(workers)]
    if reuse and record.is_file():
        rec: dict[str, Any] = json.loads(record.read_text(encoding="utf-8"))
        rec["reused"] = True
        return rec
    if run_dir.exists():
        raise ResultsError(
            f"{run_dir}: exists already (a run this script did not finish?); remove it or "
            "give another --runs (--reuse reuses only runs it finished)"
        )
    log = runs_root / f"{name}.log"
    print(f"[make_results] {shown(argv)}", file=sys.stderr, flush=True)
    code, cost = run_measured(argv, log)
    if code != 0:
        tail = log.read_text(encoding="utf-8", errors="replace")[-2000:]
        raise ResultsError(f"{shown(argv)} failed (exit {code}):\n{tail}")
    curves = curve_data(read_history(run_dir))
    species = [s for s in curves if s != COLLABORATION]
    for s in [*species, COLLABORATION]:
        if not (run_dir / f"{s}.rule").is_file():
            raise ResultsError(f"{run_dir}: the run wrote no {s}.rule")
    done = max(curves[COLLABORATION]["generation"], default=0)
    if done != generations:
        raise ResultsError(f"{run_dir}: {done} generations in history.jsonl, not {generations}")
    rec = {
        "name": name,
        "seed": seed,
        "generations": generations,
        "dir": str(run_dir),
        "command": shown(argv),
        "species": species,
        "cost": asdict(cost),
        "curves": curves,
        "reused": False,
    }
    write_atomic(record, json.dumps(rec, sort_keys=True) + "\n")
    return rec


def avoid_learning(seed_file: str, seeds: Sequence[int], generations: int) -> dict[str, Any]:
    """``bench/avoid_learning.py --json`` for one seed file (issue 5), with its wall time."""
    argv = [sys.executable, AVOID_BENCH, "--json", "--seed-file", seed_file, "--seeds"]
    argv += [str(s) for s in seeds] + ["--generations", str(generations)]
    print(f"[make_results] {shown(argv)}", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    out = run_checked(argv)
    try:
        data: dict[str, Any] = json.loads(out.strip().splitlines()[-1])
    except (json.JSONDecodeError, IndexError):
        raise ResultsError(f"{shown(argv)}: no JSON on stdout") from None
    data["command"] = shown(argv)
    data["seed_file"] = seed_file
    data["wall_s"] = time.perf_counter() - t0
    return data


# -- the machine ---------------------------------------------------------------------------


def machine() -> dict[str, Any]:
    """Cores, CPU model, memory, versions and code revision of this measurement."""
    info: dict[str, Any] = {
        "nproc": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "platform": platform.platform(),
        "cpu": None,
        "mem_gib": None,
        "commit": None,
        "dirty": None,
    }
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                info["cpu"] = line.split(":", 1)[1].strip()
                break
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                info["mem_gib"] = round(int(line.split()[1]) / 1024**2, 1)
    except (OSError, ValueError, IndexError):
        pass
    git = shutil.which("git")
    if git:
        env = {**os.environ, "GIT_OPTIONAL_LOCKS": "0"}  # read only: never touch the index
        head = subprocess.run(
            [git, "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
        )
        if head.returncode == 0:
            info["commit"] = head.stdout.strip()
            st = subprocess.run(
                [git, "status", "--porcelain", "--untracked-files=no"],
                cwd=ROOT,
                capture_output=True,
                text=True,
                env=env,
            )
            info["dirty"] = bool(st.stdout.strip()) if st.returncode == 0 else None
    return info


# -- measuring everything ------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Settings:
    generations: int
    default_generations: int
    seeds: tuple[int, ...]
    full_seed: int
    full: bool
    maps: int
    map_seed: int
    densities: tuple[float, ...]
    workers: int
    avoid: bool
    avoid_seeds: tuple[int, ...]
    avoid_generations: int


def measure(s: Settings, runs_root: Path, reuse: bool, command: str) -> dict[str, Any]:
    """Every run and evaluation of the page, as one JSON-able dict (see :func:`render`)."""
    runs_root.mkdir(parents=True, exist_ok=True)
    started = datetime.now(UTC)
    load_start = os.getloadavg()
    runs = [
        evolve_run(runs_root, seed, s.default_generations, s.workers, reuse) for seed in s.seeds
    ]
    full = None
    if s.full:
        same = [r for r in runs if (r["seed"], r["generations"]) == (s.full_seed, s.generations)]
        full = (
            same[0] if same else evolve_run(runs_root, s.full_seed, s.generations, s.workers, reuse)
        )
        if not same:
            runs.append(full)
    full_name = full["name"] if full else None

    rows: list[Row] = [
        Row("reactive", "reactive baseline", "reactive", None, None, ("--baseline", "reactive")),
        Row("random-baseline", "random baseline", "random-baseline", None, None,
            ("--baseline", "random")),
        Row("seeds", "seed files jointly", "seed-files", None,
            sum(count_rules(ROOT / f) for f in SEED_FILES), SEED_FILES),
    ]  # fmt: skip
    for r in runs:
        run_dir = Path(r["dir"])
        for sp in r["species"]:
            path = run_dir / f"{sp}.rule"
            rows.append(
                Row(f"{r['name']}:{sp}", f"{sp} alone", "species", r["name"], count_rules(path),
                    (str(path),))
            )  # fmt: skip
        size = count_rules(run_dir)
        rows.append(
            Row(f"{r['name']}:{COLLABORATION}", "collaboration", "collaboration", r["name"],
                size, (str(run_dir),))
        )  # fmt: skip
        rand = runs_root / f"random-{r['name']}.rule"
        random_rule_file(rand, size, r["seed"], [ROOT / f for f in SEED_FILES])
        rows.append(
            Row(f"{r['name']}:random-set", "random rule set of the same size", "random-set",
                r["name"], size, (str(rand),))
        )  # fmt: skip

    evals: dict[str, dict[str, dict[str, Any]]] = {row.key: {} for row in rows}
    print(f"[make_results] {len(rows)} controllers on {s.maps} maps", file=sys.stderr, flush=True)
    default_density: float | None = None
    for row in rows:
        ev = evaluate(row.controller, s.maps, s.map_seed, None)
        default_density = ev.density
        evals[row.key][density_key(ev.density)] = asdict(ev)
    assert default_density is not None  # rows is never empty
    for d in s.densities:
        if math.isclose(d, default_density):
            continue
        print(f"[make_results] density {d:g}", file=sys.stderr, flush=True)
        for row in rows:
            ev = evaluate(row.controller, s.maps, s.map_seed, d)
            evals[row.key][density_key(ev.density)] = asdict(ev)

    avoid = None
    if s.avoid:
        avoid = [
            avoid_learning(f, s.avoid_seeds, s.avoid_generations)
            for f in (WEAK_AVOID_SEED, SEED_FILES[0])
        ]
    return {
        "format": FORMAT,
        "command": command,
        "date": started.strftime("%Y-%m-%d %H:%M UTC"),
        "finished": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": {
            **machine(),
            "load_start": [round(x, 2) for x in load_start],
            "load_end": [round(x, 2) for x in os.getloadavg()],
        },
        "settings": asdict(s),
        "default_density": default_density,
        "densities": sorted({default_density, *s.densities}),
        "runs": runs,
        "full_run": full_name,
        "rows": [asdict(row) for row in rows],
        "evals": evals,
        "avoid": avoid,
    }


def density_key(d: float) -> str:
    return f"{d:.4g}"


# -- rendering -----------------------------------------------------------------------------


def pct(x: float) -> str:
    return f"{100 * x:.1f}%"


def interval(ev: Mapping[str, Any]) -> str:
    return f"{100 * ev['ci_low']:.1f}–{100 * ev['ci_high']:.1f}"


def pp(x: float) -> str:
    """A difference of two rates in percentage points, signed."""
    return f"{100 * x:+.1f} pp"


def failures(ev: Mapping[str, Any]) -> str:
    """The episodes that failed, by reason (``zeigler run --json``'s ``failures``)."""
    f = ev.get("failures")
    if not isinstance(f, Mapping):
        return "—"
    return " / ".join(str(f.get(k, 0)) for k in ("collision", "lost", "too_close"))


def table(header: Sequence[str], body: Iterable[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in body]
    return "\n".join(lines)


class Results:
    """Read access to a :func:`measure` dict: rows, evaluations, runs."""

    def __init__(self, data: Mapping[str, Any]) -> None:
        if data.get("format") != FORMAT:
            raise ResultsError(f"not a results file of format {FORMAT!r}")
        self.data = data
        self.rows = [Row(**{**r, "controller": tuple(r["controller"])}) for r in data["rows"]]
        self.d0 = density_key(float(data["default_density"]))
        self.runs: list[dict[str, Any]] = list(data["runs"])
        self.full: str | None = data.get("full_run")
        g = int(data["settings"]["default_generations"])
        self.default_runs = [r for r in self.runs if r["generations"] == g]

    def ev(self, key: str, density: str | None = None) -> dict[str, Any]:
        return dict(self.data["evals"][key][density or self.d0])

    def rate(self, key: str, density: str | None = None) -> float:
        return float(self.ev(key, density)["success_rate"])

    def run(self, name: str) -> dict[str, Any]:
        return next(r for r in self.runs if r["name"] == name)

    def run_label(self, name: str | None) -> str:
        if name is None:
            return "—"
        r = self.run(name)
        return f"seed {r['seed']}, {r['generations']} gen."

    def keys(self, kind: str, runs: Sequence[Mapping[str, Any]]) -> list[str]:
        names = {r["name"] for r in runs}
        return [row.key for row in self.rows if row.kind == kind and row.run in names]

    def mean_rate(self, keys: Sequence[str], density: str | None = None) -> float:
        return float(np.mean([self.rate(k, density) for k in keys]))


def section_header(res: Results) -> str:
    d = res.data
    m = d["machine"]
    code = f"commit `{m['commit']}`" if m.get("commit") else "an unknown commit"
    if m.get("dirty"):
        code += " with uncommitted changes"
    return "\n".join(
        [
            "# Results",
            "",
            "<!-- Generated by scripts/make_results.py: edits here are lost; change the script -->",
            f"Generated by `scripts/make_results.py` on {d['date']} (finished {d['finished']}),",
            f"from {code}, with:",
            "",
            "```",
            d["command"],
            "```",
            "",
            f"Machine: {m.get('nproc')} cores available ({m.get('cpu') or 'unknown CPU'}), "
            f"{m.get('mem_gib')} GiB, {m.get('platform')}; Python {m['python']}, numpy "
            f"{m['numpy']}; load average (1, 5, 15 min) {_load(m['load_start'])} at the start, "
            f"{_load(m['load_end'])} at the end (the machine is shared, so wall times vary).",
        ]
    )


def _load(xs: Sequence[float]) -> str:
    return ", ".join(f"{x:.2f}" for x in xs)


def section_heldout(res: Results) -> str:
    s = res.data["settings"]
    d0 = float(res.data["default_density"])
    out = [
        "## Coevolution on the combined task (the dissertation's §4.4.2)",
        "",
        f"Two species seeded from `{SEED_FILES[0]}` and `{SEED_FILES[1]}` evolve side by side "
        "(SPEC §6, `zeigler evolve`, its defaults), the collaboration merged from them evolving "
        f"with them. The main job: {s['default_generations']} generations for run seeds "
        + ", ".join(str(x) for x in s["seeds"])
        + (
            f"; the full experiment: {s['generations']} generations, run seed {s['full_seed']}."
            if res.full
            else "; the full experiment was not run (`--no-full` or `--quick`)."
        ),
        "",
        f"Every controller is scored on the same **{s['maps']} held-out combined-task maps** "
        f"(`zeigler run … --task combined --maps {s['maps']} --seed {s['map_seed']} --json`; "
        "a `SeedSequence` spawn key no training or re-test problem uses, SPEC D10) at the "
        f"simulator's default obstacle density {d0:g}. Success: MAX_STEP steps without a "
        "collision and without losing the object, ending far enough from the start (SPEC §4, "
        "D9); the interval is the 95% Wilson interval `zeigler run` prints; "
        "payoff is the SPEC §4 payoff (0..1). Several rule files run jointly, merged as "
        "`zeigler evolve` merges: a contradiction goes to the fitter file on the combined task "
        "(`zeigler run` measures it on 50 maps apart from the held-out ones). The random rule "
        "sets are "
        "`zeigler.population.random_rule`'s (as in a first population) over the seed files' "
        "variables, as many as the collaboration has rules, one set per run.",
        "",
        "Commands (RUN = a run directory, kept under "
        f"`{_relative(str(Path(res.runs[0]['dir']).parent)) if res.runs else 'runs/'}`; "
        "RANDOM.rule = its random rule set, written there):",
        "",
        "```",
    ]
    first = res.runs[0] if res.runs else None
    if first:
        out += ["# the main job (and --seed N for the other runs)", _runless(first["command"], res)]
    for row in res.rows:
        if row.run not in (None, first and first["name"]):
            continue
        argv = run_argv(row.controller, s["maps"], s["map_seed"], None)
        out += [f"# {row.label}", _runless(shown(argv), res)]
    out += [
        "# and the same with --density D",
        "```",
        "",
        f"### Held-out success at density {d0:g}",
        "",
    ]
    body = []
    for row in res.rows:
        ev = res.ev(row.key)
        label = f"**{row.label}**" if row.kind == "collaboration" else row.label
        body.append(
            [
                label,
                res.run_label(row.run),
                "—" if row.rules is None else str(row.rules),
                pct(ev["success_rate"]),
                interval(ev),
                f"{ev['mean_payoff']:.3f}",
                failures(ev),
            ]
        )
    out.append(
        table(
            [
                "controller",
                "run",
                "rules",
                "success",
                "95% interval",
                "mean payoff",
                "failed: collision / lost / too close",
            ],
            body,
        )
    )
    if len(res.default_runs) > 1:
        runs = res.default_runs
        out += [
            "",
            f"Means over the {len(runs)} runs of {s['default_generations']} generations "
            "(min–max over runs):",
            "",
        ]
        body = []
        for kind, label in _run_kinds(res):
            keys = _kind_keys(res, kind, label, runs)
            rates = [res.rate(k) for k in keys]
            pays = [res.ev(k)["mean_payoff"] for k in keys]
            body.append(
                [
                    label,
                    f"{pct(float(np.mean(rates)))} ({pct(min(rates))}–{pct(max(rates))})",
                    f"{np.mean(pays):.3f}",
                ]
            )
        out.append(table(["controller", "mean success", "mean payoff"], body))
    return "\n".join(out)


def _runless(command: str, res: Results) -> str:
    """``command`` with the run directories written RUN and the random sets RANDOM.rule."""
    if res.runs:
        r = res.runs[0]
        rand = str(Path(r["dir"]).parent / f"random-{r['name']}.rule")
        command = command.replace(_relative(rand), "RANDOM.rule")
        command = command.replace(_relative(r["dir"]), "RUN")
    return command


def _run_kinds(res: Results) -> list[tuple[str, str]]:
    """(kind, label) of the per-run rows, species by name."""
    species = res.default_runs[0]["species"] if res.default_runs else []
    return [
        *(("species", f"{sp} alone") for sp in species),
        ("collaboration", "collaboration"),
        ("random-set", "random rule set of the same size"),
    ]


def _kind_keys(res: Results, kind: str, label: str, runs: Sequence[Mapping[str, Any]]) -> list[str]:
    keys = res.keys(kind, runs)
    if kind == "species":
        keys = [k for k in keys if k.endswith(":" + label.split(" ")[0])]
    return keys


def section_says(res: Results) -> str:
    """'What the numbers say': every sentence computed from the numbers."""
    s = res.data["settings"]
    react = res.rate("reactive")
    sf = res.rate("seeds")
    out = ["### What the numbers say", ""]
    runs = res.default_runs
    if runs:
        first = runs[0]
        c = res.rate(f"{first['name']}:{COLLABORATION}")
        cev = res.ev(f"{first['name']}:{COLLABORATION}")
        rev = res.ev("reactive")
        overlap = cev["ci_low"] <= rev["ci_high"] and rev["ci_low"] <= cev["ci_high"]
        target = "meets" if c - react >= 0.10 else "does not meet"
        out.append(
            f"- The collaboration of the main job (run seed {first['seed']}, "
            f"{first['generations']} generations) succeeds on {pct(c)} of the maps, the reactive "
            f"baseline on {pct(react)}: {pp(c - react)}; the 95% intervals "
            f"{'overlap' if overlap else 'do not overlap'}. Issue 6 asks for at least +10 pp: "
            f"this {target} it."
        )
        ckeys = res.keys("collaboration", runs)
        rates = [res.rate(k) for k in ckeys]
        beat = [r["seed"] for r, k in zip(runs, ckeys, strict=True) if res.rate(k) > sf]
        text = (
            f"- The seed files score {pct(sf)} jointly. The collaboration beats that "
            f"in {len(beat)} of {len(runs)} run{'s' if len(runs) != 1 else ''}"
            + (
                f" (run seed{'s' if len(beat) != 1 else ''} {', '.join(map(str, beat))})"
                if beat
                else ""
            )
        )
        if len(runs) > 1:
            mean = float(np.mean(rates))
            text += (
                f"; over the runs it averages {pct(mean)} ({pct(min(rates))}–{pct(max(rates))}), "
                f"{pp(mean - sf)} against the seed files and {pp(mean - react)} against the "
                "reactive baseline"
            )
        out.append(text + ".")
        diffs_sp, diffs_rand = [], []
        for r in runs:
            best_sp = max(res.rate(f"{r['name']}:{sp}") for sp in r["species"])
            collab = res.rate(f"{r['name']}:{COLLABORATION}")
            diffs_sp.append(collab - best_sp)
            diffs_rand.append(collab - res.rate(f"{r['name']}:random-set"))
        out.append(
            "- Against the better of its own species alone the collaboration gains "
            f"{_pp_range(diffs_sp)}; against a random rule set of its size "
            f"{_pp_range(diffs_rand)} (per run, min–max)."
        )
    if res.full:
        fr = res.run(res.full)
        fc = res.rate(f"{fr['name']}:{COLLABORATION}")
        text = (
            f"- The full experiment ({fr['generations']} generations, run seed {fr['seed']}): "
            f"collaboration {pct(fc)}, {pp(fc - react)} against the reactive baseline"
        )
        ref = [r for r in runs if r["seed"] == fr["seed"] and r["name"] != fr["name"]]
        if ref:
            rc = res.rate(f"{ref[0]['name']}:{COLLABORATION}")
            text += f", {pp(fc - rc)} against the same seed after {ref[0]['generations']}"
        out.append(text + ".")
    dens = [density_key(d) for d in res.data["densities"]]
    if len(dens) > 1 and runs:
        ckeys = res.keys("collaboration", runs)
        parts = [
            f"{float(d):g}: {pp(res.mean_rate(ckeys, d) - res.rate('reactive', d))}" for d in dens
        ]
        out.append(
            "- Collaboration (mean over the runs) minus reactive baseline by density: "
            + "; ".join(parts)
            + "."
        )
    out.append(
        f"- All on {s['maps']} maps: an interval half-width of "
        f"{_half_width(res):.1f} points at the collaboration's rate, so smaller differences "
        "are within the noise of the map sample."
    )
    return "\n".join(out)


def _pp_range(xs: Sequence[float]) -> str:
    if min(xs) == max(xs):
        return pp(xs[0])
    return f"{pp(min(xs))} to {pp(max(xs))}"


def _half_width(res: Results) -> float:
    keys = res.keys("collaboration", res.runs)
    ev = res.ev(keys[0]) if keys else res.ev("reactive")
    return 50 * (ev["ci_high"] - ev["ci_low"])


def section_densities(res: Results, pictures: Path, out_dir: Path) -> str:
    dens = [density_key(d) for d in res.data["densities"]]
    if len(dens) < 2:
        return ""
    s = res.data["settings"]
    lines = [
        "### Across obstacle densities",
        "",
        f"The same {s['maps']} maps (`--density D`; the default is {float(res.d0):g}). "
        "Success (95% interval"
        + (
            f"; for means over the {len(res.default_runs)} runs of "
            f"{s['default_generations']} generations, min–max over the runs)."
            if len(res.default_runs) > 1
            else ")."
        ),
        "",
    ]
    groups = density_groups(res)
    body = []
    for label, keys, _ in groups:
        cells = []
        for d in dens:
            if len(keys) == 1:
                ev = res.ev(keys[0], d)
                cells.append(f"{pct(ev['success_rate'])} ({interval(ev)})")
            else:
                rates = [res.rate(k, d) for k in keys]
                cells.append(f"{pct(float(np.mean(rates)))} ({pct(min(rates))}–{pct(max(rates))})")
        body.append([label, *cells])
    head = ["controller", *(f"density {float(d):g}" for d in dens)]
    lines.append(table(head, body))
    lines += ["", "Mean payoff:", ""]
    body = []
    for label, keys, _ in groups:
        body.append(
            [label, *(f"{np.mean([res.ev(k, d)['mean_payoff'] for k in keys]):.3f}" for d in dens)]
        )
    lines.append(table(head, body))
    pic = pictures / "density.png"
    plot_densities(res, groups, pic)
    lines += ["", f"![success by density]({_rel(pic, out_dir)})"]
    return "\n".join(lines)


def density_groups(res: Results) -> list[tuple[str, list[str], bool]]:
    """(label, row keys, drawn in the picture) of the density table: controllers, run means."""
    groups = [(r.label, [r.key], True) for r in res.rows if r.run is None]
    runs = res.default_runs
    g = res.data["settings"]["default_generations"]
    for kind, label in _run_kinds(res):
        keys = _kind_keys(res, kind, label, runs)
        if len(runs) > 1:
            groups.append((f"{label}, mean of {len(runs)} runs", keys, True))
            if kind == "collaboration":
                groups += [
                    (f"collaboration, seed {r['seed']}, {g} gen.", [f"{r['name']}:{kind}"], False)
                    for r in runs
                ]
        elif keys:
            groups.append((f"{label}, {res.run_label(runs[0]['name'])}", keys, True))
    if res.full and res.full not in {r["name"] for r in runs}:
        fr = res.run(res.full)
        for kind, label in _run_kinds(res):
            keys = _kind_keys(res, kind, label, [fr])
            groups.append((f"{label}, {res.run_label(fr['name'])}", keys, kind == COLLABORATION))
    return groups


def _rel(path: Path, out_dir: Path) -> str:
    return Path(os.path.relpath(path, out_dir)).as_posix()


def _figure(rows: int, cols: int, size: tuple[float, float]) -> Any:
    try:
        import matplotlib

        matplotlib.use("Agg")
        from matplotlib.figure import Figure
    except ImportError as e:
        raise ResultsError("the pictures need matplotlib: pip install 'zeigler[plot]'") from e
    fig = Figure(figsize=size, dpi=100)
    return fig, fig.subplots(rows, cols, squeeze=False)


def save_figure(fig: Any, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}-", suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, format="png", metadata={"Software": None})
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def plot_densities(res: Results, groups: Sequence[tuple[str, list[str], bool]], path: Path) -> None:
    fig, axes = _figure(1, 1, (8, 4.5))
    ax = axes[0][0]
    dens = [density_key(d) for d in res.data["densities"]]
    xs = [float(d) for d in dens]
    full = res.run_label(res.full) if res.full else None
    for label, keys, plotted in groups:
        if not plotted:
            continue
        rates = np.array([[100 * res.rate(k, d) for d in dens] for k in keys])
        style: dict[str, Any] = {}
        if label.startswith(COLLABORATION):
            style = {
                "linewidth": 2.2,
                "color": "black",
                "linestyle": "--" if full and label.endswith(full) else "-",
            }
        (line,) = ax.plot(xs, rates.mean(axis=0), marker="o", label=label, **style)
        if len(keys) > 1:
            ax.fill_between(
                xs, rates.min(axis=0), rates.max(axis=0), color=line.get_color(), alpha=0.15
            )
    ax.set_xlabel("obstacle density")
    ax.set_ylabel(f"success on {res.data['settings']['maps']} held-out maps (%)")
    ax.set_ylim(0, 100)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title("combined task: success by obstacle density (band: min–max over runs)")
    fig.tight_layout()
    save_figure(fig, path)


def curve_names(runs: Sequence[Mapping[str, Any]]) -> list[str]:
    """The runs' species in their order, then the collaboration (JSON sorts the curves' keys)."""
    names: list[str] = []
    for r in runs:
        names += [n for n in [*r["species"], COLLABORATION] if n not in names]
    return names


def plot_learning(runs: Sequence[Mapping[str, Any]], path: Path, title: str) -> None:
    """Best-so-far CR per species and the collaboration: each run thin, mean bold, min–max band."""
    names = curve_names(runs)
    fig, axes = _figure(1, len(names), (4.2 * len(names), 4.0))
    for ax, name in zip(axes[0], names, strict=True):
        series = []
        for r in runs:
            c = r["curves"].get(name)
            if not c:
                continue
            best = [math.nan if b is None else b for b in c["best_cr"]]
            ax.plot(c["generation"], best, linewidth=0.8, alpha=0.6, label=f"seed {r['seed']}")
            series.append(dict(zip(c["generation"], best, strict=True)))
        gens = sorted(set().union(*series)) if series else []
        if len(series) > 1:
            grid = np.array([[s.get(g, math.nan) for g in gens] for s in series])
            ax.plot(gens, np.nanmean(grid, axis=0), color="black", linewidth=2, label="mean")
            ax.fill_between(
                gens, np.nanmin(grid, axis=0), np.nanmax(grid, axis=0), color="grey", alpha=0.2
            )
        ax.set_title(name)
        ax.set_xlabel("generation")
        ax.set_ylim(0, 100)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    axes[0][0].set_ylabel("best-so-far CR (training, re-tested)")
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path)


def section_curves(res: Results, pictures: Path, out_dir: Path) -> str:
    out = ["### Learning curves", ""]
    runs = res.default_runs
    if runs:
        g = runs[0]["generations"]
        pic = pictures / "curves.png"
        plot_learning(runs, pic, f"best-so-far CR, {len(runs)} run(s) of {g} generations")
        out += [
            "Best-so-far CR per generation (the accepted set's re-test CR, pooled over the "
            "challenges it survived: docs/fidelity.md D10), from each run's `history.jsonl`; "
            "thin lines: runs, bold: their mean, band: min–max:",
            "",
            f"![learning curves]({_rel(pic, out_dir)})",
            "",
        ]
    if res.full:
        fr = res.run(res.full)
        pic = pictures / "curves-full.png"
        from zeigler.curves import plot_curves

        plot_curves(
            curve_lines({n: fr["curves"][n] for n in curve_names([fr]) if n in fr["curves"]}),
            pic,
            title=f"full experiment: {fr['generations']} generations, run seed {fr['seed']}",
        )
        out += [
            "The full experiment (thin lines: each generation's training CR):",
            "",
            f"![learning curves of the full run]({_rel(pic, out_dir)})",
            "",
        ]
    body = []
    names = curve_names(res.runs)
    for r in res.runs:
        cells = [res.run_label(r["name"])]
        for n in names:
            c = r["curves"].get(n)
            if not c or not c["best_cr"]:
                cells.append("—")
                continue
            first, last = c["best_cr"][0], c["best_cr"][-1]
            acc = [g for g, a in zip(c["generation"], c["accepted"], strict=True) if a]
            cells.append(
                f"{_cr(first)} → {_cr(last)} (accepted {len(acc)}×, last in gen. "
                f"{acc[-1] if acc else '—'})"
            )
        body.append(cells)
    out += [
        "Best-so-far CR, first generation → last (training scale):",
        "",
        table(["run", *names], body),
    ]
    return "\n".join(out)


def _cr(x: float | None) -> str:
    return "—" if x is None else f"{x:.1f}"


def section_cost(res: Results) -> str:
    out = [
        "### What a run costs",
        "",
        "Each `zeigler evolve` measured from outside: wall time; CPU time (user + system) "
        "and peak resident memory (`ru_maxrss`) of the child from `os.wait4`; the largest "
        f"RSS of its process tree sampled every {SAMPLE_S:g} s; the 1-minute load average "
        "before and after.",
        "",
    ]
    body = []
    for r in res.runs:
        c = r["cost"]
        cpu = c["user_s"] + c["sys_s"]
        body.append(
            [
                res.run_label(r["name"]) + (" (reused)" if r.get("reused") else ""),
                f"{c['wall_s']:.1f}",
                f"{cpu:.1f}",
                f"{cpu / c['wall_s']:.2f}" if c["wall_s"] > 0 else "—",
                f"{c['maxrss_mib']:.0f}",
                f"{c['tree_rss_mib']:.0f}",
                f"{c['load_before']:.2f} → {c['load_after']:.2f}",
            ]
        )
    out.append(
        table(
            ["run", "wall s", "CPU s", "CPU / wall", "peak RSS MiB", "tree RSS MiB", "load"],
            body,
        )
    )
    if res.full:
        fr = res.run(res.full)
        ref = [r for r in res.default_runs if r["seed"] == fr["seed"] and r is not fr]
        fc = fr["cost"]
        text = (
            f"\nThe full experiment ({fr['generations']} generations): **{fc['wall_s']:.0f} s** "
            f"wall ({fc['wall_s'] / 60:.1f} min), {fc['user_s'] + fc['sys_s']:.0f} s CPU, "
            f"**peak memory {fc['maxrss_mib']:.0f} MiB**"
        )
        if ref:
            rc = ref[0]["cost"]
            ratio_g = fr["generations"] / ref[0]["generations"]
            text += (
                f"; {fc['wall_s'] / rc['wall_s']:.1f}× the wall time and "
                f"{fc['maxrss_mib'] / rc['maxrss_mib']:.2f}× the memory of the "
                f"{ref[0]['generations']}-generation run of the same seed "
                f"({ratio_g:g}× the generations)"
            )
        out.append(text + ".")
    return "\n".join(out)


# -- the avoid-learning section (issue 5) -------------------------------------------------


def section_avoid(avoid: Sequence[Mapping[str, Any]]) -> str:
    first = avoid[0]
    cfg = first["config"]
    rc, rs = first["reactive"]
    out = [
        "## Learning on the `avoid` task (one species, Zeigler's adaptive system)",
        "",
        "Does Zeigler's adaptive system learn? One species (SPEC §5, `ZeiglerConfig` as "
        f"`bench/avoid_learning.py` runs it: model {cfg['model']}, M = "
        f"{cfg['problem_space_size']}, P = {cfg['p_best']}, P_c = {cfg['p_random']}, "
        f"{cfg['problems']} training problems a generation, {cfg['retest_problems']}-problem "
        f"re-test, MUTATION = {cfg['mutation']}, strengths from {cfg['strength_from']}) is "
        f"seeded with a seed file plus random rules up to {cfg['max_population']}, trained on "
        "the `avoid` task "
        + (
            "with the simulator's distance-shaped payoff (`--payoff progress`)"
            if first["payoff"] == "progress"
            else f"with the {first['payoff']} payoff"
        )
        + f" and scored on **{first['held_out']} "
        "held-out maps** (SPEC D10) against its seed set, a random rule set of the same size "
        "and the hand-written reactive controller. CR is on the SPEC §4 payoff scale "
        "(100 × payoff); success is the share of held-out episodes that drove MAX_STEP steps "
        "without a collision and got far enough from the start (SPEC D9). On these maps the "
        f"**reactive controller scores CR {rc:.1f}, success {rs:.3f}**. Why learning is hard "
        "here: docs/fidelity.md (D7, D9-credit, First population).",
    ]
    for a in avoid:
        out += ["", *avoid_block(a)]
    return "\n".join(out)


def avoid_block(a: Mapping[str, Any]) -> list[str]:
    rc, _ = a["reactive"]
    sc, ss = a["seed_set"]
    g = a["generations"]
    runs = a["runs"]
    body = []
    for r in runs:
        ec, es = r["evolved"]
        nc, ns = r["random"]
        body.append(
            [
                str(r["seed"]),
                f"{r['first_best_cr']:.1f} → {r['final_best_cr']:.1f}",
                f"{ec:.1f} ({es:.3f})",
                f"{nc:.1f} ({ns:.3f})",
                f"{ec / rc:.2f}" if rc else "—",
                f"{r['seconds']:.0f}",
            ]
        )
    ev = np.array([r["evolved"] for r in runs])
    rn = np.array([r["random"] for r in runs])
    first = np.array([r["first_best_cr"] for r in runs])
    final = np.array([r["final_best_cr"] for r in runs])
    body.append(
        [
            "**mean**",
            f"{first.mean():.1f} → {final.mean():.1f}",
            f"**{ev[:, 0].mean():.1f}** ({ev[:, 1].mean():.3f})",
            f"{rn[:, 0].mean():.1f} ({rn[:, 1].mean():.3f})",
            f"{ev[:, 0].mean() / rc:.2f}" if rc else "—",
            "",
        ]
    )
    above = int(np.sum(ev[:, 0] > sc))
    gain = ev[:, 0] - sc
    over_random = ev[:, 0] - rn[:, 0]
    rose = final - first
    return [
        f"### Seed file `{a['seed_file']}`",
        "",
        f"Seed set: CR {sc:.1f}, success {ss:.3f} ({sc / rc:.2f} of the reactive controller)."
        if rc
        else f"Seed set: CR {sc:.1f}, success {ss:.3f}.",
        "",
        "```",
        a["command"],
        "```",
        "",
        f"{g} generations ({a['wall_s']:.0f} s for all runs):",
        "",
        table(
            [
                "run seed",
                f"best-so-far CR, generation 1 → {g} (training)",
                "evolved: held-out CR (success)",
                "random set of the same size",
                "evolved / reactive",
                "s",
            ],
            body,
        ),
        "",
        f"- Best-so-far CR rises by {rose.min():.1f} to {rose.max():.1f} points in {g} "
        f"generations (mean {first.mean():.1f} → {final.mean():.1f}).",
        f"- The evolved set beats its seed set (CR {sc:.1f}) in {above} of {len(runs)} runs "
        f"(by {gain.min():+.1f} to {gain.max():+.1f} points) and the random set of its size "
        f"in {int(np.sum(over_random > 0))} of {len(runs)} (by {over_random.min():+.1f} to "
        f"{over_random.max():+.1f}).",
        f"- Mean evolved CR {ev[:, 0].mean():.1f} against the reactive controller's {rc:.1f} "
        f"({ev[:, 0].mean() / rc:.2f} of it, a gap of {rc - ev[:, 0].mean():.1f} points); "
        f"success {ev[:, 1].mean():.3f} against {a['reactive'][1]:.3f}."
        if rc
        else "",
    ]


def previous_avoid_section(text: str) -> str | None:
    """The avoid-learning section of an earlier results.md (between markers, or by heading)."""
    if AVOID_START in text and AVOID_END in text:
        section = text.split(AVOID_START, 1)[1].split(AVOID_END, 1)[0].strip("\n")
        if section.startswith(KEPT_NOTE):  # kept once already: keep it, not the note
            section = section.split("\n", 1)[1] if "\n" in section else ""
        return section or None
    start = text.find(AVOID_HEADING)
    if start < 0:
        return None
    rest = text[start:]
    end = rest.find("\n## ", len(AVOID_HEADING))
    return (rest if end < 0 else rest[:end]).strip("\n")


# -- the page ------------------------------------------------------------------------------


def render(data: Mapping[str, Any], out: Path, pictures: Path, previous: str | None) -> str:
    """The whole results.md (drawing its pictures under ``pictures``)."""
    res = Results(data)
    out_dir = out.parent
    parts = [
        section_header(res),
        section_heldout(res),
        section_says(res),
        section_densities(res, pictures, out_dir),
        section_curves(res, pictures, out_dir),
        section_cost(res),
    ]
    if data.get("avoid"):
        avoid = section_avoid(data["avoid"])
    elif previous:
        avoid = KEPT_NOTE + "\n" + previous
    else:
        avoid = (
            f"{AVOID_HEADING} (one species, Zeigler's adaptive system)\n\n"
            "Not measured (`--skip-avoid` or `--quick`), and no earlier section to keep."
        )
    parts.append(f"{AVOID_START}\n{avoid}\n{AVOID_END}")
    return "\n\n".join(p for p in parts if p) + "\n"


def write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}-", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


# -- command line --------------------------------------------------------------------------


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog="make_results.py",
        description="Regenerate docs/results.md from measurements (zeigler evolve/run).",
        allow_abbrev=False,
    )
    ap.add_argument("--generations", type=_positive, help="the full experiment (default 800)")
    ap.add_argument(
        "--default-generations", type=_positive, help="the main job's runs (default 100)"
    )
    ap.add_argument("--seeds", type=_non_negative, nargs="+", help="run seeds (default 1 2 3 4)")
    ap.add_argument("--full-seed", type=_non_negative, default=1, help="seed of the full run")
    ap.add_argument("--no-full", action="store_true", help="skip the full experiment")
    ap.add_argument("--maps", type=_positive, help="held-out maps per evaluation (default 200)")
    ap.add_argument("--map-seed", type=_non_negative, default=1, help="seed of the held-out maps")
    ap.add_argument(
        "--densities", type=float, nargs="+", help="obstacle densities (default 0.05 .. 0.20)"
    )
    ap.add_argument("--workers", type=_positive, default=1, help="zeigler evolve --workers")
    ap.add_argument("--skip-avoid", action="store_true", help="keep the avoid section's text")
    ap.add_argument("--avoid-seeds", type=_non_negative, nargs="+", help="default 1 .. 8")
    ap.add_argument("--avoid-generations", type=_positive, help="default 50")
    ap.add_argument(
        "--quick",
        action="store_true",
        help="a tiny version: 3 generations, 10 maps, density 0.05, seed 1, no full run, "
        "no avoid runs (options given explicitly still win)",
    )
    ap.add_argument("--out", default=str(ROOT / "docs" / "results.md"), help="the page to write")
    ap.add_argument(
        "--pictures", help="folder of the pictures and results.json (default: OUT without .md)"
    )
    ap.add_argument("--runs", help="folder of the run directories (default runs/results-<time>)")
    ap.add_argument(
        "--reuse", action="store_true", help="reuse finished runs (and their costs) in --runs"
    )
    ap.add_argument(
        "--from-json", metavar="JSON", help="measure nothing: render the page from results.json"
    )
    return ap.parse_args(argv)


def _positive(text: str) -> int:
    n = int(text)
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, not {n}")
    return n


def _non_negative(text: str) -> int:
    n = int(text)
    if n < 0:
        raise argparse.ArgumentTypeError(f"must not be negative, not {n}")
    return n


def settings_from(args: argparse.Namespace) -> Settings:
    base = QUICK if args.quick else NORMAL

    def pick(name: str) -> Any:
        v = getattr(args, name)
        return base[name] if v is None else v

    densities = tuple(float(d) for d in pick("densities"))
    if any(not 0.0 <= d < 1.0 for d in densities):
        raise ResultsError(f"--densities must lie in [0, 1): {densities}")
    return Settings(
        generations=pick("generations"),
        default_generations=pick("default_generations"),
        seeds=tuple(pick("seeds")),
        full_seed=args.full_seed,
        full=not (args.no_full or args.quick),
        maps=pick("maps"),
        map_seed=args.map_seed,
        densities=densities,
        workers=args.workers,
        avoid=not (args.skip_avoid or args.quick),
        avoid_seeds=tuple(pick("avoid_seeds")),
        avoid_generations=pick("avoid_generations"),
    )


def previous_avoid_data(path: Path) -> Any:
    """The avoid-learning data of an earlier results.json (its ``avoid``, or what it kept
    itself), with the date it was measured; None when there is none."""
    if not path.is_file():
        return None
    old = json.loads(path.read_text(encoding="utf-8"))
    if old.get("avoid"):
        return {"measured": old.get("date"), "data": old["avoid"]}
    return old.get("avoid_kept")


def command_line(argv: Sequence[str]) -> str:
    return shlex.join([".venv/bin/python", "scripts/make_results.py", *argv])


def main(argv: Sequence[str] | None = None) -> int:
    """Measure (or read ``--from-json``), render, write; 2 on a failed measurement."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parse_args(argv)
    try:
        out = Path(args.out).resolve()
        pictures = Path(args.pictures).resolve() if args.pictures else out.with_suffix("")
        previous = None
        if out.is_file():
            previous = previous_avoid_section(out.read_text(encoding="utf-8"))
        if args.from_json:
            data = json.loads(Path(args.from_json).read_text(encoding="utf-8"))
        else:
            s = settings_from(args)
            stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
            runs = Path(args.runs) if args.runs else ROOT / "runs" / f"results-{stamp}"
            data = measure(s, runs.resolve(), args.reuse, command_line(argv))
        text = render(data, out, pictures, previous)
        if not data.get("avoid") and previous:
            # the kept section's numbers stay in results.json too (not silently dropped)
            data["avoid_kept"] = previous_avoid_data(pictures / "results.json")
        write_atomic(pictures / "results.json", json.dumps(data, indent=1, sort_keys=True) + "\n")
        write_atomic(out, text)
    except ZeiglerError as e:
        print(f"make_results: {e.format()}", file=sys.stderr)
        return 2
    except (OSError, json.JSONDecodeError) as e:
        print(f"make_results: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("make_results: interrupted; nothing written", file=sys.stderr)
        return 130
    print(f"[make_results] wrote {out} and {pictures}/", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
