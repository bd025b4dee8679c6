"""What calibration learns beyond thresholds and signatures, from calibration records only.

The single-stage test's detection ratio (from fault-free records), the number of
outlaw points a fault's own model may show before threshold isolation drops it,
and the factor that widens the strength intervals to cover the models' own errors
(from faulty runs). :func:`nnfdi.fdi.calibrate` runs them; they never see the
scenarios that are scored.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from nnfdi.defaults import DETECTION_CONFIRMATION

from ._calibration import read_calibration
from ._diagnoser import Diagnoser

__all__ = ["learn_interval_scale", "learn_outlier_tolerance", "learn_single_stage_ratio"]


def learn_single_stage_ratio(bank, fault_free_records, window: float = 50.0,
                             margin: float = 1.5) -> float | None:  # fmt: skip
    """Detection ratio of the single-stage test, learnt on fault-free records.

    The single-stage test detects when some P_j of the undetectable group
    exceeds ``ratio * P_0``. Its models can be as good as NNFM(0) on
    fault-free data (a fault with no effect on X and F gives a second
    fault-free model), so the ratio is set like a threshold: ``margin`` times
    the largest P_j / P_0 seen over the fault-free records once the window is
    full (and at least 1, the paper's rule).

    Returns
    -------
    float or None
        None when the bank has no single-stage faults.
    """
    diagnoser = Diagnoser(bank, window=window, scheme="single-stage", single_stage_ratio=1e300)
    worst = 0.0
    for record in fault_free_records:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = diagnoser.run(record)
        table = result.table
        cols = [c for c in table.columns if c.startswith("P_") and c != "P_fault-free"]
        p = table[cols].to_numpy(dtype=float)
        p0 = table["P_fault-free"].to_numpy(dtype=float)
        usable = np.isfinite(p0) & (p0 > 0)
        usable[: int(round(window)) + 1] = False  # the window is not yet full
        if not usable.any() or not np.isfinite(p[usable]).any():
            continue
        worst = max(worst, float(np.nanmax(p[usable] / p0[usable, None])))
    if worst == 0.0:
        return None
    return max(1.0, margin * worst)


def _own_model_runs(diagnoser, runs, start_s):
    """Diagnose calibration runs: ``(index of the run's fault model, third item, result)``.

    ``runs`` holds ``(fault label, record, x)``; faults without a model are
    skipped and samples before ``start_s`` left out.
    """
    labels = list(diagnoser.bank.fault_labels)
    for label, record, x in runs:
        if label not in labels:
            continue
        part = record[record["t"].to_numpy(dtype=float) >= start_s]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield labels.index(label), x, diagnoser.run(part)


def learn_outlier_tolerance(bank, runs, window: float = 50.0, quantile: float = 0.9,
                            start_s: float = 20.0,
                            confirmation: int = DETECTION_CONFIRMATION) -> int:  # fmt: skip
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

    Returns
    -------
    int
    """
    detector = read_calibration(bank)[0]
    diagnoser = Diagnoser(bank, window=window, scheme="hierarchical", outlier_tolerance=0,
                          confirmation=confirmation)  # fmt: skip
    counts = []
    for m, _, result in _own_model_runs(diagnoser, runs, start_s):
        after = np.isfinite(result.tau) & (result.timepts >= result.tau)
        if not after.any():
            continue
        r = np.abs(result.residuals[after, m, :])
        counts.append(int(np.sum(np.any(r > detector.thresholds_, axis=1))))
    if not counts:
        return 0
    return int(math.ceil(np.quantile(counts, quantile)))


def learn_interval_scale(bank, runs, window: float = 50.0, quantile: float = 0.9,
                         start_s: float = 20.0,
                         confirmation: int = DETECTION_CONFIRMATION) -> float:  # fmt: skip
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
    runs : list of (str, DataFrame, float)
        Fault label, record and its constant strength.
    window : float
        Window T of the diagnosis [s].
    quantile : float
        Share of the calibration runs the widened intervals cover.
    start_s : float
        Samples before this time are left out.
    confirmation : int
        The diagnosis' detection confirmation (``Diagnoser``).

    Returns
    -------
    float
    """
    ratios = []
    diagnoser = Diagnoser(bank, window=window, confirmation=confirmation)
    for m, strength, result in _own_model_runs(diagnoser, runs, start_s):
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
