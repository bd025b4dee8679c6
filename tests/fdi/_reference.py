"""Slow reference implementations to check the kernels against."""

from __future__ import annotations

import numpy as np


def window_sums(residuals, window_samples, start=0, dt=1.0):
    """Brute-force rho^2: sum of r^2 dt over the last window samples since ``start``.

    residuals (n, M, K); NaN skipped; window_samples 0 means unlimited.
    Returns (n, M, K) with NaN before ``start``.
    """
    r = np.asarray(residuals, dtype=np.float64)
    sq = np.where(np.isfinite(r), r * r * dt, 0.0)
    out = np.full(r.shape, np.nan)
    for n in range(start, len(r)):
        lo = start if window_samples == 0 else max(start, n - window_samples + 1)
        out[n] = sq[lo : n + 1].sum(axis=0)
    return out


def probabilities(distances):
    """P_i from D_i by the paper's formula, with the zero-distance rule."""
    d = np.asarray(distances, dtype=np.float64)
    zero = d == 0
    if zero.any():
        return zero / zero.sum()
    inv = 1.0 / d
    return inv / inv.sum()


def isolation_vote(leader, detected, candidates, vote_samples):
    """Brute-force isolation vote: per detected sample, the candidate that led most often
    over the last ``vote_samples`` samples (ties: the one that led last).

    leader (n,) model index of the largest P_i (-1: none); detected (n,) bool;
    candidates (n, M) bool. Samples not detected, or without a leader, keep ``leader``.
    """
    out = np.array(leader, dtype=np.int64)
    for n in range(len(leader)):
        if not detected[n] or leader[n] < 0:
            continue
        voters = [j for j in range(max(0, n - vote_samples + 1), n + 1)
                  if detected[j] and leader[j] >= 0]  # fmt: skip
        counts = {m: sum(leader[j] == m for j in voters) for m in set(leader[voters])}
        top = max(c for m, c in counts.items() if candidates[n, m])
        out[n] = next(leader[j] for j in reversed(voters)
                      if candidates[n, leader[j]] and counts[leader[j]] == top)  # fmt: skip
    return out
