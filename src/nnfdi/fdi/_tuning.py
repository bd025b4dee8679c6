"""What calibration learns beyond thresholds and signatures, from calibration records only.

The single-stage test's detection ratio (from fault-free records), the number of
outlaw points a fault's own model may show before threshold isolation drops it,
the factor that widens the strength intervals to cover the models' own errors,
and each fault's detection limit (from faulty runs). :func:`nnfdi.fdi.calibrate`
runs them; they never see the scenarios that are scored.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from nnfdi.defaults import DEFAULT_START_S, DETECTION_CONFIRMATION

from ._calibration import read_calibration
from ._diagnoser import Diagnoser
from ._records import map_records

#: Share of the calibration runs of known strength that the widened strength intervals cover.
INTERVAL_QUANTILE = 0.9

__all__ = [
    "learn_detection_limits",
    "learn_interval_scale",
    "learn_outlier_tolerance",
    "learn_single_stage_ratio",
]


def learn_single_stage_ratio(bank, fault_free_records, window: float = 50.0, margin: float = 1.5,
                             n_jobs: int | None = None) -> float | None:  # fmt: skip
    """Detection ratio of the single-stage test, learnt on fault-free records.

    The single-stage test detects when some P_j of the undetectable group
    exceeds ``ratio * P_0``. Its models can be as good as NNFM(0) on
    fault-free data (a fault with no effect on X and F gives a second
    fault-free model), so the ratio is set like a threshold: ``margin`` times
    the largest P_j / P_0 seen over the fault-free records once the window is
    full (and at least 1, the paper's rule).

    Parameters
    ----------
    bank : ModelBank
        Bank with thresholds and signatures.
    fault_free_records : list of DataFrame
    window, margin : float
        Window T of the diagnosis [s], and the margin over the largest ratio seen.
    n_jobs : int or None
        Threads that diagnose the records side by side (``map_records``).

    Returns
    -------
    float or None
        None when the bank has no single-stage faults.
    """
    diagnoser = Diagnoser(bank, window=window, scheme="single-stage", single_stage_ratio=1e300)

    def largest_ratio(record) -> float:
        table = diagnoser.run(record).table
        cols = [c for c in table.columns if c.startswith("P_") and c != "P_fault-free"]
        p = table[cols].to_numpy(dtype=float)
        p0 = table["P_fault-free"].to_numpy(dtype=float)
        usable = np.isfinite(p0) & (p0 > 0)
        usable[: int(round(window)) + 1] = False  # the window is not yet full
        if not usable.any() or not np.isfinite(p[usable]).any():
            return 0.0
        return float(np.nanmax(p[usable] / p0[usable, None]))

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        worst = max(map_records(largest_ratio, fault_free_records, n_jobs), default=0.0)
    if worst == 0.0:
        return None
    return max(1.0, margin * worst)


def _own_model_runs(diagnoser, runs, start_s, n_jobs=None, keep=None):
    """Diagnose calibration runs: ``(index of the run's fault model, third item, kept)``.

    ``runs`` holds ``(fault label, record, x)``; faults without a model are
    skipped and samples before ``start_s`` left out. ``kept`` is the
    diagnosis result, or ``keep(index, result)`` (computed in the run's
    thread, so that only what is needed stays in memory). The runs are
    diagnosed on ``n_jobs`` threads (``map_records``), in order.
    """
    labels = list(diagnoser.bank.fault_labels)
    kept = [(labels.index(label), record, x) for label, record, x in runs if label in labels]

    def diagnose(item):
        m, record, x = item
        result = diagnoser.run(record[record["t"].to_numpy(dtype=float) >= start_s])
        return m, x, (result if keep is None else keep(m, result))

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return map_records(diagnose, kept, n_jobs)


def learn_outlier_tolerance(bank, runs, window: float = 50.0, quantile: float = 0.9,
                            start_s: float = 20.0, confirmation: int = DETECTION_CONFIRMATION,
                            n_jobs: int | None = None) -> int:  # fmt: skip
    """Outlaw points a fault's own model may show before threshold isolation drops it.

    On each faulty calibration run that the thresholds detect, the samples
    after the detection time where the true fault's model (at its estimated
    strength, for a strength-aware bank) exceeds a threshold S_k0 are
    counted; the tolerance is the ``quantile`` of these counts, rounded up.
    Only calibration records are used, never the scenarios scored.

    Parameters
    ----------
    bank : ModelBank
        Bank with thresholds and signatures.
    runs : list of (str, DataFrame, float)
        Fault label, record and fault onset [s].
    window, quantile, start_s
        Window T of the diagnosis [s], share of the runs whose own model is
        never eliminated, samples left out at the start [s].
    confirmation : int
        The diagnosis' detection confirmation (``Diagnoser``).
    n_jobs : int or None
        Threads that diagnose the runs side by side (``map_records``).

    Returns
    -------
    int
    """
    detector = read_calibration(bank)[0]
    diagnoser = Diagnoser(bank, window=window, scheme="hierarchical", outlier_tolerance=0,
                          confirmation=confirmation)  # fmt: skip

    def outlaw_points(m, result) -> int | None:
        after = np.isfinite(result.tau) & (result.timepts >= result.tau)
        if not after.any():
            return None  # not detected: no count
        r = np.abs(result.residuals[after, m, :])
        return int(np.sum(np.any(r > detector.thresholds_, axis=1)))

    diagnosed = _own_model_runs(diagnoser, runs, start_s, n_jobs, keep=outlaw_points)
    counts = [count for _, _, count in diagnosed if count is not None]
    if not counts:
        return 0
    return int(math.ceil(np.quantile(counts, quantile)))


def learn_interval_scale(bank, runs, window: float = 50.0, quantile: float = INTERVAL_QUANTILE,
                         start_s: float = DEFAULT_START_S,
                         confirmation: int = DETECTION_CONFIRMATION,
                         n_jobs: int | None = None) -> float:  # fmt: skip
    """Factor that widens the strength intervals to cover the models' own errors.

    The estimator's interval reflects the sensor noise alone; a faulty model's
    error at a strength adds to it. On calibration runs of a known constant
    strength, the factor is the ``quantile`` of |true - estimate| over the
    half-width on that side, taken for the true fault's model at the end of
    each run (at least 1).

    Parameters
    ----------
    bank : ModelBank
        Calibrated bank with strength-aware models.
    runs : list of (str, DataFrame, float[, float])
        Fault label, record and its constant strength (a fourth item, the
        onset, is ignored here).
    window : float
        Window T of the diagnosis [s].
    quantile : float
        Share of the calibration runs the widened intervals cover.
    start_s : float
        Samples before this time are left out.
    confirmation : int
        The diagnosis' detection confirmation (``Diagnoser``).
    n_jobs : int or None
        Threads that diagnose the runs side by side (``map_records``).

    Returns
    -------
    float
    """
    diagnosed = _constant_runs(bank, runs, window, start_s, confirmation, n_jobs)
    return _interval_scale_from(diagnosed, quantile)


def _constant_runs(bank, runs, window, start_s, confirmation, n_jobs=None):
    """Diagnose runs of constant strength: ``(label, model index, strength, onset, result)``.

    The onset is a run's fourth item, else the first sample where the record's
    column of the fault is non-zero; without either, a detection anywhere counts.
    """
    diagnoser = Diagnoser(bank, window=window, confirmation=confirmation)
    labels = list(diagnoser.bank.fault_labels)
    runs = [run for run in runs if run[0] in labels]
    out = []
    three = [run[:3] for run in runs]
    for run, (m, strength, result) in zip(
        runs, _own_model_runs(diagnoser, three, start_s, n_jobs), strict=True
    ):
        label, record = run[0], run[1]
        onset = -math.inf
        if len(run) > 3:
            onset = float(run[3])
        elif label in record.columns:
            active = np.flatnonzero(record[label].to_numpy(dtype=float) != 0.0)
            onset = float(record["t"].to_numpy(dtype=float)[active[0]]) if active.size else math.inf
        out.append((label, m, float(strength), onset, result))
    return out


def _interval_scale_from(diagnosed, quantile):
    ratios = []
    for _, m, strength, _, result in diagnosed:
        track = result.strengths
        if track is None or len(track) == 0:
            continue
        est, low, high = (float(v[-1, m]) for v in (track.strength, track.strength_low,
                                                     track.strength_high))  # fmt: skip
        if not math.isfinite(est):
            continue
        error = strength - est
        half = (high - est) if error > 0 else (est - low)
        if abs(error) > 0:
            ratios.append(abs(error) / max(half, 1e-9))
    if not ratios:
        return 1.0
    return float(max(1.0, np.quantile(ratios, quantile)))


def learn_detection_limits(bank, runs, window: float = 50.0, start_s: float = DEFAULT_START_S,
                           confirmation: int = DETECTION_CONFIRMATION,
                           n_jobs: int | None = None) -> dict:  # fmt: skip
    """Each fault's detection limit: the smallest calibrated strength from which it is detected.

    On calibration runs of known constant strength, a fault is detected in a
    run when the diagnosis detects a fault at or after its onset. Its limit is
    the smallest strength s of its runs such that every run at s or above is
    detected: the bank's fault detection sensitivity (the DAMADICS index f_sd)
    on these records, resolved only to the strengths that were run. A fault
    whose strongest run is not detected has no limit (None).

    Parameters
    ----------
    bank : ModelBank
        Calibrated bank (thresholds, signatures and the tolerances learnt before).
    runs : list of (str, DataFrame, float[, float])
        Fault label, record, its constant strength and its onset [s]; without
        the onset, the record's column of the fault (as the simulator writes
        it) gives it.
    window, start_s, confirmation, n_jobs :
        As :func:`learn_interval_scale`.

    Returns
    -------
    dict
        ``{"limits": {label: strength or None}, "runs": {label: [[strength,
        detected], ...]}}``, strengths in increasing order, detected 0 or 1.
    """
    return _detection_limits_from(_constant_runs(bank, runs, window, start_s, confirmation, n_jobs))


def _detection_limits_from(diagnosed):
    by_fault = {}
    for label, _, strength, onset, result in diagnosed:
        d = result.diagnosis
        found = bool(d.detected) and d.detection_time is not None and d.detection_time >= onset
        by_fault.setdefault(label, []).append((strength, int(found)))
    limits, table = {}, {}
    for label, pairs in by_fault.items():
        pairs.sort()
        table[label] = [[s, f] for s, f in pairs]
        limit = None
        for s, _ in reversed(pairs):
            # every run at s or above detected (repeated strengths must all be)
            if all(f for t, f in pairs if t >= s):
                limit = s
            else:
                break
        limits[label] = limit
    return {"limits": limits, "runs": table}
