"""Per-task overhead of the executors of zeigler.parallel on a trivial task.

Usage: .venv/bin/python bench/executor_overhead.py [--tasks N] [--json]

For each executor (serial, 2 local processes, a dask LocalCluster of 2 workers) it
measures the start-up time (pool creation, first round of tasks, shutdown excluded) and
the steady-state cost of one task: ``map_batches`` over N one-item batches of a function
that returns its argument, divided by N. Ratios are against the serial executor measured
in the same run. dask is skipped (reported as missing) when it is not installed.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from zeigler.parallel import batch_ranges, make_executor


def _identity(batch: range) -> range:
    return batch


def _measure(workers: int, scheduler: str | None, n_tasks: int) -> dict[str, float]:
    t0 = time.perf_counter()
    with make_executor(workers=workers, scheduler=scheduler) as pool:
        pool.map_batches(_identity, batch_ranges(4 * pool.n_workers, 1))  # start every worker
        startup = time.perf_counter() - t0
        batches = batch_ranges(n_tasks, 1)
        t1 = time.perf_counter()
        out = pool.map_batches(_identity, batches)
        elapsed = time.perf_counter() - t1
    if out != batches:
        raise SystemExit(f"wrong results from {pool.describe()}")
    return {"startup_s": startup, "ms_per_task": 1000 * elapsed / n_tasks}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=400, help="tasks per executor (400)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args(argv)

    cases: list[tuple[str, int, str | None]] = [
        ("serial", 1, None),
        ("processes-2", 2, None),
        ("dask-local-2", 2, "local"),
    ]
    rows: dict[str, Any] = {}
    for name, workers, scheduler in cases:
        if scheduler is not None:
            try:
                import distributed  # noqa: F401
            except ImportError:
                rows[name] = None
                continue
        rows[name] = _measure(workers, scheduler, args.tasks)
    reference = rows["serial"]["ms_per_task"]
    for row in rows.values():
        if row is not None:
            row["ratio_to_serial"] = row["ms_per_task"] / reference

    if args.json:
        print(json.dumps({"tasks": args.tasks, "executors": rows}, indent=2))
        return 0
    python = sys.version.split()[0]
    print(f"per-task overhead, trivial task, {args.tasks} tasks each (python {python})")
    print(f"{'executor':<14} {'start-up s':>10} {'ms/task':>10} {'x serial':>10}")
    for name, row in rows.items():
        if row is None:
            print(f"{name:<14} {'(dask not installed)':>32}")
        else:
            print(
                f"{name:<14} {row['startup_s']:>10.2f} {row['ms_per_task']:>10.4f}"
                f" {row['ratio_to_serial']:>10.0f}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
