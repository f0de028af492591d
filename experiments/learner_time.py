"""Where a serial run's time goes: each learner's own work (``ask``, ``tell``), its
evaluations, and the merges, in wall seconds.

Usage::

    .venv/bin/python experiments/learner_time.py [--seed 1] [--generations 30]

It runs ``zeigler evolve rules/avoid.rule rules/track.rule --workers 1`` into a temporary
directory with the learners' rounds timed one learner at a time: the requests of each
learner are evaluated apart (the results are the same as one joint batch, every problem
depends only on its seed). The learners' ``ask`` and ``tell`` hold the GIL, evaluation in
the compiled loop does not: the split bounds what worker threads can gain
(docs/scaling.md, "Per worker").
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def _timed(acc: dict[tuple[str, str], float], key: Callable[[Any], str], part: str, fn: Any) -> Any:
    def wrapper(self: Any, *args: Any, **kwargs: Any) -> Any:
        t = time.perf_counter()
        try:
            return fn(self, *args, **kwargs)
        finally:
            acc[(key(self), part)] += time.perf_counter() - t

    return wrapper


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--generations", type=int, default=30)
    args = p.parse_args(argv)

    import zeigler.coevolve.coordinator as coordinator
    from zeigler.cli import main as zeigler
    from zeigler.racing import Racer
    from zeigler.task import evaluate_requests

    acc: dict[tuple[str, str], float] = defaultdict(float)
    for part in ("ask", "tell"):
        setattr(Racer, part, _timed(acc, lambda z: z.name, part, getattr(Racer, part)))
    coordinator.Coevolution._remerge = _timed(  # type: ignore[method-assign]
        acc, lambda _: "coordinator", "merge", coordinator.Coevolution._remerge
    )

    def rounds(instances: Sequence[Any], *, concurrent: bool = False) -> None:
        active = list(instances)
        while active:
            asks = [(z, z.ask()) for z in active]
            asks = [(z, reqs) for z, reqs in asks if reqs]
            for z, reqs in asks:
                t = time.perf_counter()
                evs = evaluate_requests(reqs)
                acc[(z.name, "evaluate")] += time.perf_counter() - t
                z.tell(evs)
            active = [z for z, _ in asks]

    coordinator.run_rounds = rounds  # type: ignore[assignment]
    seeds = [str(ROOT / "rules" / f) for f in ("avoid.rule", "track.rule")]
    with tempfile.TemporaryDirectory(prefix="learner-time-") as tmp:
        t0 = time.perf_counter()
        run = ["--workers", "1", "--quiet", "--out", str(Path(tmp) / "run")]
        plan = ["--generations", str(args.generations), "--seed", str(args.seed)]
        code = zeigler(["evolve", *seeds, *plan, *run])
        total = time.perf_counter() - t0
    if code:
        return code
    print(f"{'':14} {'ask':>7} {'tell':>7} {'evaluate':>9} {'merge':>7}  (wall s)")
    for who in sorted({w for w, _ in acc}):
        row = [acc.get((who, part), 0.0) for part in ("ask", "tell", "evaluate", "merge")]
        print(f"{who:14} " + " ".join(f"{x:7.1f}" for x in row))
    own = sum(v for (_, part), v in acc.items() if part in ("ask", "tell"))
    ev = sum(v for (_, part), v in acc.items() if part == "evaluate")
    print(f"learners' own work {own:.1f} s, evaluation {ev:.1f} s, the run {total:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
