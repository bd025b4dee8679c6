"""The decision block: detection, group tracking, isolation and probabilities."""

from __future__ import annotations

import math
import numbers
import operator
import warnings
from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd

from nnfdi.defaults import (
    AMBIGUITY_RATIO,
    DEFAULT_SCHEME,
    DEFAULT_WINDOW_S,
    DETECTION_CONFIRMATION,
    GROWTH_WINDOW_S,
    MIN_GROWTH_PER_HOUR,
    STRENGTH_WINDOW_S,
)

from . import _kernels as K
from ._calibration import read_calibration
from ._envelope import TrainingEnvelope
from ._quality import Q_OK, QUALITY_STATES, describe_quality
from ._records import SampleReader, compute_residuals
from ._strength import StrengthEstimator
from .base import (
    FAULT_FREE,
    CalibrationError,
    MissingSampleWarning,
    NotCalibratedError,
    bank_outputs,
    record_columns,
)

__all__ = ["Diagnoser", "DiagnosisResult", "Diagnosis", "SCHEMES"]

#: Decision schemes, see :class:`Diagnoser`.
SCHEMES = {
    "hierarchical": K.SCHEME_HIERARCHICAL,
    "single-stage": K.SCHEME_SINGLE_STAGE,
    "combined": K.SCHEME_COMBINED,
}


def _read_aged_thresholds(bank, n_outputs):
    """The calibrated thresholds of a bank's age-aware NNFM(0), for its handover."""
    from ._calibration import AGED_THRESHOLDS_KEY
    from ._detection import ThresholdDetector

    entry = ((getattr(bank, "calibration", None) or {}).get("fdi") or {}).get(AGED_THRESHOLDS_KEY)
    if entry is None:
        raise NotCalibratedError(
            "the bank's age-aware NNFM(0) has no thresholds of its own "
            "(bank.calibration['fdi']['aged_thresholds']); run nnfdi calibrate again"
        )
    thresholds = np.ascontiguousarray(ThresholdDetector.from_dict(entry).thresholds_, np.float64)
    if thresholds.shape != (n_outputs,):
        raise CalibrationError(
            "the age-aware NNFM(0)'s thresholds and the bank disagree on the outputs"
        )
    return thresholds


def _probability_getter(idx):
    """Function picking the candidates' entries from a list of P (always a tuple)."""
    if not idx:
        return lambda p: ()
    if len(idx) == 1:
        m = idx[0]
        return lambda p: (p[m],)
    return operator.itemgetter(*idx)


def _none_if_nan(value):
    if value is None:
        return None
    value = float(value)
    return None if math.isnan(value) else value


@dataclass
class Diagnosis:
    """Final diagnosis over a record (or so far, for a monitor).

    Attributes
    ----------
    detected : bool
        A fault was detected.
    detection_time : float or None
        Time of the first detection in s.
    detection_method : {"threshold", "probability"} or None
        Thresholds on R_0, or the single-stage probability test.
    group : list of str
        Members of the signature group the candidates form (with
        ``"fault-free"`` for the undetectable group); the candidates
        themselves when they span several groups; empty before detection.
    group_name : str or None
        ``"G0"``, ``"G1"``, ... or the label of a directly isolated fault.
    candidates : list of str
        Candidates at the last sample.
    remaining : list of str
        Candidates not eliminated by threshold isolation.
    most_probable : str
        The isolation vote's winner at the last sample: the candidate that
        had the smallest distance D_i most often over the vote window
        (``vote_window`` of :class:`Diagnoser`; with 0, the one of the last
        sample), or ``"fault-free"`` when no fault was detected.
    probability : float or None
        Its probability P_i at the last sample (None when not computed).
    confidence : float or None
        Confidence factor CF at the last sample (0 when the vote keeps a
        fault that is not the last sample's leader).
    isolated_threshold : str or None
        The single candidate left by threshold isolation.
    isolation_time : float or None
        Time in s since which it is the only one left.
    scheme : str
        Decision scheme.
    window : float or None
        Window T in s (None: unlimited, delayed diagnosis).
    strength : float or None
        Estimated strength of the most probable fault at the last sample
        (a bank of strength-aware models only; None otherwise).
    strength_low, strength_high : float or None
        Its uncertainty interval.
    growth_per_hour : float or None
        Its growth in strength per hour, once significant (None before).
    ambiguous : list of str
        The candidates the decision cannot tell from the most probable one
        (probability at least ``nnfdi.defaults.AMBIGUITY_RATIO`` of its own), the most
        probable first;
        with more than one entry, name them all rather than the first.
    ambiguous_probabilities : list of float
        Their probabilities, in the same order.
    probability_leader : str or None
        The candidate of largest P_i at the last sample (the paper's most
        probable fault); another than ``most_probable`` where the isolation
        vote keeps a fault that has lost the lead. None when no fault was
        detected.
    """

    detected: bool
    detection_time: float | None
    detection_method: str | None
    group: list = field(default_factory=list)
    group_name: str | None = None
    candidates: list = field(default_factory=list)
    remaining: list = field(default_factory=list)
    most_probable: str = FAULT_FREE
    probability: float | None = None
    confidence: float | None = None
    isolated_threshold: str | None = None
    isolation_time: float | None = None
    scheme: str = "combined"
    window: float | None = None
    strength: float | None = None
    strength_low: float | None = None
    strength_high: float | None = None
    growth_per_hour: float | None = None
    ambiguous: list = field(default_factory=list)
    ambiguous_probabilities: list = field(default_factory=list)
    probability_leader: str | None = None

    def to_dict(self):
        """JSON-able dict of the fields."""
        return asdict(self)


DEFAULT_SINGLE_STAGE_RATIO = 2.0


def own_window(value, window, default):
    """A window [s] of a stage of its own (the strength estimate, the isolation vote):
    ``value``, else the decision window ``window`` when finite and > 0, else ``default``."""
    if value is not None:
        return float(value)
    if window is not None and 0 < window < math.inf:
        return float(window)
    return float(default)


