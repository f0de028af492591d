"""Regenerate docs/results.md: the racing learner's held-out results, measured now.

Usage::

    .venv/bin/python scripts/make_results.py [--seeds 1 2 3 4 5 6 7 8] [--runs DIR]
        [--maps 1000] [--maps-seed 5] [--out docs/results.md] [--quick]

It runs (or, with ``--runs`` holding them already, reuses) the default ``zeigler evolve``
from the shipped seed files for each run seed, and from the weak seeds of
``bench/weak_seeds/`` (and ``bench/avoid_weak_seed.rule``); compares each result with
its own seeds and the reactive baseline on the same held-out maps (``zeigler compare``);
reads the CMA-ES baselines of ``experiments/results/cma_baselines.json``
(``experiments/cma_baselines.py``); and writes the page with its pictures under
``docs/results/``. ``--quick`` makes every run tiny (for the tests), and the page says so.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import platform
import statistics
import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results.measure import (
    ROOT,
    Run,
    at_budgets,
    compare,
    evolve,
    history,
    run_rate,
)

SHIPPED = ("rules/avoid.rule", "rules/track.rule")
WEAK_AVOID = (
    "bench/avoid_weak_seed.rule",
    "bench/weak_seeds/avoid_a.rule",
    "bench/weak_seeds/avoid_b.rule",
    "bench/weak_seeds/avoid_c.rule",
)
WEAK_PAIRS = tuple(
    (f"bench/weak_seeds/avoid_{x}.rule", f"bench/weak_seeds/track_{x}.rule") for x in "abc"
)
BUDGETS = (500_000, 1_000_000, 2_000_000, 5_000_000, 10_000_000, 20_000_000)
CMA = ROOT / "experiments" / "results" / "cma_baselines.json"
#: the page's picture, beside it
BUDGETS_PNG = "results/budgets.png"
QUICK = ("--generations", "2", "--problems", "20", "--retest", "20", "--episodes", "100")


# -- measuring --------------------------------------------------------------------------------


def measure(a: argparse.Namespace) -> dict[str, Any]:
    """Every run and every held-out figure the page shows (cached in RUNS/results.json)."""
    runs_dir = Path(a.runs)
    runs_dir.mkdir(parents=True, exist_ok=True)
    cache = runs_dir / "results.json"
    res: dict[str, Any] = json.loads(cache.read_text()) if cache.exists() else {}
    extra = QUICK if a.quick else ()

    def run(key: str, files: Sequence[str], seed: int) -> Run:
        out = runs_dir / key
        if key in res.get("runs", {}) and (out / "checkpoint.json").exists():
            return Run.from_json(res["runs"][key])
        print(f"evolve {key} …", flush=True)
        r = evolve(files, seed, out, extra)
        res.setdefault("runs", {})[key] = r.to_json()
        cache.write_text(json.dumps(res, indent=1))
        return r

    def cmp(key: str, x: str, y: str, task: str) -> dict[str, Any]:
        got = res.setdefault("compare", {})
        if key not in got:
            got[key] = compare(x, y, task, a.maps, a.maps_seed)
            cache.write_text(json.dumps(res, indent=1))
        return dict(got[key])

    seeds_jointly = "+".join(SHIPPED)
    for s in a.seeds:
        r = run(f"main-{s}", SHIPPED, s)
        cmp(f"main-{s}/seeds", r.path, seeds_jointly, "combined")
        cmp(f"main-{s}/reactive", r.path, "baseline:reactive", "combined")
        for budget, path in at_budgets(Path(r.path), BUDGETS).items():
            cmp(f"main-{s}/at-{budget}", str(path), "baseline:reactive", "combined")
    for f in WEAK_AVOID:
        key = f"weak-avoid-{Path(f).stem}"
        r = run(key, (f,), 1)
        cmp(f"{key}/seed", r.path, f, "avoid")
        cmp(f"{key}/reactive", r.path, "baseline:reactive", "avoid")
    for av, tr in WEAK_PAIRS:
        key = f"weak-pair-{Path(av).stem[-1]}"
        r = run(key, (av, tr), 1)
        cmp(f"{key}/seeds", r.path, f"{av}+{tr}", "combined")
        cmp(f"{key}/reactive", r.path, "baseline:reactive", "combined")
        for budget, path in at_budgets(Path(r.path), BUDGETS).items():
            cmp(f"{key}/at-{budget}", str(path), "baseline:reactive", "combined")
    if "baselines" not in res:
        res["baselines"] = {
            "reactive-combined": run_rate("baseline:reactive", "combined", a.maps, a.maps_seed),
            "seeds-combined": run_rate(seeds_jointly, "combined", a.maps, a.maps_seed),
        }
    res["machine"] = machine()
    cache.write_text(json.dumps(res, indent=1))
    return res


def machine() -> dict[str, Any]:
    try:
        import numpy as np

        numpy = np.__version__
    except ImportError:  # pragma: no cover - numpy is a dependency
        numpy = "?"
    import os

    return {
        "cores": len(os.sched_getaffinity(0))
        if hasattr(os, "sched_getaffinity")
        else os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": numpy,
        "load": os.getloadavg(),
    }


# -- the page ---------------------------------------------------------------------------------


def pct(x: float) -> str:
    return f"{100 * x:.1f}%"


def pp(x: float) -> str:
    return f"{100 * x:+.1f}"


def table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def side(c: Mapping[str, Any], k: str) -> str:
    s = c[k]
    return f"{pct(s['success_rate'])} ({100 * s['ci_low']:.1f}–{100 * s['ci_high']:.1f})"


def diff(c: Mapping[str, Any]) -> str:
    lo, hi = c["difference_ci"]
    return f"{pp(c['difference'])} ({pp(lo)} to {pp(hi)})"


def pvalue(p: float) -> str:
    return f"{p:.2g}" if p >= 1e-4 else "<0.0001"


def cma_at(budget: int) -> dict[str, list[float]]:
    """The CMA-ES baselines' held-out success at ``budget`` robot-steps, by learner."""
    if not CMA.exists():
        return {}
    d = json.loads(CMA.read_text())["success_by_target"]
    return {k: list(v[str(budget)].values()) for k, v in d.items() if str(budget) in v}


