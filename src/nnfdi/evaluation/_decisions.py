"""Decision signals DD, PID, CID of both methods and their benchmark indices.

Definitions (documented in the report), for a run of fault ``f`` and the
per-sample output of :class:`nnfdi.fdi.Diagnoser`:

Threshold method
    ``DD_thr(t)`` = thresholds on R_0 have detected (the diagnoser's ``tau``
    is defined at t). ``PID_thr(t)`` = DD_thr and f is among the candidates
    not eliminated by threshold isolation (``remaining``); ``CID_thr(t)`` =
    number of other faults among them (so ``dacc = 1/|remaining|``).
Probability method
    ``DD_p(t)`` = the diagnoser has detected (thresholds or the single-stage
    probability test). ``PID_p(t)`` = DD_p and the most probable fault
    (smallest D_i) is f; ``CID_p(t)`` = DD_p and the most probable fault is
    another fault (0 or 1).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from nnfdi.damadics.indices import benchmark_indices

__all__ = ["INDEX_COLUMNS", "METHODS", "decision_signals", "method_indices", "signals_of_result"]

METHODS = ("threshold", "probability")
INDEX_COLUMNS = ("t_dt", "r_fd", "r_td", "t_it", "r_fi", "r_ti", "r_mi", "dacc")
FAULT_FREE = "fault-free"


def decision_signals(
    tau: np.ndarray,
    detection_time: np.ndarray,
    remaining: np.ndarray,
    most_probable: np.ndarray,
    labels: list[str],
    fault: str,
) -> pd.DataFrame:
    """DD, PID and CID of both methods for a run of ``fault``.

    Parameters
    ----------
    tau : ndarray of shape (n_samples,)
        Threshold detection time [s], NaN before threshold detection.
    detection_time : ndarray of shape (n_samples,)
        Time of the first detection by either method [s], NaN before it.
    remaining : ndarray of shape (n_samples, n_models), bool
        Candidates not eliminated by threshold isolation.
    most_probable : ndarray of shape (n_samples,), object
        Label of the smallest-distance candidate.
    labels : list of str
        Model labels in the order of ``remaining``'s columns.
    fault : str
        The true fault.

    Returns
    -------
    DataFrame
        Columns ``DD_thr, PID_thr, CID_thr, DD_p, PID_p, CID_p`` (floats, one
        row per sample).
    """
    tau = np.asarray(tau, dtype=float)
    remaining = np.asarray(remaining, dtype=bool)
    most_probable = np.asarray(most_probable, dtype=object)
    n = len(tau)
    if remaining.shape != (n, len(labels)):
        raise ValueError(f"remaining must have shape ({n}, {len(labels)}), got {remaining.shape}")
    faulty = np.array([lab != FAULT_FREE for lab in labels])
    true_col = np.array([lab == fault for lab in labels])
    dd_thr = np.isfinite(tau)
    pid_thr = dd_thr & (remaining & true_col).any(axis=1)
    cid_thr = np.where(dd_thr, (remaining & faulty & ~true_col).sum(axis=1), 0)
    dd_p = np.isfinite(np.asarray(detection_time, dtype=float))
    pid_p = dd_p & (most_probable == fault)
    cid_p = dd_p & (most_probable != fault) & (most_probable != FAULT_FREE)
    return pd.DataFrame(
        {
            "DD_thr": dd_thr.astype(float),
            "PID_thr": pid_thr.astype(float),
            "CID_thr": cid_thr.astype(float),
            "DD_p": dd_p.astype(float),
            "PID_p": pid_p.astype(float),
            "CID_p": cid_p.astype(float),
        }
    )


def signals_of_result(result, fault: str) -> pd.DataFrame:
    """:func:`decision_signals` from a :class:`nnfdi.fdi.DiagnosisResult`."""
    return decision_signals(
        result.tau,
        result.detection_time,
        result.remaining,
        result.most_probable,
        list(result.fault_labels),
        fault,
    )


def method_indices(
    t: np.ndarray,
    fault_strength: np.ndarray,
    signals: pd.DataFrame,
    t_on: float,
    t_hor: float,
    t_from: float,
) -> dict[str, dict[str, float | None]]:
    """DAMADICS indices of both methods.

    Parameters
    ----------
    t : ndarray of shape (n_samples,)
        Sample times [s].
    fault_strength : ndarray of shape (n_samples,)
        Fault element of the run (non-zero where the fault acts).
    signals : DataFrame
        Output of :func:`decision_signals`.
    t_on, t_hor, t_from : float
        Benchmark time zones [s].

    Returns
    -------
    dict
        ``{"threshold": {...}, "probability": {...}}``, each with the keys
        of :data:`INDEX_COLUMNS` (None where undefined).
    """
    out = {}
    for method, suffix in zip(METHODS, ("thr", "p"), strict=True):
        res = benchmark_indices(
            t,
            fault_strength,
            signals[f"DD_{suffix}"].to_numpy(),
            signals[f"PID_{suffix}"].to_numpy(),
            signals[f"CID_{suffix}"].to_numpy(),
            t_on=t_on,
            t_hor=t_hor,
            t_from=t_from,
        ).to_dict()
        out[method] = {k: res[k] for k in INDEX_COLUMNS}
    return out