class _Plan:
    """Constant arrays of one diagnoser configuration, as the kernel wants them."""

    def __init__(self, diagnoser):
        d = diagnoser
        d._validate_params()
        bank = d.bank
        self.labels = [str(lab) for lab in bank.fault_labels]
        numbers_ = list(bank.fault_numbers)
        self.n_models = len(self.labels)
        if len(bank) != self.n_models or len(numbers_) != self.n_models:
            raise CalibrationError("bank length, fault_numbers and fault_labels disagree")
        if self.n_models == 0 or numbers_[0] != 0:
            raise CalibrationError(
                "model 0 of the bank must be the fault-free model NNFM(0) "
                f"(fault_numbers start {numbers_[:3]})"
            )
        self.scheme_name = d.scheme
        scheme = SCHEMES[d.scheme]
        detector, table, cal_dt = read_calibration(bank, require=scheme != K.SCHEME_SINGLE_STAGE)
        if table is None and scheme != K.SCHEME_SINGLE_STAGE:
            raise NotCalibratedError(
                f"scheme {d.scheme!r} needs the signature table in bank.calibration['fdi']; "
                "run nnfdi.fdi.calibrate first"
            )
        self.dt = float(d.dt) if d.dt is not None else cal_dt
        self._quality_plan(d, bank)
        if detector is None:
            self.thresholds = np.full(2, np.inf)
        else:
            self.thresholds = np.ascontiguousarray(detector.thresholds_, dtype=np.float64)
        self.n_outputs = len(self.thresholds)
        self.table = table
        if table is not None:
            absent = [f for f in table.faults_ if f not in self.labels]
            if absent:
                raise CalibrationError(f"signature table has faults {absent} with no model")
            self.sig_masks = np.ascontiguousarray(table.masks(), dtype=np.int64)
            self.sig_model = np.array([self.labels.index(f) for f in table.faults_], np.int64)
            self.sig_group = np.array(
                [table.groups_.index(table.group_of(f)) for f in table.faults_], np.int64
            )
            self.group_size = np.array([len(g.faults) for g in table.groups_], np.int64)
            self.group_names = [g.name for g in table.groups_]
            self.group_members = [list(g.members) for g in table.groups_]
            min_count = int(table.min_count)
        else:
            self.sig_masks = np.zeros(0, np.int64)
            self.sig_model = np.zeros(0, np.int64)
            self.sig_group = np.zeros(0, np.int64)
            self.group_size = np.zeros(1, np.int64)
            self.group_names, self.group_members = [], []
            min_count = 1
        # models of the single stage: NNFM(0) plus the undetectable group (default)
        if d.single_stage_faults is not None:
            ss_faults = list(d.single_stage_faults)
        elif table is not None:
            ss_faults = [f for f in table.undetectable_faults if f in self.labels]
        else:
            ss_faults = self.labels[1:]
        absent = [f for f in ss_faults if f not in self.labels or f == FAULT_FREE]
        if absent:
            raise ValueError(f"single_stage_faults {absent} are not faulty models of the bank")
        self.ss_models = np.zeros(self.n_models, dtype=np.int64)
        self.ss_models[0] = 1
        self.ss_models[[self.labels.index(f) for f in ss_faults]] = 1
        ss_group = -1
        if table is not None and set(ss_faults) == set(table.undetectable_faults):
            ss_group = 0
        if d.window is None or math.isinf(d.window):
            self.window = None
            window_samples = 0
        else:
            self.window = float(d.window)
            window_samples = int(round(self.window / self.dt)) + 1
        self.window_samples = window_samples
        self.iparams = np.zeros(K.N_IPARAMS, dtype=np.int64)
        self.iparams[K.P_WINDOW] = window_samples
        self.iparams[K.P_CONFIRM] = d.confirmation
        tolerance = d.outlier_tolerance
        if tolerance is None:
            section = (getattr(bank, "calibration", None) or {}).get("fdi", {})
            tolerance = int(section.get("outlier_tolerance", 0))
        self.iparams[K.P_TOLERANCE] = tolerance
        self.iparams[K.P_MIN_COUNT] = min_count
        self.iparams[K.P_SCHEME] = scheme
        self.iparams[K.P_SS_GROUP] = ss_group
        self.iparams[K.P_RECOMPUTE] = max(window_samples, 1)
        self.vote_window = own_window(d.vote_window, self.window, DEFAULT_WINDOW_S)
        vote = self.vote_window
        self.vote_samples = int(round(vote / self.dt)) + 1 if vote > 0 else 0
        self.iparams[K.P_VOTE] = self.vote_samples
        self.fparams = np.zeros(K.N_FPARAMS, dtype=np.float64)
        self.fparams[K.F_DT] = self.dt
        ratio = d.single_stage_ratio
        if ratio is None:
            section = (getattr(bank, "calibration", None) or {}).get("fdi", {})
            ratio = float(section.get("single_stage_ratio", DEFAULT_SINGLE_STAGE_RATIO))
        self.single_stage_ratio = ratio
        self.fparams[K.F_RATIO] = ratio
        self.p_columns = [f"P_{lab}" for lab in self.labels]
        # index -1 (none) maps to the last entry
        self.labels_or_ff = np.array(self.labels + [FAULT_FREE], dtype=object)
        self.group_or_empty = np.array(self.group_names + [""], dtype=object)
        self.isolated_or_empty = np.array(self.labels + [""], dtype=object)
        self.labels_or_ff_list = self.labels + [FAULT_FREE]
        self.group_or_empty_list = self.group_names + [""]
        self.isolated_or_empty_list = self.labels + [""]
        self._strength_plan(d, bank, detector)
        self.age_tracker = None
        # the thresholds from the handover to the age-aware NNFM(0) on (the same throughout
        # without one)
        self.aged_thresholds = self.thresholds
        # the age estimate needs NNFM(0)'s thresholds and one-step-ahead residuals (a free
        # run's residuals depend on more than the samples of a period)
        if (
            getattr(bank, "ageing_model", None) is not None
            and detector is not None
            and not bank._mode(d.mode)
        ):
            from ._ageing import ChamberAgeTracker

            if bank.age_handover > 0:
                self.aged_thresholds = _read_aged_thresholds(bank, self.n_outputs)
            self.age_tracker = ChamberAgeTracker(
                bank, self.aged_thresholds, young_scale=self.thresholds, dt=self.dt
            )
        self.initial_age = float(d.initial_chamber_age)

    def _quality_plan(self, d, bank):
        """Refill length and frozen limits of the data-quality stage."""
        self.signal_columns = record_columns(bank_outputs(bank))[1:]
        if d.refill_samples is None:
            self.refill_samples = int(getattr(bank, "max_lag", 0))
        else:
            self.refill_samples = int(d.refill_samples)
        limits = d.frozen_limits
        if limits is None:
            section = (getattr(bank, "calibration", None) or {}).get("fdi", {})
            limits = section.get("frozen_limits")
        if limits is None:
            limits = 0
        if isinstance(limits, numbers.Integral):
            limits = dict.fromkeys(self.signal_columns, int(limits))
        unknown = [c for c in limits if c not in self.signal_columns]
        if unknown:
            raise ValueError(
                f"frozen limits name signal(s) {unknown}; the bank's signals are "
                f"{list(self.signal_columns)}"
            )
        self.frozen_limits = [int(limits.get(c, 0)) for c in self.signal_columns]
        self.envelope = None
        stored = (getattr(bank, "calibration", None) or {}).get("fdi", {}).get("envelope")
        if d.envelope and stored is not None:
            self.envelope = TrainingEnvelope.from_dict(stored)

    def reader(self, fill_gaps, range_tolerance):
        """The streaming reader and data-quality stage of this configuration."""
        return SampleReader(
            self.dt,
            fill_gaps,
            range_tolerance,
            outputs=self.signal_columns[4:],
            frozen_limits=self.frozen_limits,
            refill_samples=self.refill_samples,
            envelope=self.envelope,
        )

    def _strength_plan(self, d, bank, detector):
        """The strength estimator of a bank with strength-aware models (else None)."""
        grid = getattr(bank, "strength_grid", None)
        self.estimator = None
        self.graded = np.zeros(self.n_models, dtype=bool)
        self.strength_columns = []
        if grid is None:
            return
        self.graded = np.asarray(bank.graded, dtype=bool)
        if self.graded.shape != (self.n_models,):
            raise CalibrationError("bank.graded must flag each model of the bank")
        if detector is None:
            scale = np.ones(self.n_outputs)
        else:
            scale = np.asarray(detector.sigma_, dtype=np.float64)
        window_s = own_window(d.strength_window, self.window, STRENGTH_WINDOW_S)
        self.strength_window = window_s
        self.growth_window = float(d.growth_window)
        section = (getattr(bank, "calibration", None) or {}).get("fdi", {})
        self.interval_scale = float(section.get("strength_interval_scale", 1.0))
        self.estimator = StrengthEstimator(
            grid,
            scale,
            int(round(window_s / self.dt)) + 1,
            self.graded,
            growth_samples=max(2, int(round(self.growth_window / self.dt))),
            dt=self.dt,
            min_growth_per_hour=float(d.min_growth_per_hour),
        )
        self.strength_columns = [f"strength_{self.labels[m]}" for m in np.flatnonzero(self.graded)]

    def widen(self, strength, low, high):
        """The intervals scaled by the calibrated ``strength_interval_scale``.

        The estimator's interval accounts for the sensor noise; the models'
        own errors widen it by a factor learnt on the calibration runs
        (:func:`nnfdi.workflows.calibrate_damadics_bank`), kept within the grid.
        """
        k = self.interval_scale
        if k == 1.0:
            return low, high
        grid = self.estimator.grid
        return (
            np.maximum(grid[0], strength - k * (strength - low)),
            np.minimum(grid[-1], strength + k * (high - strength)),
        )

    def widen_one(self, strength, low, high):
        """``widen`` of one model's interval, in Python floats (the monitor's per-sample path)."""
        k = self.interval_scale
        if k == 1.0 or math.isnan(strength) or math.isnan(low) or math.isnan(high):
            return low, high  # NaN stays NaN, as in ``widen``
        grid = self.estimator.grid
        return (
            max(float(grid[0]), strength - k * (strength - low)),
            min(float(grid[-1]), strength + k * (high - strength)),
        )

    def growth_on(self, detection_index, n=None):
        """Samples the growth fit may use: a full strength window after the detection.

        Before detection the estimates describe fault-free data, and while the
        window still spans the onset a step of an abrupt fault looks like growth.
        ``detection_index``: per sample (array) or of the previous sample
        (scalar, with ``n`` the number of the current sample).
        """
        lag = self.estimator.window_samples
        if n is None:
            idx = np.asarray(detection_index)
            return (idx >= 0) & (np.arange(idx.size) - idx >= lag)
        return bool(detection_index >= 0 and n - detection_index >= lag)

    def constants(self, aged=False):
        """The decision kernel's constants; with ``aged``, those from the age handover on."""
        return (
            self.aged_thresholds if aged else self.thresholds,
            self.sig_masks,
            self.sig_model,
            self.sig_group,
            self.group_size,
            self.ss_models,
            self.iparams,
            self.fparams,
        )

    def new_state(self):
        return K.new_state(self.n_models, self.n_outputs, self.window_samples, self.vote_samples)

    def allocate(self, n):
        m, k = self.n_models, self.n_outputs
        return (
            np.empty((n, m)),
            np.empty((n, m)),
            np.empty((n, m, k)),
            np.empty(n),
            np.empty((n, K.N_OUT_I), dtype=np.int64),
            np.empty((n, k), dtype=np.int64),
            np.empty((n, m), dtype=np.int64),
        )

    def check_residuals(self, residuals):
        r = np.ascontiguousarray(residuals, dtype=np.float64)
        if self.estimator is not None:
            n_grid = self.estimator.grid.size
            if r.ndim != 4 or r.shape[1:] != (self.n_models, n_grid, self.n_outputs):
                raise ValueError(
                    "a bank with strength-aware models needs residuals of shape (n_samples, "
                    f"{self.n_models}, {n_grid}, {self.n_outputs}) (per strength of its grid); "
                    f"got {r.shape}"
                )
            return r
        if r.ndim != 3 or r.shape[1:] != (self.n_models, self.n_outputs):
            raise ValueError(
                f"residuals must have shape (n_samples, {self.n_models}, {self.n_outputs}); "
                f"got {r.shape}"
            )
        return r

    def final(self, last_p, last_cf, last_i, last_cand, time_of, last_strength=None):
        """Diagnosis from the outputs of the last sample.

        ``last_strength``: (strength, low, high, growth, significant) rows of
        the last sample, each of shape (n_models,), for a strength-aware bank.
        """
        det_idx = int(last_i[K.O_DET_IDX])
        tau = int(last_i[K.O_TAU])
        detected = det_idx >= 0
        method = None
        if detected:
            method = "threshold" if tau >= 0 and tau == det_idx else "probability"
        cand = [self.labels[m] for m in np.flatnonzero(last_cand & K.C_CANDIDATE)]
        rem = [self.labels[m] for m in np.flatnonzero(last_cand & K.C_REMAINING)]
        g = int(last_i[K.O_GROUP])
        best = int(last_i[K.O_BEST])
        iso = int(last_i[K.O_ISOLATED])
        iso_idx = int(last_i[K.O_ISO_IDX])
        if detected:
            most = self.labels[best] if best >= 0 else FAULT_FREE
        else:
            most = FAULT_FREE
        m_most = self.labels.index(most)
        lead = int(last_i[K.O_LEADER])
        leader = self.labels[lead] if detected and lead >= 0 else None
        probability = _none_if_nan(last_p[m_most])
        confidence = _none_if_nan(last_cf) if best == m_most else None
        if not detected:
            cand, rem = [], []
        sizes = {}
        if detected and last_strength is not None and self.graded[m_most]:
            est, low, high, growth, significant = (v[m_most] for v in last_strength)
            sizes = {
                "strength": _none_if_nan(est),
                "strength_low": _none_if_nan(low),
                "strength_high": _none_if_nan(high),
                "growth_per_hour": _none_if_nan(growth) if significant else None,
            }
        ambiguous = []
        if detected and probability is not None:
            ranked = sorted(
                (m for m in np.flatnonzero(last_cand & K.C_CANDIDATE) if np.isfinite(last_p[m])),
                key=lambda m: -last_p[m],
            )
            # the most probable fault first: after a vote it need not have the largest P
            ambiguous = [m_most] + [
                m for m in ranked if m != m_most and last_p[m] >= AMBIGUITY_RATIO * probability
            ]
        return Diagnosis(
            detected=detected,
            detection_time=time_of(det_idx) if detected else None,
            detection_method=method,
            group=(list(self.group_members[g]) if g >= 0 else cand) if detected else [],
            group_name=self.group_names[g] if (detected and g >= 0) else None,
            candidates=cand,
            remaining=rem,
            most_probable=most,
            probability=probability,
            confidence=confidence,
            isolated_threshold=self.labels[iso] if iso >= 0 else None,
            isolation_time=time_of(iso_idx) if iso >= 0 else None,
            scheme=self.scheme_name,
            window=self.window,
            ambiguous=[self.labels[m] for m in ambiguous],
            ambiguous_probabilities=[float(last_p[m]) for m in ambiguous],
            probability_leader=leader,
            **sizes,
        )