def render(res: Mapping[str, Any], a: argparse.Namespace, command: str) -> str:
    cmpd = res["compare"]
    runs = res["runs"]
    now = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
    ).stdout.strip()
    m = res["machine"]
    parts = [
        "# Results",
        "",
        "<!-- Generated by scripts/make_results.py: edits here are lost; change the script -->",
        f"Generated by `scripts/make_results.py` on {now} from commit `{commit}`, with:",
        "",
        "```",
        command,
        "```",
        "",
        f"Machine: {m['cores']} cores, {m['platform']}; Python {m['python']}, numpy "
        f"{m['numpy']}; load average {m['load'][0]:.2f} at the end (the machine is shared, so "
        "wall times vary).",
    ]
    if a.quick:
        parts += ["", "**Quick mode: tiny runs, for the tests only — not results.**"]
    parts += [
        "",
        f"Every figure is on the same **{a.maps} held-out maps** (`--maps {a.maps} --seed "
        f"{a.maps_seed}`: a `SeedSequence` spawn key no training, screening or confirmation "
        "problem uses, docs/design.md §7), at the default obstacle density. Two controllers "
        "are compared on the same maps (`zeigler compare A B --json`): the maps only one "
        "solves, McNemar's exact p, and the difference of the success rates with its 95% "
        "interval. Every run is the default `zeigler evolve` (the racing learner, "
        "docs/design.md §8) with only `--seed` (and `--out`, `--quiet`) given.",
    ]
    parts += section_main(a, runs, cmpd, res)
    parts += section_weak(runs, cmpd)
    parts += section_budgets(a, cmpd)
    parts += section_rules(a, runs)
    return "\n".join(parts) + "\n"


def section_main(
    a: argparse.Namespace, runs: Mapping[str, Any], cmpd: Mapping[str, Any], res: Mapping[str, Any]
) -> list[str]:
    rows, gains, rates, ok = [], [], [], 0
    for s in a.seeds:
        c = cmpd[f"main-{s}/seeds"]
        r = Run.from_json(runs[f"main-{s}"])
        gain = c["difference"]
        good = gain >= 0.05 and c["mcnemar_p"] < 0.05
        ok += good
        gains.append(gain)
        rates.append(c["a"]["success_rate"])
        rows.append(
            [
                str(s),
                side(c, "a"),
                side(c, "b"),
                diff(c),
                f"{c['only_a']} / {c['only_b']}",
                pvalue(c["mcnemar_p"]),
                f"{r.steps / 1e6:.1f}M",
                f"{r.cost.wall_s:.0f} s",
                f"{r.cost.peak_mib:.0f} MiB",
            ]
        )
    reactive = res["baselines"]["reactive-combined"]["success_rate"]
    out = [
        "",
        "## From the shipped seeds: the main job",
        "",
        "`zeigler evolve rules/avoid.rule rules/track.rule --seed S`, its collaboration "
        "(`RUN/collaboration.rule`) against the seed files jointly "
        "(`rules/avoid.rule+rules/track.rule`, merged as `zeigler run` merges them):",
        "",
        table(
            [
                "run seed",
                "collaboration",
                "seed files jointly",
                "difference (points)",
                "maps only it / only the seeds",
                "McNemar p",
                "robot-steps",
                "wall time",
                "peak memory",
            ],
            rows,
        ),
        "",
        f"Mean collaboration {pct(statistics.mean(rates))} (seed files jointly "
        f"{pct(res['baselines']['seeds-combined']['success_rate'])}, the reactive baseline "
        f"{pct(reactive)}); mean gain {pp(statistics.mean(gains))} points, smallest "
        f"{pp(min(gains))}; {ok} of {len(a.seeds)} runs gain 5 points or more with p < 0.05.",
    ]
    return out


