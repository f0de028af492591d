"""Measurements for docs/results.md: runs of ``zeigler evolve`` with their cost, held-out
comparisons through ``zeigler compare``, and a run's collaboration at robot-step budgets.

Every held-out figure comes from the command line a user has (``zeigler compare …
--json``), so the page shows what a user would measure.
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
#: seconds between two samples of a child's memory
SAMPLE_S = 0.2


class ResultsError(RuntimeError):
    """A command the page needs failed."""


@dataclass(frozen=True, slots=True)
class Measured:
    """What one command cost: wall and CPU seconds, peak memory (MiB), load around it."""

    wall_s: float
    user_s: float
    sys_s: float
    peak_mib: float
    load_before: float
    load_after: float


def _rss_kib(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/status", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        pass
    return 0


def _descendants(pid: int) -> list[int]:
    """``pid`` and every process below it (from /proc; just ``pid`` without it)."""
    parents: dict[int, list[int]] = {}
    try:
        names = os.listdir("/proc")
    except OSError:
        return [pid]
    for name in names:
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat", encoding="ascii", errors="replace") as f:
                stat = f.read()
        except OSError:
            continue
        rest = stat[stat.rfind(")") + 2 :].split()
        if len(rest) > 1 and rest[1].isdigit():
            parents.setdefault(int(rest[1]), []).append(int(name))
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo.extend(parents.get(p, ()))
    return out


def run_measured(argv: Sequence[str], log: Path, *, cwd: Path = ROOT) -> Measured:
    """Run ``argv`` (output to ``log``) and measure it; a failure is a ResultsError."""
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
                peak = max(peak, sum(_rss_kib(p) for p in _descendants(proc.pid)))
                time.sleep(SAMPLE_S)
        except BaseException:
            proc.kill()
            proc.wait()
            raise
        wall = time.perf_counter() - t0
    code = os.waitstatus_to_exitcode(status)
    proc.returncode = code
    if code != 0:
        tail = log.read_text(errors="replace")[-2000:]
        raise ResultsError(f"exit {code}: {shlex.join(argv)}\n{tail}")
    return Measured(
        wall,
        ru.ru_utime,
        ru.ru_stime,
        max(peak, ru.ru_maxrss) / 1024.0,
        load_before,
        os.getloadavg()[0],
    )


def zeigler_argv(*args: str) -> list[str]:
    return [sys.executable, "-m", "zeigler", *args]


def zeigler_json(*args: str) -> dict[str, Any]:
    """``zeigler ARGS --json``'s object."""
    argv = zeigler_argv(*args, "--json")
    proc = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise ResultsError(f"exit {proc.returncode}: {shlex.join(argv)}\n{proc.stderr[-2000:]}")
    out: dict[str, Any] = json.loads(proc.stdout)
    return out


def compare(a: str, b: str, task: str, maps: int, seed: int) -> dict[str, Any]:
    """``zeigler compare A B --task … --maps … --seed …``: both rates, the discordant
    maps, McNemar's p, the difference with its interval."""
    return zeigler_json("compare", a, b, "--task", task, "--maps", str(maps), "--seed", str(seed))


def run_rate(spec: str, task: str, maps: int, seed: int) -> dict[str, Any]:
    """``zeigler run`` of a file, several files joined by ``+`` or ``baseline:NAME``,
    each map's success included."""
    args = ["run"]
    if spec.startswith("baseline:"):
        args += ["--baseline", spec.split(":", 1)[1]]
    else:
        args += [p for p in spec.split("+") if p]
    return zeigler_json(
        *args, "--task", task, "--maps", str(maps), "--seed", str(seed), "--per-map"
    )


@dataclass(frozen=True, slots=True)
class Run:
    """One ``zeigler evolve`` run: where it is, its command, what it cost."""

    path: str
    argv: tuple[str, ...]
    cost: Measured
    generations: int
    steps: int

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["argv"] = list(self.argv)
        return d

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> Run:
        return cls(
            str(d["path"]),
            tuple(d["argv"]),
            Measured(**d["cost"]),
            int(d["generations"]),
            int(d["steps"]),
        )


def history(run_dir: Path) -> list[dict[str, Any]]:
    """The run's ``history.jsonl`` lines."""
    text = (run_dir / "history.jsonl").read_text()
    return [json.loads(x) for x in text.splitlines() if x.strip()]


def total_steps(lines: Sequence[Mapping[str, Any]]) -> int:
    """Robot-steps of the whole run: every instance's generations and the merges."""
    return sum(int(x.get("steps", 0)) + int(x.get("merge_steps", 0)) for x in lines)


def evolve(files: Sequence[str], seed: int, out: Path, extra: Sequence[str] = ()) -> Run:
    """``zeigler evolve FILES --seed S --out OUT --quiet [EXTRA]``, measured."""
    argv = zeigler_argv("evolve", *files, "--seed", str(seed), "--out", str(out), "--quiet", *extra)
    cost = run_measured(argv, out.with_suffix(".log"))
    lines = history(out)
    gens = max((int(x["generation"]) for x in lines if x["species"] != "collaboration"), default=0)
    return Run(str(out), tuple(argv[2:]), cost, gens, total_steps(lines))


def at_budgets(run_dir: Path, budgets: Sequence[int]) -> dict[int, Path]:
    """The run's result as it stood when its robot-steps first reached each budget (the
    collaboration's best-so-far, or the only species'), written as rule files beside it.

    The history says what each step cost (a step's lines: each species' generation g
    and the collaboration's generation g - 1, with the merge made after the species'
    generation g - 1); the checkpoint's rule history says which set was best after
    which generation. A budget the run never reached is left out.
    """
    from rulelang.ast import Header, RuleSet
    from rulelang.printer import format_rule_set
    from zeigler.master import rule_from_json

    lines = history(run_dir)
    ck = json.loads((run_dir / "checkpoint.json").read_text())["coevolution"]
    collab = ck.get("collaboration")
    target = collab if collab is not None else next(iter(ck["species"].values()))
    name = "collaboration" if collab is not None else target["name"]
    species_steps: dict[int, int] = {}
    collab_steps: dict[int, int] = {}
    for x in lines:
        g = int(x["generation"])
        cost = int(x.get("steps", 0)) + int(x.get("merge_steps", 0))
        if x["species"] == "collaboration":
            collab_steps[g] = collab_steps.get(g, 0) + cost
        else:
            species_steps[g] = species_steps.get(g, 0) + cost
    steps = sorted(set(species_steps) | {g + 1 for g in collab_steps})
    cum, after = 0, []  # (robot-steps when step s is done, the generation of the result then)
    for s in steps:
        cum += species_steps.get(s, 0) + collab_steps.get(s - 1, 0)
        after.append((cum, s - 1 if collab is not None else s))
    entries = [(int(h["generation"]), h["rules"]) for h in target["history"]]
    seed_rules = target["seed"]["rules"]
    out: dict[int, Path] = {}
    for budget in budgets:
        done = [g for c, g in after if c <= budget]
        if not done or after[-1][0] < budget:
            continue
        g = done[-1]
        rules = seed_rules
        for eg, r in entries:
            if eg <= g:
                rules = r
        rs = RuleSet(tuple(rule_from_json(r) for r in rules), Header(name, target_task(target)))
        path = run_dir / f"at-{budget}.rule"
        path.write_text(format_rule_set(rs))
        out[budget] = path
    return out


def target_task(state: Mapping[str, Any]) -> str:
    seed = state.get("seed", {})
    return str(seed.get("task") or ("combined" if state.get("name") == "collaboration" else ""))
