"""The racing learner's acceptance power: the two-stage confirmation test simulated.

Usage::

    .venv/bin/python experiments/acceptance_power.py [--z 2 1 0.5 0] [--trials 200000] [--json]

A finalist's paired gain on the confirmation pool is tested in two halves
(docs/design.md §8.6): after the first half it goes on only if its z there is at least
``z / 2``, after the second it is accepted if its z on the whole pool exceeds ``z``.
With the true gain ``mu`` standard errors of the whole pool's mean difference, the
first half's z is ``mu / sqrt 2 + a`` and the whole pool's ``mu + (a + b) / sqrt 2``
(``a``, ``b`` standard normal: the two halves' noise). For each ``z`` this prints the
``mu`` accepted 80% of the time (so that ``delta_80 = mu * sigma * sqrt(m) / N`` CR for a
finalist changing m of N problems with differences of spread sigma) and how often a
finalist with no gain at all is accepted.
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def accepted(mu: float, z: float, a: np.ndarray, b: np.ndarray) -> float:
    """The share of trials (noise ``a``, ``b``) in which a true gain of ``mu`` SEs passes."""
    first = mu / np.sqrt(2.0) + a
    whole = mu + (a + b) / np.sqrt(2.0)
    return float(np.mean((first >= z / 2) & (whole > z)))


def mu_80(z: float, a: np.ndarray, b: np.ndarray) -> float:
    """The true gain (in SEs) accepted 80% of the time, by bisection."""
    lo, hi = 0.0, 10.0
    for _ in range(40):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if accepted(mid, z, a, b) < 0.8 else (lo, mid)
    return hi


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--z", type=float, nargs="+", default=[2.0, 1.0, 0.5, 0.0])
    p.add_argument("--trials", type=int, default=200_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    rng = np.random.default_rng(np.random.SeedSequence(args.seed))
    a = rng.standard_normal(args.trials)
    b = rng.standard_normal(args.trials)
    rows = [
        {"z": z, "mu_80": round(mu_80(z, a, b), 2), "zero_gain": round(accepted(0, z, a, b), 3)}
        for z in args.z
    ]
    if args.json:
        print(json.dumps(rows))
    else:
        for r in rows:
            print(
                f"z = {r['z']:g}: accepted 80% of the time from {r['mu_80']} SE; "
                f"a finalist with no gain {100 * r['zero_gain']:.1f}% of the time"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