class DiagnosisResult:
    """Per-sample decisions and final diagnosis of one record.

    Attributes
    ----------
    timepts : ndarray of shape (n_samples,)
        Time in s (on the regular grid; filled gaps included).
    fault_labels : list of str
        Labels of the bank's models, in model order.
    residuals : ndarray of shape (n_samples, n_models, n_outputs)
        Residuals r_ki (NaN: missing or warm-up).
    three_valued : ndarray of shape (n_samples, n_outputs), int8
        +1 / -1 / 0 evaluation of R_0.
    alarm : ndarray of shape (n_samples,), bool
        Raw per-sample alarm.
    detected : ndarray of shape (n_samples,), bool
        Latched detection.
    detection_time : ndarray of shape (n_samples,)
        Time of the first detection in s, NaN before it.
    tau : ndarray of shape (n_samples,)
        Threshold detection time tau in s, NaN before it.
    missing : ndarray of shape (n_samples,), bool
        Some residual of the sample was NaN and was skipped.
    quality : ndarray of shape (n_samples,), int8
        Data-quality state of each sample, an index into
        ``nnfdi.fdi.QUALITY_STATES`` (all ok for :meth:`Diagnoser.run_residuals`).
    quality_flags : ndarray of shape (n_samples, n_signals), uint8
        Data-quality flags of each signal (CV, P1, P2, T1, outputs).
    candidates : ndarray of shape (n_samples, n_models), bool
        Models considered by the decision.
    remaining : ndarray of shape (n_samples, n_models), bool
        Candidates not eliminated by threshold isolation.
    probabilities : ndarray of shape (n_samples, n_models)
        P_i(t, T, tau) of the candidates, NaN for other models.
    distances : ndarray of shape (n_samples, n_models)
        D_i(t, T, tau) of every model under the active stage (NaN before).
    rho : ndarray of shape (n_samples, n_models, n_outputs)
        Cumulative residuals rho_ki(t, T, tau).
    confidence : ndarray of shape (n_samples,)
        CF(t, T, tau).
    most_probable : ndarray of shape (n_samples,), object
        Label of the most probable fault: once detected, the isolation
        vote's winner (``"fault-free"`` before any probability is computed).
    probability_leader : ndarray of shape (n_samples,), object
        Label of the smallest-distance candidate of each sample, before the
        vote (the paper's most probable fault).
    group : ndarray of shape (n_samples,), object
        Name of the group the candidates form, or ``""``.
    isolated : ndarray of shape (n_samples,), object
        Label isolated by thresholds, or ``""``.
    unknown_signature : ndarray of shape (n_samples,), bool
        Observed entries contained in no signature.
    stage : ndarray of shape (n_samples,), int8
        0 none, 1 hierarchical, 2 single stage.
    strengths : StrengthTrack or None
        For a bank of strength-aware models: per sample and model the
        estimated strength, its interval and growth
        (:class:`~nnfdi.fdi.StrengthTrack`); ``residuals`` are then the
        residuals at the estimates. None for fixed-strength banks.
    chamber_age : ndarray of shape (n_samples,) or None
        For a bank with an age-aware NNFM(0) (``ModelBank.ageing_model``), the
        estimated age of the plant's chamber each sample was decided at
        (``nnfdi.fdi.ChamberAgeTracker``); NNFM(0)'s ``residuals`` are those
        at it. None otherwise.
    age_aware_since : float or None
        With an age estimate: the time [s] of the first sample that the
        age-aware NNFM(0) decided, with its own thresholds (the first at or
        past the bank's ``age_handover``); None while the young plant's
        NNFM(0) decided every sample.
    diagnosis : Diagnosis
        Final diagnosis.
    """

    chamber_age = None
    age_aware_since = None

    def __init__(
        self, plan, timepts, residuals, outputs, missing_record=None, strengths=None, quality=None
    ):
        out_p, out_d, out_rho, out_cf, out_i, out_tv, out_cand = outputs
        n = len(timepts)
        if quality is None:
            quality = (
                np.zeros(n, dtype=np.int8),
                np.zeros((n, len(plan.signal_columns)), dtype=np.uint8),
            )
        self.quality, self.quality_flags = quality
        self.strengths = strengths
        self._plan = plan
        self.timepts = timepts
        self.fault_labels = list(plan.labels)
        self.residuals = residuals
        self.three_valued = out_tv.astype(np.int8)
        self.alarm = out_i[:, K.O_ALARM].astype(bool)
        self.detected = out_i[:, K.O_DETECTED].astype(bool)

        def times(idx):
            return np.where(idx >= 0, timepts[np.maximum(idx, 0)], np.nan)

        self.detection_time = times(out_i[:, K.O_DET_IDX])
        self.tau = times(out_i[:, K.O_TAU])
        self.missing = out_i[:, K.O_MISSING].astype(bool)
        if missing_record is not None:
            self.missing |= missing_record
        self.candidates = (out_cand & K.C_CANDIDATE).astype(bool)
        self.remaining = (out_cand & K.C_REMAINING).astype(bool)
        self.probabilities = out_p
        self.distances = out_d
        self.rho = out_rho
        self.confidence = out_cf
        self.most_probable = plan.labels_or_ff[out_i[:, K.O_BEST]]
        self.probability_leader = plan.labels_or_ff[out_i[:, K.O_LEADER]]
        self.group = plan.group_or_empty[out_i[:, K.O_GROUP]]
        self.isolated = plan.isolated_or_empty[out_i[:, K.O_ISOLATED]]
        self.unknown_signature = out_i[:, K.O_UNKNOWN].astype(bool)
        self.stage = out_i[:, K.O_STAGE].astype(np.int8)
        self._observed = out_i[:, K.O_OBSERVED]
        if len(timepts):
            last = None
            if strengths is not None:
                last = tuple(
                    getattr(strengths, name)[-1]
                    for name in (
                        "strength",
                        "strength_low",
                        "strength_high",
                        "growth_per_hour",
                        "growth_significant",
                    )
                )
            self.diagnosis = plan.final(
                out_p[-1],
                out_cf[-1],
                out_i[-1],
                out_cand[-1],
                lambda i: float(timepts[i]),
                last,
            )
        else:
            self.diagnosis = Diagnosis(False, None, None, scheme=plan.scheme_name)
        self._table = None

    @property
    def n_samples(self):
        """int: number of samples."""
        return len(self.timepts)

    def candidate_labels(self):
        """Per-sample candidates as tuples of labels, ndarray of shape (n_samples,)."""
        if self.n_samples == 0:
            return np.empty(0, dtype=object)
        unique, inverse = np.unique(self.candidates, axis=0, return_inverse=True)
        labels = np.array(self.fault_labels, dtype=object)
        tuples = np.empty(len(unique), dtype=object)
        for j, row in enumerate(unique):
            tuples[j] = tuple(labels[row])
        return tuples[np.ravel(inverse)]

    def quality_labels(self):
        """Per-sample data-quality phrases, ndarray of shape (n_samples,), object."""
        labels = np.array(QUALITY_STATES, dtype=object)[self.quality]
        columns = self._plan.signal_columns
        for i in np.flatnonzero(self.quality != Q_OK):
            labels[i] = describe_quality(self.quality[i], self.quality_flags[i], columns)
        return labels

    def undecided(self):
        """The samples that data quality kept from the decision, counted by reason.

        Returns
        -------
        dict of str to int
            Each data-quality phrase (``"frozen: T1"``, ``"outside the training
            envelope: P1"``, ``"absent"``, ...) and its number of samples, most
            frequent first; empty when every sample was decided.

        Notes
        -----
        A noise-free record given to a bank calibrated on noisy ones is frozen
        almost throughout (``"frozen: T1"``): DGen's temperature is constant
        without noise, which such a bank takes for a stuck sensor.
        """
        bad = np.flatnonzero(self.quality != Q_OK)
        if not len(bad):
            return {}
        phrases = self.quality_labels()[bad]
        names, counts = np.unique(phrases.astype(str), return_counts=True)
        order = np.argsort(-counts, kind="stable")
        return {str(names[i]): int(counts[i]) for i in order}

    def quality_episodes(self):
        """Stretches of samples whose data quality is not ok.

        Returns
        -------
        list of dict
            ``start`` and ``end`` (s, the first and last sample), ``samples`` and
            ``quality`` (the phrase of its first sample) of each stretch, in time
            order; a stretch ends at the first ok sample.
        """
        bad = self.quality != Q_OK
        if not bad.any():
            return []
        edges = np.diff(np.concatenate(([0], bad.astype(np.int8), [0])))
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
        columns = self._plan.signal_columns
        return [
            {
                "start": float(self.timepts[a]),
                "end": float(self.timepts[b]),
                "samples": int(b - a + 1),
                "quality": describe_quality(self.quality[a], self.quality_flags[a], columns),
            }
            for a, b in zip(starts, ends, strict=True)
        ]

    def to_pandas(self):
        """Per-sample decision table.

        Returns
        -------
        pandas.DataFrame
            Columns t, alarm, detected, tau (time of the first detection, s),
            missing, quality (the data-quality state, e.g. ``"ok"`` or
            ``"frozen: X"``), candidates (tuple of labels), group, isolated,
            unknown_signature, one column ``P_<label>`` per model of the bank
            (NaN when not a candidate), CF, most_probable (the isolation vote's
            winner), probability_leader (the largest P). With strength-aware
            models also ``strength_<label>`` per such model (its estimate,
            whether a candidate or not), and ``strength``, ``strength_low``,
            ``strength_high`` and ``growth_per_hour`` (NaN until significant)
            of the most probable fault once a fault is detected. With an
            age-aware NNFM(0), ``chamber_age``: the estimate of each sample.
        """
        if self._table is None:
            data = {
                "t": self.timepts,
                "alarm": self.alarm,
                "detected": self.detected,
                "tau": self.detection_time,
                "missing": self.missing,
                "quality": self.quality_labels(),
                "candidates": self.candidate_labels(),
                "group": self.group,
                "isolated": self.isolated,
                "unknown_signature": self.unknown_signature,
            }
            for j, col in enumerate(self._plan.p_columns):
                data[col] = self.probabilities[:, j]
            data["CF"] = self.confidence
            data["most_probable"] = self.most_probable
            data["probability_leader"] = self.probability_leader
            if self.strengths is not None:
                data.update(self._strength_columns())
            if self.chamber_age is not None:
                data["chamber_age"] = self.chamber_age
            self._table = pd.DataFrame(data)
        return self._table

    def _strength_columns(self):
        plan, track = self._plan, self.strengths
        cols = {}
        for m, name in zip(np.flatnonzero(plan.graded), plan.strength_columns, strict=True):
            cols[name] = track.strength[:, m]
        index = {lab: m for m, lab in enumerate(plan.labels)}
        best = np.array([index.get(lab, 0) for lab in self.most_probable], dtype=np.int64)
        shown = self.detected & plan.graded[best]
        rows = np.arange(self.n_samples)
        for name in ("strength", "strength_low", "strength_high"):
            cols[name] = np.where(shown, getattr(track, name)[rows, best], np.nan)
        growth = np.where(track.growth_significant, track.growth_per_hour, np.nan)
        cols["growth_per_hour"] = np.where(shown, growth[rows, best], np.nan)
        return cols

    @property
    def table(self):
        """pandas.DataFrame: :meth:`to_pandas`."""
        return self.to_pandas()

    def to_dict(self):
        """JSON-able final diagnosis and settings."""
        plan = self._plan
        return {
            "diagnosis": self.diagnosis.to_dict(),
            "n_samples": int(self.n_samples),
            "n_missing": int(self.missing.sum()),
            "quality": self._quality_summary(),
            "fault_labels": list(self.fault_labels),
            **(
                {}
                if self.chamber_age is None or not len(self.chamber_age)
                else {
                    "chamber_age": float(self.chamber_age[-1]),
                    "age_aware_since": self.age_aware_since,
                }
            ),
            "settings": {
                "scheme": plan.scheme_name,
                "window": plan.window,
                "window_samples": int(plan.window_samples),
                "vote_window": plan.vote_window,
                "dt": plan.dt,
                "confirmation": int(plan.iparams[K.P_CONFIRM]),
                "outlier_tolerance": int(plan.iparams[K.P_TOLERANCE]),
                "thresholds": [float(s) for s in plan.thresholds],
            },
        }

    def _quality_summary(self, max_episodes=100):
        counts = np.bincount(self.quality, minlength=len(QUALITY_STATES))
        episodes = self.quality_episodes()
        return {
            "samples": {name: int(c) for name, c in zip(QUALITY_STATES, counts, strict=True)},
            "n_episodes": len(episodes),
            "episodes": episodes[:max_episodes],
        }

    def __repr__(self):
        d = self.diagnosis
        return (
            f"DiagnosisResult(n_samples={self.n_samples}, detected={d.detected}, "
            f"detection_time={d.detection_time}, most_probable={d.most_probable!r}, "
            f"probability={d.probability}, confidence={d.confidence})"
        )