def section_weak(runs: Mapping[str, Any], cmpd: Mapping[str, Any]) -> list[str]:
    rows = []
    for f in WEAK_AVOID:
        key = f"weak-avoid-{Path(f).stem}"
        c, r = cmpd[f"{key}/seed"], cmpd[f"{key}/reactive"]
        run = Run.from_json(runs[key])
        rows.append(
            [
                f"`{f}`",
                side(c, "b"),
                side(c, "a"),
                pvalue(c["mcnemar_p"]),
                side(r, "b"),
                f"{run.steps / 1e6:.1f}M",
                f"{run.cost.wall_s:.0f} s",
            ]
        )
    pair_rows = []
    for av, tr in WEAK_PAIRS:
        key = f"weak-pair-{Path(av).stem[-1]}"
        c, r = cmpd[f"{key}/seeds"], cmpd[f"{key}/reactive"]
        run = Run.from_json(runs[key])
        pair_rows.append(
            [
                f"`{Path(av).name}` + `{Path(tr).name}`",
                side(c, "b"),
                side(c, "a"),
                side(r, "b"),
                diff(r),
                pvalue(r["mcnemar_p"]),
                f"{run.steps / 1e6:.1f}M",
                f"{run.cost.wall_s:.0f} s",
            ]
        )
    return [
        "",
        "## From weak seeds",
        "",
        "Seed files of two or three rules, as a newcomer writes them (`bench/weak_seeds/`, "
        "and the seven-rule `bench/avoid_weak_seed.rule`). An avoider alone, "
        "`zeigler evolve FILE --seed 1`, on the `avoid` task:",
        "",
        table(
            [
                "seed file",
                "seed",
                "evolved",
                "McNemar p",
                "reactive baseline",
                "robot-steps",
                "wall time",
            ],
            rows,
        ),
        "",
        "A weak avoider and a weak tracker, `zeigler evolve AVOID TRACK --seed 1`: the "
        "collaboration on the combined task, against the seed files jointly and the reactive "
        "baseline:",
        "",
        table(
            [
                "seed files",
                "seeds jointly",
                "collaboration",
                "reactive baseline",
                "collaboration − reactive",
                "McNemar p",
                "robot-steps",
                "wall time",
            ],
            pair_rows,
        ),
    ]


def at_budget(cmpd: Mapping[str, Any], prefix: str, budget: int) -> list[float]:
    """Held-out success of the runs named ``prefix…`` as they stood at ``budget``."""
    return [
        cmpd[k]["a"]["success_rate"]
        for k in cmpd
        if k.endswith(f"/at-{budget}") and k.startswith(prefix)
    ]


