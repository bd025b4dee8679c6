"""Decision block of the FDI scheme: detection, isolation, probabilities.

The decision engine of the seed paper (Kourd, Lefebvre, Guersi 2014, §4-§5;
spec ``fdi-method.md`` §3-§4) on the residuals of a bank of models of
fault-free and faulty behaviour (any object following
:class:`~nnfdi.fdi.base.ResidualBank`).

Calibration
-----------
calibrate
    Thresholds and signature table from fault-free and faulty records; stored
    in ``bank.calibration["fdi"]``.
CalibrationSummary
    What :func:`calibrate` learnt (thresholds, table, delays, false alarms).
write_calibration, read_calibration
    Store / load thresholds and signature table in ``bank.calibration``.

Detection (thresholds on R_0)
-----------------------------
ThresholdDetector
    S_k0 = kappa * sigma_k; three-valued residuals; tau_k and tau.
Detection
    Per-sample alarm, latched detection, tau_k, tau of one record.
three_valued_residuals
    +1 / -1 / 0 evaluation of residuals against thresholds.

Signatures and groups
---------------------
SignatureTable
    Binary signatures (paper Table 4) learnt from faulty runs; groups,
    directly isolated and undetectable faults; DataFrame, CSV, text, dict.
SignatureGroup
    Faults sharing one signature.

Probabilities
-------------
fault_distances
    D_i = sqrt(sum_k rho_ki^2), eq. (9).
fault_probabilities
    P_i = (1/D_i) / sum_k (1/D_k) with the zero-distance rule, eqs. (11), (14).
confidence_factor
    CF = (P_max - P_second) / P_max, eq. (15).

Diagnosis (batch and streaming)
-------------------------------
Diagnoser
    Hierarchical, single-stage and combined schemes; ``run(record)``,
    ``run_residuals(residuals)`` and ``monitor()``.
DiagnosisResult
    Per-sample decisions (``to_pandas()``) and the final ``diagnosis``.
Diagnosis
    Final diagnosis: detection, group, candidates, most probable fault,
    probability, confidence, threshold isolation.
Monitor, SampleDecision
    Streaming twin of ``Diagnoser.run`` and its per-sample decision; a
    monitor's state is saved and resumed with ``save_state`` / ``load_state``
    (``MonitorStateError`` for a file that cannot be resumed).

Fault size
----------
StrengthEstimator
    Online least-squares estimate of each strength-aware model's fault
    strength over a window, its interval and growth per hour.
StrengthTrack
    Its per-sample output over a record.

The plant's age
---------------
ChamberAgeTracker
    Online estimate of the age of DABLib's servomotor chamber for a bank with
    an age-aware NNFM(0) (``ModelBank.ageing_model``), so that NNFM(0) follows a
    plant that ages over long runs: from the bank's ``age_handover`` on, the
    age-aware model at the estimate, with thresholds of its own, replaces the
    young plant's NNFM(0).

Data quality
------------
QUALITY_STATES
    ok, absent, invalid, frozen, refilling: the state of each sample before the
    decision; only ok samples reach it.
assess_quality, QualityTracker
    The data-quality stage in batch and streaming.
learn_frozen_limits
    Per signal, the repeats of one value that make it frozen, from fault-free records.
TrainingEnvelope
    The operating points a bank's data covered (ranges and a novelty measure);
    the decision is suspended outside it.

Records
-------
prepare_record
    Validate a record and put it on its time grid (gaps, NaN handling).
compute_residuals
    Validated record and the bank's residuals, NaN at missing samples.

Errors and warnings
-------------------
RecordError, MissingColumnError, SamplingPeriodError, TimeGapError,
OutOfRangeError, NotCalibratedError, CalibrationError (all ValueError),
MissingSampleWarning (UserWarning).
"""

from ._ageing import ChamberAgeTracker
from ._calibration import CalibrationSummary, calibrate, read_calibration, write_calibration
from ._detection import Detection, ThresholdDetector, three_valued_residuals
from ._diagnoser import SCHEMES, Diagnoser, Diagnosis, DiagnosisResult
from ._envelope import TrainingEnvelope
from ._monitor import Monitor, MonitorStateError, SampleDecision
from ._probabilities import confidence_factor, fault_distances, fault_probabilities
from ._quality import QUALITY_STATES, QualityTracker, assess_quality, learn_frozen_limits
from ._records import PreparedRecord, compute_residuals, prepare_record
from ._signatures import SignatureGroup, SignatureTable
from ._strength import StrengthEstimator, StrengthTrack
from ._tuning import (
    learn_detection_limits,
    learn_interval_scale,
    learn_outlier_tolerance,
    learn_single_stage_ratio,
)
from .base import (
    CALIBRATION_KEY,
    FAULT_FREE,
    CalibrationError,
    FusableGradedStreamer,
    FusableStreamer,
    MissingColumnError,
    MissingSampleWarning,
    NotCalibratedError,
    OutOfRangeError,
    RecordError,
    ResidualBank,
    ResidualStreamer,
    SamplingPeriodError,
    TimeGapError,
    entry_names,
)

__all__ = [
    # the plant's age
    "ChamberAgeTracker",
    # calibration
    "calibrate",
    "CalibrationSummary",
    "write_calibration",
    "read_calibration",
    "CALIBRATION_KEY",
    # detection
    "ThresholdDetector",
    "Detection",
    "three_valued_residuals",
    # signatures
    "SignatureTable",
    "SignatureGroup",
    "entry_names",
    # probabilities
    "fault_distances",
    "fault_probabilities",
    "confidence_factor",
    # diagnosis
    "Diagnoser",
    "DiagnosisResult",
    "Diagnosis",
    "Monitor",
    "MonitorStateError",
    "SampleDecision",
    "SCHEMES",
    "FAULT_FREE",
    # fault size
    "StrengthEstimator",
    "StrengthTrack",
    # data quality
    "QUALITY_STATES",
    "QualityTracker",
    "assess_quality",
    "learn_frozen_limits",
    "TrainingEnvelope",
    # records
    "prepare_record",
    "compute_residuals",
    "PreparedRecord",
    # protocol
    "ResidualBank",
    "ResidualStreamer",
    "FusableGradedStreamer",
    "FusableStreamer",
    # errors
    "RecordError",
    "MissingColumnError",
    "SamplingPeriodError",
    "TimeGapError",
    "OutOfRangeError",
    "NotCalibratedError",
    "CalibrationError",
    "MissingSampleWarning",
    # learnt from calibration records
    "learn_detection_limits",
    "learn_interval_scale",
    "learn_outlier_tolerance",
    "learn_single_stage_ratio",
]