class Diagnoser:
    """Decision block of the FDI scheme with models of faulty behaviour.

    Parameters
    ----------
    bank : ResidualBank
        Bank of models NNFM(0..p), calibrated with :func:`calibrate` (thresholds
        and signature table in ``bank.calibration["fdi"]``).
    window : float or None, default ``nnfdi.defaults.DEFAULT_WINDOW_S`` (50 s)
        Window T of the cumulative residuals in s; ``None`` or ``inf`` for
        everything since tau (delayed diagnosis), 0 for the current sample only
        (immediate diagnosis).
    scheme : {"combined", "hierarchical", "single-stage"}, default ``nnfdi.defaults.DEFAULT_SCHEME``
        ``"hierarchical"``: thresholds on R_0 detect and give the signature
        group; probabilities and CF over the group's faulty models counted from
        tau. ``"single-stage"``: NNFM(0) and the single-stage faults from t = 0,
        probabilities including model 0; detection when some P_j, j >= 1,
        exceeds ``single_stage_ratio * P_0``. ``"combined"``: hierarchical,
        plus the single stage for the undetectable group until thresholds
        detect.
    confirmation : int, default ``nnfdi.defaults.DETECTION_CONFIRMATION`` (2)
        Consecutive samples needed to detect (thresholds: per output; single
        stage: of the probability test). 1 is the paper's rule (eq. (6)):
        detection at the first sample beyond a threshold.
    outlier_tolerance : int or None, default None
        Exceeding samples ("outlaw" points) of a faulty model tolerated after
        tau before it is eliminated by threshold isolation. None takes the
        tolerance learnt on the calibration runs by
        ``nnfdi.workflows.calibrate_damadics_bank`` (stored as
        ``bank.calibration["fdi"]["outlier_tolerance"]``), else 0.
    single_stage_faults : list of str, optional
        Faults of the single stage; default the undetectable group (all-zero
        signature), or every faulty model when the bank has no signature table.
    single_stage_ratio : float or None, default None
        Single-stage detection when max_j P_j > ratio * P_0. The paper's rule
        is ratio 1; but the undetectable group holds faults whose models are
        indistinguishable from NNFM(0) on X and F (f8, f14 on DAMADICS), whose
        P_j then exceeds P_0 on fault-free data about half of the time. None
        takes the ratio learnt on fault-free records by
        ``nnfdi.workflows.calibrate_damadics_bank`` (stored as
        ``bank.calibration["fdi"]["single_stage_ratio"]``), else 2.0.
    dt : float, optional
        Sampling period in s; default the calibration's (1 s).
    fill_gaps : bool, default True
        Absent samples are inserted as missing instead of raising.
    range_tolerance : float, default 0.0
        Tolerance on the range [0, 1] of the normalised signals.
    mode : optional
        Passed to ``bank.residuals`` and ``bank.streamer``.
    strength_window : float or None, default None
        Window in s over which the strength of each strength-aware model is
        estimated (least squares over the strengths of the bank's grid); None
        takes ``window`` when it is finite and > 0, else 50 s.
    growth_window : float, default 1800.0
        Window in s of the straight-line fit that gives each estimate's growth
        per hour (where the growth changed within it, the fit over its last
        half: :class:`nnfdi.fdi.StrengthEstimator`).
    min_growth_per_hour : float, default ``nnfdi.defaults.MIN_GROWTH_PER_HOUR``
        Smallest growth reported, in strength per hour.
    refill_samples : int or None, default None
        Samples after an absent, invalid or frozen one during which the
        decision stays suspended while the models' regressors refill with
        valid data; None takes the bank's ``max_lag``.
    frozen_limits : int, dict of str to int, or None, default None
        Repeats of one exact value that make a signal frozen (0: never), for
        every signal or per signal name; None takes the limits learnt on the
        fault-free calibration records (``bank.calibration["fdi"]
        ["frozen_limits"]``, :func:`~nnfdi.fdi.learn_frozen_limits`), else never.
    envelope : bool, default True
        Suspend the decision outside the bank's training envelope
        (``bank.calibration["fdi"]["envelope"]``, a
        :class:`~nnfdi.fdi.TrainingEnvelope` learnt at calibration) when the
        bank has one.
    initial_chamber_age : float in [0, 1], default 0.0
        For a bank with an age-aware NNFM(0) (``ModelBank.ageing_model``):
        the chamber age the estimate starts at (``ChamberAgeTracker``), for a
        plant known to be older than new; the estimate grows from it by at
        most ``nnfdi.defaults.AGE_MAX_STEP`` per period. At or past the bank's
        ``age_handover``, the age-aware NNFM(0) decides from the first
        sample.
    vote_window : float or None, default None
        The isolation vote, over this many seconds: once a fault is detected,
        the most probable fault of a sample is the candidate that had the
        largest P_i most often over the last ``vote_window`` (T_v/dt + 1
        samples since detection; a tie goes to the one that had it last).
        Where that is not the sample's own leader, CF is 0. None takes
        ``window`` when it is finite and > 0, else 50 s; 0 is the paper's
        rule: the least distance D_i of each sample decides (eq. (13)).

    Notes
    -----
    rho_ki(t, T, tau)^2 is the sum of r_ki(u)^2 dt over the samples u in
    (max(tau, t - T) - dt, t], i.e. the last T/dt + 1 samples since tau (T = 0:
    the current sample); D_i = sqrt(sum_k rho_ki^2); P_i = (1/D_i) / sum(1/D_k)
    over the candidates; CF = (P_max - P_second) / P_max. **Reading**: the
    single-stage test runs only while the window holds T/dt + 1 valid samples
    in a row (a single noisy sample, or a window thinned by missing ones,
    would otherwise decide it). Sums are running
    sums (Neumaier-compensated, recomputed exactly from the ring buffer every
    T/dt + 1 samples), O(1) per sample and model. NaN residuals are skipped
    and the sample is flagged missing.

    With a bank of strength-aware models (``bank.strength_grid``), the
    residuals of each such model are first computed at every strength of the
    grid; for each model the strength that minimises the sum of its squared
    residuals (scaled by the fault-free sigmas) over the strength window is
    estimated (``StrengthEstimator``), and the decision (D_i, P_i, CF,
    threshold isolation) uses the model's residuals at that estimate.

    References
    ----------
    Kourd, Lefebvre, Guersi (2014), "Neural networks and fault probability
    evaluation for diagnosis issues", Computational Intelligence and
    Neuroscience, article 370486, §4-§5.
    """

    _parameter_constraints = {
        "confirmation": ("int", 1),
        "outlier_tolerance": ("int", 0),
        "single_stage_ratio": ("real>", 0.0),
        "range_tolerance": ("real>=", 0.0),
        "strength_window": ("real>", 0.0),
        "vote_window": ("real>=", 0.0),
        "growth_window": ("real>", 0.0),
        "min_growth_per_hour": ("real>=", 0.0),
        "refill_samples": ("int", 0),
        "initial_chamber_age": ("real>=", 0.0),
    }

    def __init__(
        self,
        bank,
        window=DEFAULT_WINDOW_S,
        scheme=DEFAULT_SCHEME,
        confirmation=DETECTION_CONFIRMATION,
        outlier_tolerance=None,
        single_stage_faults=None,
        single_stage_ratio=None,
        dt=None,
        fill_gaps=True,
        range_tolerance=0.0,
        mode=None,
        strength_window=None,
        growth_window=GROWTH_WINDOW_S,
        min_growth_per_hour=MIN_GROWTH_PER_HOUR,
        refill_samples=None,
        frozen_limits=None,
        envelope=True,
        initial_chamber_age=0.0,
        vote_window=None,
    ):
        self.bank = bank
        self.window = window
        self.scheme = scheme
        self.confirmation = confirmation
        self.outlier_tolerance = outlier_tolerance
        self.single_stage_faults = single_stage_faults
        self.single_stage_ratio = single_stage_ratio
        self.dt = dt
        self.fill_gaps = fill_gaps
        self.range_tolerance = range_tolerance
        self.mode = mode
        self.strength_window = strength_window
        self.growth_window = growth_window
        self.min_growth_per_hour = min_growth_per_hour
        self.refill_samples = refill_samples
        self.frozen_limits = frozen_limits
        self.envelope = envelope
        self.initial_chamber_age = initial_chamber_age
        self.vote_window = vote_window

    def _validate_params(self):
        if self.scheme not in SCHEMES:
            raise ValueError(
                f"parameter 'scheme' must be one of {list(SCHEMES)}; got {self.scheme!r}"
            )
        for name, (kind, low) in self._parameter_constraints.items():
            v = getattr(self, name)
            if v is None and name in (
                "single_stage_ratio", "strength_window", "outlier_tolerance", "refill_samples",
                "vote_window",
            ):  # fmt: skip
                continue
            if kind == "int":
                ok = isinstance(v, numbers.Integral) and not isinstance(v, bool) and v >= low
                what = f"an int >= {low}"
            else:
                ok = isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)
                ok = ok and (v > low if kind == "real>" else v >= low)
                what = f"a finite real {'>' if kind == 'real>' else '>='} {low}"
            if not ok:
                raise ValueError(f"parameter {name!r} must be {what}; got {v!r}")
        w = self.window
        if w is not None and not (
            isinstance(w, numbers.Real) and not isinstance(w, bool) and w >= 0 and not np.isnan(w)
        ):
            raise ValueError(f"parameter 'window' must be None or a real >= 0 (s); got {w!r}")
        if self.dt is not None and not (
            isinstance(self.dt, numbers.Real) and math.isfinite(self.dt) and self.dt > 0
        ):
            raise ValueError(f"parameter 'dt' must be None or a real > 0 (s); got {self.dt!r}")
        if self.initial_chamber_age > 1.0:
            raise ValueError(
                "parameter 'initial_chamber_age' must be a chamber age in [0, 1]; got "
                f"{self.initial_chamber_age!r}"
            )
        if self.initial_chamber_age and getattr(self.bank, "ageing_model", None) is None:
            raise ValueError(
                "parameter 'initial_chamber_age' needs a bank with an age-aware NNFM(0) "
                "(nnfdi train trains one on simulated records)"
            )
        limits = self.frozen_limits
        values = limits.values() if isinstance(limits, dict) else [limits]
        if limits is not None and not all(
            isinstance(v, numbers.Integral) and not isinstance(v, bool) and v >= 0 for v in values
        ):
            raise ValueError(
                "parameter 'frozen_limits' must be None, an int >= 0 or a dict of signal name "
                f"to int >= 0; got {limits!r}"
            )

    def run(self, record):
        """Diagnose a whole record.

        Parameters
        ----------
        record : pandas.DataFrame
            Columns t, CV, P1, P2, T1 and the bank's outputs (normalised, 1 s
            sampling).

        Returns
        -------
        DiagnosisResult

        Warns
        -----
        MissingSampleWarning
            When NaN or absent samples were flagged missing.
        """
        plan = _Plan(self)
        prepared, residuals = compute_residuals(
            self.bank,
            record,
            plan.dt,
            self.mode,
            self.fill_gaps,
            self.range_tolerance,
            grid=plan.estimator is not None,
            frozen_limits=plan.frozen_limits,
            refill_samples=plan.refill_samples,
            envelope=plan.envelope,
        )
        ages, handover = None, None
        if plan.age_tracker is not None:
            from nnfdi.nn._regressors import record_arrays

            U, Y = record_arrays(prepared.frame, self.bank.outputs)
            ages = plan.age_tracker.track(U, Y, residuals, plan.initial_age)
            # the first sample the age-aware NNFM(0) decides (sample 0 when it is NNFM(0)
            # from the start, whose thresholds are then the bank's own)
            aged = np.flatnonzero(ages >= self.bank.age_handover)
            handover = int(aged[0]) if aged.size else None
        if prepared.n_nan or prepared.n_filled:
            warnings.warn(
                f"{prepared.n_nan} sample(s) with NaN or out-of-range values and "
                f"{prepared.n_filled} absent sample(s) are flagged missing and skipped in the sums",
                MissingSampleWarning,
                stacklevel=2,
            )
        residuals = plan.check_residuals(residuals)
        result = self._run(
            plan,
            residuals,
            prepared.frame["t"].to_numpy(),
            prepared.missing,
            (prepared.quality, prepared.quality_flags),
            handover,
        )
        result.chamber_age = ages
        if handover is not None:
            result.age_aware_since = float(prepared.frame["t"].iloc[handover])
        return result

    def run_residuals(self, residuals, timepts=None):
        """Diagnose precomputed residuals of the bank's models.

        Parameters
        ----------
        residuals : array_like of shape (n_samples, n_models, n_outputs)
            Residuals on the regular grid (NaN: missing); of shape
            (n_samples, n_models, n_grid, n_outputs), per strength of the
            grid, for a bank of strength-aware models.
        timepts : array_like of shape (n_samples,), optional
            Time in s; ``dt * arange(n_samples)`` by default.

        Returns
        -------
        DiagnosisResult
        """
        plan = _Plan(self)
        r = plan.check_residuals(residuals)
        if timepts is None:
            timepts = plan.dt * np.arange(len(r), dtype=np.float64)
        timepts = np.asarray(timepts, dtype=np.float64)
        if timepts.shape != (len(r),):
            raise ValueError(f"timepts must have shape ({len(r)},); got {timepts.shape}")
        return self._run(plan, r, timepts, None)

    def _run(self, plan, residuals, timepts, missing_record, quality=None, handover=None):
        """The decision over the residuals; from sample ``handover`` on (the age-aware
        NNFM(0)'s first), with the age-aware model's thresholds."""
        track = None
        grid_residuals = residuals
        if plan.estimator is not None:
            track = plan.estimator.run(grid_residuals)
            residuals = np.ascontiguousarray(track.residuals)
        outputs = plan.allocate(len(residuals))
        state = plan.new_state()
        if handover is None:
            K._diagnose_record(residuals, *plan.constants(), *state, *outputs)
        else:
            # the kernel's state carries over, as in the monitor, whose thresholds change
            # in place at the handover
            for rows, aged in ((slice(0, handover), False), (slice(handover, None), True)):
                K._diagnose_record(residuals[rows], *plan.constants(aged), *state,
                                   *(o[rows] for o in outputs))  # fmt: skip
        if track is not None:
            # The growth fit needs the detection time, which the decision gives; the
            # estimates and residuals do not depend on it, so the second pass only
            # changes the growth columns.
            growth_on = plan.growth_on(outputs[4][:, K.O_DET_IDX])
            track = plan.estimator.run(grid_residuals, growth_on)
            track.strength_low, track.strength_high = plan.widen(
                track.strength, track.strength_low, track.strength_high
            )
        return DiagnosisResult(plan, timepts, residuals, outputs, missing_record, track, quality)

    def monitor(self):
        """A streaming twin of :meth:`run` (same results, sample by sample).

        Returns
        -------
        Monitor
        """
        from ._monitor import Monitor

        return Monitor(self)