def plot_budgets(cmpd: Mapping[str, Any], res: Mapping[str, Any], path: Path) -> bool:
    """``path``: held-out success against robot-steps, the learners of the budget table
    (mean and range over runs), with the seed files jointly and the reactive baseline."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    series = {
        "shipped seeds: collaboration": (lambda b: at_budget(cmpd, "main-", b), "C0", "-"),
        "weak seeds: collaboration": (lambda b: at_budget(cmpd, "weak-pair-", b), "C1", "-"),
        "CMA-ES: reactive thresholds": (lambda b: cma_at(b).get("reactive", []), "C2", "--"),
        "CMA-ES: neural policy": (lambda b: cma_at(b).get("neural", []), "C3", "--"),
    }
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for label, (values, color, style) in series.items():
        pts = [(b, v) for b in BUDGETS if (v := values(b))]
        if not pts:
            continue
        xs = [b / 1e6 for b, _ in pts]
        ax.plot(xs, [100 * statistics.mean(v) for _, v in pts], style, color=color, label=label)
        lo = [100 * min(v) for _, v in pts]
        hi = [100 * max(v) for _, v in pts]
        ax.fill_between(xs, lo, hi, color=color, alpha=0.15, linewidth=0)
    base = res.get("baselines", {})
    for key, label, color in (
        ("seeds-combined", "shipped seed files jointly", "0.4"),
        ("reactive-combined", "reactive baseline", "0.7"),
    ):
        if key in base:
            ax.axhline(100 * base[key]["success_rate"], color=color, linestyle=":", label=label)
    ax.set_xscale("log")
    ax.set_xticks([b / 1e6 for b in BUDGETS], [f"{b / 1e6:g}" for b in BUDGETS])
    ax.minorticks_off()
    ax.set_xlabel("robot-steps used by the run (millions, log scale)")
    ax.set_ylabel("held-out success, combined task (%)")
    ax.set_title("Held-out success against robot-steps (1000 maps; lines: mean, bands: range)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return True


def section_budgets(a: argparse.Namespace, cmpd: Mapping[str, Any]) -> list[str]:
    rows = []
    for budget in BUDGETS:
        main = at_budget(cmpd, "main-", budget)
        weak = at_budget(cmpd, "weak-pair-", budget)
        cma = cma_at(budget)

        def cell(xs: Sequence[float]) -> str:
            if not xs:
                return "—"
            return f"{pct(statistics.mean(xs))} ({pct(min(xs))}–{pct(max(xs))}, n={len(xs)})"

        rows.append(
            [
                f"{budget / 1e6:g}M",
                cell(main),
                cell(cma.get("reactive", [])),
                cell(weak),
                cell(cma.get("neural", [])),
            ]
        )
    return [
        "",
        "## Success against robot-steps, beside outside learners",
        "",
        "The collaboration as it stood when its run had used the given robot-steps (every "
        "instance's episodes and the merges counted), on the same held-out maps as "
        "CMA-ES (pycma, `experiments/cma_baselines.py`, its held-out success at the same budgets: "
        "`neural` — a 12-unit tanh policy on 23 inputs learned from scratch; `reactive` — "
        "the reactive controller's 13 thresholds tuned from their defaults). Mean over run "
        "seeds (range, number of runs):",
        "",
        table(
            [
                "robot-steps",
                "shipped seeds: collaboration",
                "CMA-ES: reactive thresholds",
                "weak seeds: collaboration",
                "CMA-ES: neural policy",
            ],
            rows,
        ),
        *(
            ["", f"![held-out success against robot-steps]({BUDGETS_PNG})"]
            if (Path(a.out).parent / BUDGETS_PNG).exists()
            else []
        ),
    ]


def section_rules(a: argparse.Namespace, runs: Mapping[str, Any]) -> list[str]:
    s = a.seeds[0]
    run_dir = Path(runs[f"main-{s}"]["path"])
    lines = history(run_dir)
    edits = [
        [
            str(x["generation"]),
            x["race"].get("edit", ""),
            x["race"].get("operator", ""),
            f"{x['race'].get('gain', 0):+.2f}",
            f"{x['race'].get('z', 0):.1f}",
        ]
        for x in lines
        if x["species"] == "collaboration" and x.get("accepted") and x.get("race")
    ]
    text = (run_dir / "collaboration.rule").read_text().splitlines()
    head = "\n".join(text[:60])
    return [
        "",
        f"## The evolved collaboration of run seed {s}",
        "",
        "The edits its race accepted (generation, edit, operator, paired gain in CR on the "
        "confirmation pool, its z):",
        "",
        table(["generation", "edit", "operator", "gain", "z"], edits) if edits else "(none)",
        "",
        "The head of `collaboration.rule` (the rules fire in this order):",
        "",
        "```",
        head,
        "```",
    ]


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5, 6, 7, 8])
    ap.add_argument("--runs", default="/tmp/zeigler-results", help="run directories (reused)")
    ap.add_argument("--maps", type=int, default=1000)
    ap.add_argument("--maps-seed", type=int, default=5)
    ap.add_argument("--out", default=str(ROOT / "docs" / "results.md"))
    ap.add_argument("--quick", action="store_true", help="tiny runs (for the tests)")
    a = ap.parse_args(argv)
    command = ".venv/bin/python scripts/make_results.py " + " ".join(
        sys.argv[1:] if argv is None else argv
    )
    res = measure(a)
    picture = Path(a.out).parent / BUDGETS_PNG
    if not plot_budgets(res["compare"], res, picture):
        picture.unlink(missing_ok=True)  # no matplotlib: no stale picture on the page
    Path(a.out).write_text(render(res, a, command.strip()))
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
