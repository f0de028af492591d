"""Credit assignment: the formulas of design.md §5 (dissertation 3.2.3), on the D4 percent scale.

With P problems and n rules: ``u_ip = f_ip / tf_p``;
``C_ip = (3*C_p - 0.1*complexity(r_i)) * u_ip``; ``C_ig = Σ_p C_ip``;
``f_ig = Σ_p f_ip``; ``CR = (1/|P|) Σ_p C_p``. ``C_i`` and the rating live in
:mod:`zeigler.master`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rulelang.ast import Rule

__all__ = [
    "complexities",
    "paired_gain_significant",
    "problem_credit",
    "rule_credit",
    "rule_firings",
    "rule_set_performance",
    "utilization",
]


def problem_credit(payoff: np.ndarray) -> np.ndarray:
    """C_p = 100 * payoff (docs/design.md D4), shape (P,)."""
    return 100.0 * np.asarray(payoff, dtype=np.float64)


def utilization(firings: np.ndarray, total: np.ndarray) -> np.ndarray:
    """u_ip = f_ip / tf_p, shape (P, n); a problem with no firings gives u = 0."""
    f = np.asarray(firings, dtype=np.float64)
    tf = np.asarray(total, dtype=np.float64)
    if f.ndim != 2 or tf.shape != (f.shape[0],):
        raise ValueError(f"firings {f.shape} and total {tf.shape} do not fit")
    out = np.zeros_like(f)
    nz = tf > 0
    out[nz] = f[nz] / tf[nz, None]
    return out


def rule_credit(
    credit_p: np.ndarray,
    complexity: Sequence[int] | np.ndarray,
    firings: np.ndarray,
    total: np.ndarray,
) -> np.ndarray:
    """C_ig = Σ_p (3*C_p - 0.1*complexity_i) * u_ip, shape (n,).

    Args:
        credit_p: C_p per problem, shape (P,).
        complexity: complexity(r_i) per rule, shape (n,) (docs/design.md D5).
        firings: f_ip, shape (P, n).
        total: tf_p, shape (P,).
    """
    cp = np.asarray(credit_p, dtype=np.float64)
    cx = np.asarray(complexity, dtype=np.float64)
    u = utilization(firings, total)
    if cp.shape != (u.shape[0],) or cx.shape != (u.shape[1],):
        raise ValueError("credit_p, complexity and firings do not fit")
    c_ip = (3.0 * cp[:, None] - 0.1 * cx[None, :]) * u
    return np.asarray(c_ip.sum(axis=0))


def rule_firings(firings: np.ndarray) -> np.ndarray:
    """f_ig = Σ_p f_ip, shape (n,)."""
    return np.asarray(np.asarray(firings, dtype=np.int64).sum(axis=0))


def rule_set_performance(credit_p: np.ndarray) -> float:
    """CR = (1/|P|) Σ_p C_p."""
    cp = np.asarray(credit_p, dtype=np.float64)
    if cp.size == 0:
        raise ValueError("no problems")
    return float(cp.mean())


def paired_gain_significant(candidate: np.ndarray, incumbent: np.ndarray, z: float) -> bool:
    """True when the candidate's CR gain over the incumbent (C_p on the same problems)
    exceeds ``z`` standard errors of the per-problem differences (one-sided paired
    z-test; with ``z <= 0``, or differences without spread, any gain counts)."""
    c = np.asarray(candidate, dtype=np.float64)
    i = np.asarray(incumbent, dtype=np.float64)
    gain = rule_set_performance(c) - rule_set_performance(i)
    d = c - i
    se = float(d.std(ddof=1)) / np.sqrt(d.size) if d.size > 1 else 0.0
    return bool(gain > max(z, 0.0) * se)


def complexities(rules: Sequence[Rule]) -> np.ndarray:
    """complexity(r_i) for each rule (conditions + settings, docs/design.md D5)."""
    return np.array([r.complexity for r in rules], dtype=np.int64)
