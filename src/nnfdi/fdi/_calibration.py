"""Calibration of the decision engine and its layout in ``bank.calibration``.

Layout of ``bank.calibration["fdi"]`` (JSON-able)::

    {
      "format": "nnfdi.fdi/1",
      "dt": 1.0,                        # sampling period (s)
      "thresholds": {                   # ThresholdDetector.to_dict()
        "kappa": 10.0, "confirmation": 2, "outputs": ["X", "F"],
        "sigma": [sigma_X, sigma_F],    # std of NNFM(0) residuals, fault-free data
        "thresholds": [S_X0, S_F0],     # kappa * sigma
        "n_samples": 12000
      },
      "signatures": {                   # SignatureTable.to_dict()
        "min_count": 1, "outputs": ["X", "F"], "entries": ["X+", "X-", "F+", "F-"],
        "faults": ["f1", ..., "f19"],
        "table": [[1, 1, 1, 1], ...],   # one row of 2n ints per fault
        "counts": [[57, 12, 80, 33], ...],
        "groups": [{"name": "G0", "kind": "undetectable",
                    "members": ["fault-free", "f5"], "signature": [0, 0, 0, 0]}, ...]
      }
    }
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from nnfdi.defaults import DEFAULT_START_S, DETECTION_CONFIRMATION, THRESHOLD_KAPPA

from ._detection import ThresholdDetector
from ._envelope import TrainingEnvelope
from ._quality import learn_frozen_limits
from ._records import compute_residuals, map_records
from ._signatures import SignatureTable
from .base import (
    CALIBRATION_FORMAT,
    CALIBRATION_KEY,
    FAULT_FREE,
    CalibrationError,
    NotCalibratedError,
    bank_outputs,
    record_columns,
)

__all__ = ["calibrate", "CalibrationSummary", "write_calibration", "read_calibration"]


def _learn_tolerances(bank, free, faulty, window, margin, strength_runs, frozen_signals,
                      confirmation, n_jobs=None):  # fmt: skip
    """The learnt parts of the decision beyond thresholds and signatures (``_tuning``)."""
    from ._tuning import (
        INTERVAL_QUANTILE,
        _constant_runs,
        _detection_limits_from,
        _interval_scale_from,
        learn_outlier_tolerance,
        learn_single_stage_ratio,
    )

    section = bank.calibration[CALIBRATION_KEY]
    # learnt first: the learners below diagnose with it, as every later diagnosis will
    columns = record_columns(bank_outputs(bank))[1:]
    limits = learn_frozen_limits(free, columns) if frozen_signals else [0] * len(columns)
    section["frozen_limits"] = dict(zip(columns, limits, strict=True))
    ratio = learn_single_stage_ratio(bank, free, window=window, margin=margin, n_jobs=n_jobs)
    if ratio is not None:
        section["single_stage_ratio"] = ratio
        section["single_stage_window_s"] = float(window)
    if getattr(bank, "strength_grid", None) is not None:
        # the paper's fixed-strength models keep its rule (no outlaw point tolerated):
        # their calibration runs at other strengths are not theirs to fit
        runs = [(label, rec, onset) for label, runs_ in faulty.items() for rec, onset in runs_]
        section["outlier_tolerance"] = learn_outlier_tolerance(
            bank, runs, window=window, confirmation=confirmation, n_jobs=n_jobs
        )
    if strength_runs:
        # one diagnosis of the runs of known strength serves both (detection does not
        # depend on the interval scale)
        diagnosed = _constant_runs(bank, strength_runs, window, DEFAULT_START_S, confirmation,
                                   n_jobs)  # fmt: skip
        if getattr(bank, "strength_grid", None) is not None:
            section["strength_interval_scale"] = _interval_scale_from(diagnosed, INTERVAL_QUANTILE)
        section["detection_limits"] = _detection_limits_from(diagnosed)


def write_calibration(bank, thresholds, signatures=None, dt=1.0):
    """Store thresholds and signature table in ``bank.calibration["fdi"]``.

    Parameters
    ----------
    bank : ResidualBank
        Bank whose ``calibration`` dict is updated in place.
    thresholds : ThresholdDetector
        Fitted detector.
    signatures : SignatureTable, optional
        Fitted table.
    dt : float, default 1.0
        Sampling period in s.

    Returns
    -------
    dict
        The section written.
    """
    section = {
        "format": CALIBRATION_FORMAT,
        "dt": float(dt),
        "thresholds": thresholds.to_dict(),
    }
    if signatures is not None:
        section["signatures"] = signatures.to_dict()
    if getattr(bank, "calibration", None) is None:
        bank.calibration = {}
    bank.calibration[CALIBRATION_KEY] = section
    return section


def read_calibration(bank, require=True):
    """Read thresholds and signature table from ``bank.calibration["fdi"]``.

    Parameters
    ----------
    bank : ResidualBank
        Calibrated bank.
    require : bool, default True
        Raise :class:`NotCalibratedError` when the thresholds are absent;
        otherwise return ``(None, None, 1.0)``.

    Returns
    -------
    thresholds : ThresholdDetector or None
    signatures : SignatureTable or None
    dt : float
    """
    calibration = getattr(bank, "calibration", None) or {}
    section = calibration.get(CALIBRATION_KEY)
    if not section or "thresholds" not in section:
        if require:
            raise NotCalibratedError(
                "the bank has no detection thresholds (bank.calibration['fdi']); run "
                "nnfdi.fdi.calibrate(bank, fault_free_records, faulty_records) first"
            )
        return None, None, 1.0
    fmt = section.get("format", CALIBRATION_FORMAT)
    if fmt != CALIBRATION_FORMAT:
        raise CalibrationError(f"unsupported calibration format {fmt!r}")
    thresholds = ThresholdDetector.from_dict(section["thresholds"])
    signatures = None
    if section.get("signatures"):
        signatures = SignatureTable.from_dict(section["signatures"])
        if signatures.n_outputs != len(thresholds.thresholds_):
            raise CalibrationError("signature table and thresholds disagree on the outputs")
    return thresholds, signatures, float(section.get("dt", 1.0))


@dataclass
class CalibrationSummary:
    """What :func:`calibrate` learnt.

    Attributes
    ----------
    thresholds : ThresholdDetector
        Fitted thresholds.
    signatures : SignatureTable
        Fitted signature table and groups.
    fault_free_samples : int
        Finite fault-free residual samples.
    fault_free_alarms : int
        Of those, samples with some |r_k0| > S_k0 (false alarms).
    runs : pandas.DataFrame
        One row per faulty run: fault, run, onset (s), tau (s, first detection
        at or after onset with the detector's confirmation, NaN if none),
        delay (s), alarms_before_onset.
    faults_without_runs : list of str
        Faulty models of the bank with no run; they are not in the table.
    detection_limits : dict or None
        Per fault, the smallest strength of the runs of known strength from
        which every run is detected (None: at none), as
        :func:`~nnfdi.fdi.learn_detection_limits` gives it; None when no such
        runs were given.
    aged_thresholds : ThresholdDetector or None
        For a bank whose age-aware NNFM(0) takes over from NNFM(0)
        (``ModelBank.age_handover``), the thresholds from the handover on:
        the age-aware model's at age 0, on the same fault-free records.
    """

    thresholds: ThresholdDetector
    signatures: SignatureTable
    fault_free_samples: int
    fault_free_alarms: int
    runs: pd.DataFrame
    faults_without_runs: list = field(default_factory=list)
    detection_limits: dict | None = None
    aged_thresholds: ThresholdDetector | None = None

    def to_dict(self):
        """JSON-able summary."""
        return {
            "thresholds": self.thresholds.to_dict(),
            "signatures": self.signatures.to_dict(),
            "fault_free_samples": int(self.fault_free_samples),
            "fault_free_alarms": int(self.fault_free_alarms),
            "runs": [
                {k: (None if isinstance(v, float) and np.isnan(v) else v) for k, v in row.items()}
                for row in self.runs.to_dict(orient="records")
            ],
            "faults_without_runs": list(self.faults_without_runs),
            "detection_limits": self.detection_limits,
            "aged_thresholds": None
            if self.aged_thresholds is None
            else self.aged_thresholds.to_dict(),
        }

    def __str__(self):
        def listed(s):
            return ", ".join(
                f"S_{o}0 = {t:.4g} (sigma {g:.4g})"
                for o, t, g in zip(s.to_dict()["outputs"], s.thresholds_, s.sigma_, strict=True)
            )

        lines = [f"thresholds: kappa = {self.thresholds.kappa:g}; " + listed(self.thresholds)]
        if self.aged_thresholds is not None:
            lines.append("thresholds of the age-aware NNFM(0): " + listed(self.aged_thresholds))
        lines += [
            f"fault-free alarms: {self.fault_free_alarms} of {self.fault_free_samples} samples",
            "",
            self.signatures.to_text(),
        ]
        if self.detection_limits:
            lines += ["", _limits_text(self.detection_limits)]
        return "\n".join(lines)


def _limits_text(limits):
    """One line: each fault's detection limit, a limit shared by many faults stated once."""
    found = [v for v in limits.values() if v is not None]
    smallest = min(found, default=None)
    common = sum(1 for v in found if v == smallest)
    grouped = common >= 3
    listed = [
        f"{k} {v:g}" for k, v in limits.items() if v is not None and not (grouped and v == smallest)
    ]
    parts = [", ".join(listed)] if listed else []
    if grouped:
        parts.append(f"{smallest:g} for the {'other ' if listed else ''}{common} faults")
    never = [k for k, v in limits.items() if v is None]
    if never:
        parts.append("at no strength: " + ", ".join(never))
    return (
        "detection limits (the smallest calibrated strength from which every run is "
        "detected): " + "; ".join(parts)
    )


def calibrate(
    bank,
    fault_free_records,
    faulty_records,
    kappa=THRESHOLD_KAPPA,
    min_count=1,
    confirmation=DETECTION_CONFIRMATION,
    dt=1.0,
    mode=None,
    fill_gaps=True,
    range_tolerance=0.0,
    write=True,
    window=50.0,
    single_stage_margin=1.5,
    strength_runs=None,
    frozen_signals=True,
    envelope_records=None,
    n_jobs=None,
):
    """Learn thresholds, the signature table and the decision's tolerances into the bank.

    Parameters
    ----------
    bank : ResidualBank
        Model bank; ``bank.calibration["fdi"]`` is written when ``write``.
    fault_free_records : list of pandas.DataFrame
        Fault-free records not used for training the models.
    faulty_records : dict of str to list of (pandas.DataFrame, float)
        Fault label -> runs, each a record and the fault's onset time in s.
    kappa : float, default ``nnfdi.defaults.THRESHOLD_KAPPA``
        S_k0 = kappa * sigma_k.
    min_count : int, default 1
        Exceeding samples needed for a signature entry.
    confirmation : int, default ``nnfdi.defaults.DETECTION_CONFIRMATION``
        Stored with the thresholds; used for the detection delays of the summary and by
        the diagnoses that learn the tolerances (give the one the bank will be used with).
    dt : float, default 1.0
        Sampling period in s.
    mode : optional
        Passed to ``bank.residuals``.
    fill_gaps, range_tolerance
        Record handling, see :func:`nnfdi.fdi.prepare_record`.
    write : bool, default True
        Write the result into ``bank.calibration``. Then also learn, from the
        same records only, the single-stage test's detection ratio (fault-free
        records, ``learn_single_stage_ratio``), the frozen limits of the
        data-quality stage (fault-free records, ``learn_frozen_limits``) and, for a bank of
        strength-aware models, the outlaw points a fault's own model may show
        (faulty runs, ``learn_outlier_tolerance``) and the widening of the
        strength intervals (``strength_runs``, ``learn_interval_scale``); with
        ``strength_runs``, each fault's detection limit (``learn_detection_limits``).
    window : float, default 50.0
        Window T [s] of the diagnoses those learners run.
    single_stage_margin : float, default 1.5
        Margin of the single-stage ratio over its largest fault-free value.
    strength_runs : list of (str, pandas.DataFrame, float[, float]), optional
        Faulty runs at one known constant strength (fault label, record,
        strength, and the onset [s]) for the intervals and the detection
        limits; None leaves the intervals' scale at 1 and learns no limits.
    frozen_signals : bool, default True
        Learn the frozen limits of the data-quality stage (``learn_frozen_limits``):
        right for records of noisy transducers (a plant's, or simulated with
        noise), whose exact repeats can only be a stuck signal. False for
        noise-free simulations, where a signal holding still is the plant's own
        behaviour (a blocked rod holds X exactly): nothing is ever frozen then.
    envelope_records : list of pandas.DataFrame, optional
        Records of the operating region the models cover (their training
        records and the fault-free ones), for the training envelope
        (:class:`~nnfdi.fdi.TrainingEnvelope`); default ``fault_free_records``.
        The signals a faulty run moves out of it are left out of it.
    n_jobs : int or None, default None
        Threads of this process that compute the records' residuals and run
        the learners' diagnoses side by side (the kernels release the GIL);
        None or 1: one record after the other. The result is the same.

    Returns
    -------
    CalibrationSummary
    """
    labels = list(bank.fault_labels)
    if not fault_free_records:
        raise ValueError("calibrate needs at least one fault-free record")
    unknown = [lab for lab in faulty_records if lab not in labels or lab == FAULT_FREE]
    if unknown:
        raise CalibrationError(
            f"faulty runs for {unknown}, which are not faulty models of the bank ({labels[1:]})"
        )
    outputs = bank_outputs(bank)

    def own_residuals(record):
        """NNFM(0)'s residuals and the time of a record (computed in a thread)."""
        prepared, residuals = compute_residuals(bank, record, dt, mode, fill_gaps, range_tolerance)
        return prepared.frame["t"].to_numpy(), residuals[:, 0, :]

    r0_free = [r0 for _, r0 in map_records(own_residuals, fault_free_records, n_jobs)]
    detector = ThresholdDetector(kappa=kappa, confirmation=confirmation, outputs=outputs)
    detector.fit(r0_free)
    aged = _aged_thresholds(bank, fault_free_records, detector, dt, mode, fill_gaps,
                            range_tolerance, n_jobs)  # fmt: skip
    alarms = sum(int(detector.detect(r).alarm[np.isfinite(r).all(axis=1)].sum()) for r in r0_free)
    faulty_runs = [record for fault_runs in faulty_records.values() for record, _ in fault_runs]
    computed = iter(map_records(own_residuals, faulty_runs, n_jobs))
    runs = {}
    rows = []
    for label, fault_runs in faulty_records.items():
        runs[label] = []
        for j, (_, onset_time) in enumerate(fault_runs):
            t, r0 = next(computed)
            after = np.flatnonzero(t >= float(onset_time) - 1e-9 * dt)
            if len(after) == 0:
                raise ValueError(
                    f"onset {onset_time} s of run {j} of {label!r} is after the record's end"
                )
            onset = int(after[0])
            runs[label].append((r0, onset))
            detection = detector.detect(r0[onset:], timepts=t[onset:])
            rows.append(
                {
                    "fault": label,
                    "run": j,
                    "onset": float(t[onset]),
                    "tau": detection.tau,
                    "delay": detection.tau - float(t[onset]),
                    "alarms_before_onset": int(detector.detect(r0[:onset]).alarm.sum())
                    if onset
                    else 0,
                }
            )
    if not runs:
        raise ValueError("calibrate needs faulty runs to learn the signature table")
    table = SignatureTable(min_count=min_count, outputs=outputs).fit(runs, detector.thresholds_)
    if write:
        write_calibration(bank, detector, table, dt=dt)
        section = bank.calibration[CALIBRATION_KEY]
        if aged is not None:
            section[AGED_THRESHOLDS_KEY] = aged.to_dict()
        envelope = TrainingEnvelope().fit_excluding_fault_moved(
            fault_free_records if envelope_records is None else envelope_records, faulty_records
        )
        if envelope is not None:
            section["envelope"] = envelope.to_dict()
        _learn_tolerances(
            bank, fault_free_records, faulty_records, window, single_stage_margin, strength_runs,
            frozen_signals, confirmation, n_jobs,
        )  # fmt: skip
    return CalibrationSummary(
        thresholds=detector,
        signatures=table,
        fault_free_samples=int(detector.n_samples_),
        fault_free_alarms=alarms,
        runs=pd.DataFrame(
            rows, columns=["fault", "run", "onset", "tau", "delay", "alarms_before_onset"]
        ),
        faults_without_runs=[lab for lab in labels[1:] if lab not in runs],
        detection_limits=(
            (bank.calibration[CALIBRATION_KEY].get("detection_limits") or {}).get("limits")
            if write
            else None
        ),
        aged_thresholds=aged,
    )


#: Key of the age-aware NNFM(0)'s thresholds in ``bank.calibration["fdi"]``.
AGED_THRESHOLDS_KEY = "aged_thresholds"


def _aged_thresholds(bank, records, detector, dt, mode, fill_gaps, range_tolerance, n_jobs=None):
    """The thresholds of a bank's age-aware NNFM(0) from its handover on, or None.

    The age-aware model at age 0 on the fault-free records, the young plant: its own
    residuals there are as large as on a plant of the age it is evaluated at.
    """
    ageing = getattr(bank, "ageing_model", None)
    if ageing is None or not getattr(bank, "age_handover", 0.0) > 0:
        return None
    from nnfdi.nn import ModelBank

    own = bank.models[bank.index_of(0)]
    alone = ModelBank([replace(own, model=ageing.at_strength(0.0))],
                      residual_mode=bank.residual_mode)  # fmt: skip

    def own_residuals(record):
        return compute_residuals(alone, record, dt, mode, fill_gaps, range_tolerance)[1][:, 0, :]

    r0 = map_records(own_residuals, records, n_jobs)
    aged = ThresholdDetector(kappa=detector.kappa, confirmation=detector.confirmation,
                             outputs=detector.outputs)  # fmt: skip
    return aged.fit(r0)
