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
Ambiguous set (the probability method, naming the faults it cannot tell apart)
    ``DD_set(t)`` = DD_p. ``PID_set(t)`` = DD_set and f is a candidate whose
    probability is at least ``AMBIGUITY_RATIO`` of the most probable fault's, as
    ``Diagnosis.ambiguous`` names them; ``CID_set(t)`` = the number of other faults so
    named (so ``dacc = 1/size of the set``). Where a fault has a twin that no residual
    tells from it at that size (f1 and f16 at full strength), the probability method can
    be right at most half of the time; this decision is the diagnosis an operator reads.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from nnfdi.damadics.indices import benchmark_indices
from nnfdi.defaults import AMBIGUITY_RATIO

__all__ = [
    "INDEX_COLUMNS",
    "METHODS",
    "SET_METHOD",
    "decision_signals",
    "method_indices",
    "signals_of_result",
]

METHODS = ("threshold", "probability")
#: The probability method's decision when it names its ambiguous set (:func:`decision_signals`).
SET_METHOD = "ambiguous-set"
INDEX_COLUMNS = ("t_dt", "r_fd", "r_td", "t_it", "r_fi", "r_ti", "r_mi", "dacc")
FAULT_FREE = "fault-free"


def decision_signals(
    tau: np.ndarray,
    detection_time: np.ndarray,
    remaining: np.ndarray,
    most_probable: np.ndarray,
    labels: list[str],
    fault: str,
    probabilities: np.ndarray | None = None,
    candidates: np.ndarray | None = None,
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
    probabilities, candidates : ndarray of shape (n_samples, n_models), optional
        P_i of every model (NaN where not computed) and the candidates (bool). Given
        both, the signals of the ambiguous set are added.

    Returns
    -------
    DataFrame
        Columns ``DD_thr, PID_thr, CID_thr, DD_p, PID_p, CID_p`` (floats, one
        row per sample), and ``DD_set, PID_set, CID_set`` with the probabilities.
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
    signals = {
        "DD_thr": dd_thr.astype(float),
        "PID_thr": pid_thr.astype(float),
        "CID_thr": cid_thr.astype(float),
        "DD_p": dd_p.astype(float),
        "PID_p": pid_p.astype(float),
        "CID_p": cid_p.astype(float),
    }
    if probabilities is not None and candidates is not None:
        named = _ambiguous_sets(probabilities, candidates, most_probable, labels) & dd_p[:, None]
        signals["DD_set"] = signals["DD_p"]
        signals["PID_set"] = (named & true_col).any(axis=1).astype(float)
        signals["CID_set"] = (named & faulty & ~true_col).sum(axis=1).astype(float)
    return pd.DataFrame(signals)


def _ambiguous_sets(probabilities, candidates, most_probable, labels) -> np.ndarray:
    """Per sample, the candidates named with the most probable fault (bool, one column per
    model): those whose P is at least ``AMBIGUITY_RATIO`` of its P, as ``Diagnosis.ambiguous``."""
    p = np.asarray(probabilities, dtype=float)
    cand = np.asarray(candidates, dtype=bool)
    if p.shape != cand.shape or p.shape[1] != len(labels):
        raise ValueError(
            f"probabilities and candidates must have shape (n_samples, {len(labels)}), "
            f"got {p.shape} and {cand.shape}"
        )
    column = {lab: j for j, lab in enumerate(labels)}
    top = np.array([column.get(m, -1) for m in most_probable], dtype=np.int64)
    rows = np.arange(len(p))
    top_p = np.where(top >= 0, p[rows, np.maximum(top, 0)], np.nan)
    with np.errstate(invalid="ignore"):
        named = cand & np.isfinite(p) & (p >= AMBIGUITY_RATIO * top_p[:, None])
    return named & np.isfinite(top_p)[:, None]


def signals_of_result(result, fault: str) -> pd.DataFrame:
    """:func:`decision_signals` from a :class:`nnfdi.fdi.DiagnosisResult`."""
    return decision_signals(
        result.tau,
        result.detection_time,
        result.remaining,
        result.most_probable,
        list(result.fault_labels),
        fault,
        result.probabilities,
        result.candidates,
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
        ``{"threshold": {...}, "probability": {...}}``, and ``SET_METHOD``'s
        when ``signals`` has its columns, each with the keys of
        :data:`INDEX_COLUMNS` (None where undefined).
    """
    out = {}
    methods = list(zip(METHODS, ("thr", "p"), strict=True))
    if "PID_set" in signals:
        methods.append((SET_METHOD, "set"))
    for method, suffix in methods:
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
