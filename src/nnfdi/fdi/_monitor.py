"""The streaming decision block: one sample in, one decision out, and a state that can be saved.

:class:`Monitor` is the streaming twin of :meth:`Diagnoser.run
<nnfdi.fdi.Diagnoser.run>` (the same decisions, sample by sample);
:class:`SampleDecision` is its decision at one sample. A monitor's whole state
(the models' regressors, the window sums, the strength estimates, the data
quality and the last time) is saved with :meth:`Monitor.save_state` and resumed
with :meth:`Monitor.load_state`, so a restarted monitor goes on exactly where
the saved one was.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from . import _kernels as K
from ._diagnoser import Diagnosis, _none_if_nan, _Plan, _probability_getter
from ._fused import _monitor_graded_sample_packed, _monitor_sample_packed
from ._quality import Q_OK, QUALITY_STATES, describe_quality
from .base import FusableGradedStreamer, FusableStreamer

__all__ = ["Monitor", "SampleDecision", "MonitorStateError", "STATE_FORMAT", "STATE_VERSION"]

#: Format tag and version of a saved monitor state (version 2: the decision state holds the
#: isolation vote; version 3: the strength state holds the sums of neighbour products;
#: version 4: the growth state holds the sums of its recent half and the smallest growth).
STATE_FORMAT = "nnfdi-monitor-state"
STATE_VERSION = 4
_STRENGTH_FIELDS = ("strength", "low", "high", "grid_index", "growth", "significant")


class MonitorStateError(ValueError):
    """A saved monitor state cannot be resumed: damaged, foreign, or of another configuration."""


_CACHE_LIMIT = 1024
_packed_kernel = K._diagnose_sample_packed
_fused_kernel = _monitor_sample_packed
_fused_graded_kernel = _monitor_graded_sample_packed
_O_ALARM, _O_DETECTED, _O_DET_IDX, _O_TAU = K.O_ALARM, K.O_DETECTED, K.O_DET_IDX, K.O_TAU
_O_MISSING, _O_BEST, _O_ISOLATED, _O_ISO_IDX = K.O_MISSING, K.O_BEST, K.O_ISOLATED, K.O_ISO_IDX
_O_GROUP, _O_UNKNOWN = K.O_GROUP, K.O_UNKNOWN


class SampleDecision:
    """Decision of the monitor at one sample.

    Attributes
    ----------
    t : float
        Time in s.
    alarm : bool
        Raw alarm: some |r_k0| > S_k0 at this sample.
    detected : bool
        Latched detection.
    detection_time : float or None
        Time of the first detection in s.
    missing : bool
        Some residual of this sample was NaN and was skipped.
    quality : str
        Data-quality state of the sample: ``"ok"``, ``"absent"``,
        ``"refilling"``, or ``"invalid: <signals>"`` / ``"frozen: <signals>"`` /
        ``"outside the training envelope: <signals>"``
        (see :mod:`nnfdi.fdi._quality`); the decision is suspended (the
        sample's residuals are skipped) whenever it is not ``"ok"``.
    candidates : tuple of str
        Models considered by the decision at this sample.
    group : str
        Name of the group the candidates form, or ``""``.
    isolated : str
        Label isolated by thresholds, or ``""``.
    candidate_probabilities : tuple of float
        P_i of each candidate, in the order of ``candidates``.
    confidence : float
        CF (NaN when no probabilities are computed; 0 where the isolation vote
        keeps a candidate that is not the sample's leader).
    most_probable : str
        Once detected, the isolation vote's winner: the candidate that had
        the smallest distance most often over the vote window (``vote_window``
        of :class:`Diagnoser`; with 0, the smallest-distance candidate of
        this sample); ``"fault-free"`` before any probability.
    unknown_signature : bool
        The observed entries are contained in no signature.
    candidate_strengths : tuple of float
        Estimated strength of each candidate (NaN for a model that is not
        strength-aware), in the order of ``candidates``.
    strength, strength_low, strength_high : float
        Estimated strength of the most probable fault and its interval (NaN
        when not estimated).
    growth_per_hour : float
        Its growth in strength per hour once significant, else NaN.
    """

    __slots__ = (
        "t",
        "alarm",
        "detected",
        "detection_time",
        "missing",
        "candidates",
        "group",
        "isolated",
        "candidate_probabilities",
        "confidence",
        "most_probable",
        "unknown_signature",
        "candidate_strengths",
        "strength",
        "strength_low",
        "strength_high",
        "growth_per_hour",
        "quality",
    )

    def __init__(
        self,
        t,
        alarm,
        detected,
        detection_time,
        missing,
        candidates,
        group,
        isolated,
        candidate_probabilities,
        confidence,
        most_probable,
        unknown_signature,
        candidate_strengths=(),
        strength=math.nan,
        strength_low=math.nan,
        strength_high=math.nan,
        growth_per_hour=math.nan,
        quality="ok",
    ):
        self.t = t
        self.alarm = alarm
        self.detected = detected
        self.detection_time = detection_time
        self.missing = missing
        self.candidates = candidates
        self.group = group
        self.isolated = isolated
        self.candidate_probabilities = candidate_probabilities
        self.confidence = confidence
        self.most_probable = most_probable
        self.unknown_signature = unknown_signature
        self.candidate_strengths = candidate_strengths
        self.strength = strength
        self.strength_low = strength_low
        self.strength_high = strength_high
        self.growth_per_hour = growth_per_hour
        self.quality = quality

    @property
    def probabilities(self):
        """dict of str to float: P_i of each candidate."""
        return dict(zip(self.candidates, self.candidate_probabilities, strict=True))

    def to_dict(self):
        """Dict of the fields, with ``probabilities`` as a dict and NaN CF as None."""
        d = {name: getattr(self, name) for name in self.__slots__}
        del d["candidate_probabilities"]
        d["candidates"] = list(self.candidates)
        d["probabilities"] = self.probabilities
        d["confidence"] = _none_if_nan(self.confidence)
        d["candidate_strengths"] = [_none_if_nan(v) for v in self.candidate_strengths]
        for name in ("strength", "strength_low", "strength_high", "growth_per_hour"):
            d[name] = _none_if_nan(d[name])
        return d

    def __eq__(self, other):
        if not isinstance(other, SampleDecision):
            return NotImplemented
        return all(_same(getattr(self, name), getattr(other, name)) for name in self.__slots__)

    __hash__ = None

    def __repr__(self):
        fields = ", ".join(f"{name}={getattr(self, name)!r}" for name in self.__slots__)
        return f"SampleDecision({fields})"


def _same(a, b):
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


class Monitor:
    """Streaming decision block; create with :meth:`Diagnoser.monitor`.

    Its state is proportional to the number of models (and to the window
    length in samples, a fixed-size ring buffer); nothing grows with the
    record.

    Parameters
    ----------
    diagnoser : Diagnoser
        Configuration and bank.
    """

    def __init__(self, diagnoser):
        self._plan = _Plan(diagnoser)
        self._diagnoser = diagnoser
        self._streamer = None
        self._reader = self._plan.reader(diagnoser.fill_gaps, diagnoser.range_tolerance)
        self._cand_cache = {}
        self._fingerprint = None
        plan = self._plan
        self._nan_row = np.full((plan.n_models, plan.n_outputs), np.nan)
        self._strength_stream = None
        self._streamed_shape = self._nan_row.shape
        if plan.estimator is not None:
            self._strength_stream = plan.estimator.stream()
            self._streamed_shape = (plan.n_models, plan.estimator.grid.size, plan.n_outputs)
        self._nan_streamed = np.full(self._streamed_shape, np.nan)
        self._age_stream = None
        if plan.age_tracker is not None:
            from ._ageing import AgeStream

            self._age_stream = AgeStream(plan.age_tracker, plan.n_outputs)
        self.reset()

    def reset(self):
        """Start a new record: clear the state and reset the bank's streamer."""
        plan = self._plan
        names = (
            "thresholds",
            "sig_masks",
            "sig_model",
            "sig_group",
            "group_size",
            "ss_models",
            "iparams",
            "fparams",
        )
        arrays = dict(zip(names, plan.constants(), strict=True))
        arrays.update(zip(("istate", "elim", "sums", "ring"), plan.new_state(), strict=True))
        outputs = ("out_p", "out_d", "out_rho", "out_cf", "out_i", "out_tv", "out_cand")
        arrays.update(zip(outputs, plan.allocate(1), strict=True))
        self._fbuf, self._ibuf, self._offsets, self._views = K.pack(arrays)
        self._row_i = self._views["out_i"][0]
        self._row_cand = self._views["out_cand"][0]
        self._row_p = self._views["out_p"][0]
        self._row_cf = self._views["out_cf"]
        self._times = {}
        self._t = None
        self._n = 0
        self._reader.reset()
        self._streamer = None
        self._fused = None
        self._fused_graded = False
        self._last_strength = None
        self._last_r = None
        if self._strength_stream is not None:
            self._strength_stream.reset()
        if self._age_stream is not None:
            self._age_stream.reset(plan.initial_age)
            if self._diagnoser.bank.aged(plan.initial_age):
                self._views["thresholds"][:] = plan.aged_thresholds

    @property
    def chamber_age(self):
        """float or None: the estimated age of the plant's chamber the next sample is decided
        at, for a bank with an age-aware NNFM(0) (``nnfdi.fdi.ChamberAgeTracker``)."""
        return None if self._age_stream is None else self._age_stream.age

    def _age_push(self, values, r):
        """Give one sample to the age estimate. A new estimate at or past the bank's handover
        age writes the age-aware NNFM(0) at it over NNFM(0), in place, and its thresholds
        over the decision's (the kernel reads them from its buffer, which the saved state
        holds)."""
        changed = self._age_stream.push(values, r[0] if r.ndim == 2 else r[0, 0],
                                        r if r.ndim == 3 else None)  # fmt: skip
        if changed is not None:
            self._streamer.write_parameters(*changed)
            self._views["thresholds"][:] = self._plan.aged_thresholds

    @property
    def n_samples(self):
        """int: samples processed since the last reset (filled gaps included)."""
        return self._n

    @property
    def signal_columns(self):
        """list of str: the signals of a sample after ``t`` (``CV, P1, P2, T1``, the outputs)."""
        return list(self._plan.signal_columns)

    @property
    def labels(self):
        """list of str: the bank's labels, the fault-free model first."""
        return list(self._plan.labels)

    @property
    def thresholds(self):
        """ndarray of shape (n_outputs,): the detection thresholds S_k0 of NNFM(0)'s residuals
        (the age-aware NNFM(0)'s once it has taken over)."""
        return np.array(self._views["thresholds"], dtype=np.float64)

    @property
    def reference_residuals(self):
        """ndarray of shape (n_outputs,): NNFM(0)'s residuals at the last sample of :meth:`update`.

        ``measured - estimate`` of the fault-free model for each output (X, F,
        ...), so the model's estimate is the measured value minus it; NaN while
        the model's lags fill and for a sample whose decision is suspended (its
        data quality is not ``"ok"``), and before the first sample.
        """
        r = self._last_r
        if r is None:
            return np.full(self._plan.n_outputs, np.nan)
        return np.array(r[0, 0] if r.ndim == 3 else r[0], dtype=np.float64)

    @property
    def last_t(self):
        """float or None: time of the last sample processed (s); None before any."""
        return self._t

    # ------------------------------------------------------------------ saved state
    def fingerprint(self):
        """str: identity of the bank and configuration whose state this monitor holds.

        A SHA-256 over the decision's constants (thresholds, signatures,
        parameters), the strength stage's, the data-quality settings, the
        bank's calibration and, when its streamer tells it, the bank's weights.
        Computed once per monitor: its constants are copied when it is built.
        """
        if self._fingerprint is None:
            self._fingerprint = self._compute_fingerprint()
        return self._fingerprint

    def _compute_fingerprint(self):
        plan = self._plan
        digest = hashlib.sha256()
        for array in plan.constants():
            digest.update(np.ascontiguousarray(array).tobytes())
        if plan.estimator is not None:
            for array in plan.estimator._constants():
                digest.update(np.ascontiguousarray(array).tobytes())
        bank = self._diagnoser.bank
        extra = {
            "labels": plan.labels,
            "signals": list(plan.signal_columns),
            "frozen_limits": plan.frozen_limits,
            "refill_samples": plan.refill_samples,
            "interval_scale": getattr(plan, "interval_scale", None),
            "calibration": getattr(bank, "calibration", None),
        }
        digest.update(json.dumps(extra, sort_keys=True, default=str).encode())
        if self._streamer is None:
            self._start_streamer()
        weights = getattr(self._streamer, "fingerprint", None)
        if weights is not None:
            digest.update(weights().encode())
        return digest.hexdigest()

    def save_state(self, path, extra=None):
        """Write the monitor's whole state to ``path`` atomically.

        The file is one ``.npz`` (no pickle): the packed decision and strength
        state, the bank streamer's regressors and a JSON header (format,
        version, fingerprint, last time, data quality, and ``extra``). It is
        written to a temporary file in the same folder, flushed to disk and
        renamed over ``path``, so a crash leaves either the old or the new state.

        Parameters
        ----------
        path : str or Path
            Target file (``.npz`` is not appended).
        extra : dict, optional
            JSON-able data saved with the state (for example the alarm
            handler's ``state_dict()``); :meth:`load_state` returns it.
        """
        path = Path(path)
        if self._streamer is None:
            self._start_streamer()
        arrays = {"decision_fbuf": self._fbuf, "decision_ibuf": self._ibuf}
        header = {
            "format": STATE_FORMAT,
            "version": STATE_VERSION,
            "fingerprint": self.fingerprint(),
            "n": self._n,
            "t": self._t,
            "times": {str(k): list(v) for k, v in self._times.items()},
            "reader": self._reader.state_dict(),
            "fused": self._fused is not None,
            "extra": extra,
        }
        if self._fused is not None:
            arrays["fused_state"], arrays["fused_control"] = self._fused[2], self._fused[3]
        else:
            streamer = self._streamer.state_dict()
            header["streamer"] = {k: v for k, v in streamer.items() if k not in ("rows", "counter")}
            if "rows" in streamer:
                arrays["streamer_rows"] = streamer["rows"]
                arrays["streamer_counter"] = streamer["counter"]
        if self._strength_stream is not None:
            arrays["strength_fbuf"], arrays["strength_ibuf"] = self._strength_stream.state_arrays()
        if self._age_stream is not None:
            (arrays["age_scalars"], arrays["age_values"], arrays["age_r0"],
             arrays["age_fits"]) = self._age_stream.state_arrays()  # fmt: skip
        header["has_last_strength"] = self._last_strength is not None
        if self._last_strength is not None:
            for name, value in zip(_STRENGTH_FIELDS, self._last_strength, strict=True):
                arrays[f"last_{name}"] = np.asarray(value)
        arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, **arrays)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    def load_state(self, path):
        """Resume from a state written by :meth:`save_state`.

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        dict or None
            The ``extra`` saved with the state.

        Raises
        ------
        MonitorStateError
            The file is not a monitor state, is damaged, has another format
            version, or was saved by another bank or configuration.
        """
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {name: data[name] for name in data.files}
        except FileNotFoundError:
            raise
        except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
            # numpy says that a file that is no .npz archive "contains pickled data" and how to
            # unpickle it: advice a state file, which is never pickled, must not pass on
            reason = "not an .npz archive" if "pickle" in str(exc) else str(exc)
            raise MonitorStateError(f"{path}: not a monitor state file ({reason})") from None
        try:
            header = json.loads(bytes(arrays.pop("header")).decode())
        except (KeyError, UnicodeDecodeError, json.JSONDecodeError):
            raise MonitorStateError(f"{path}: not a monitor state file (no header)") from None
        if not isinstance(header, dict) or header.get("format") != STATE_FORMAT:
            raise MonitorStateError(f"{path}: not a monitor state file (format {STATE_FORMAT!r})")
        if header.get("version") != STATE_VERSION:
            raise MonitorStateError(
                f"{path}: monitor state version {header.get('version')!r}; this nnfdi reads "
                f"version {STATE_VERSION}"
            )
        self.reset()
        if header.get("fingerprint") != self.fingerprint():
            raise MonitorStateError(
                f"{path}: saved by another bank or configuration (thresholds, signatures, "
                "settings or weights differ, or an older nnfdi wrote it); start without it or "
                "with the bank that wrote it"
            )
        try:
            self._restore(header, arrays)
        except (KeyError, TypeError, ValueError) as exc:
            self.reset()
            raise MonitorStateError(f"{path}: damaged monitor state ({exc})") from None
        return header.get("extra")

    def _restore(self, header, arrays):
        for name, buf in (("decision_fbuf", self._fbuf), ("decision_ibuf", self._ibuf)):
            if arrays[name].shape != buf.shape:
                raise ValueError(f"{name} has shape {arrays[name].shape}, expected {buf.shape}")
            np.copyto(buf, arrays[name])
        if bool(header["fused"]) != (self._fused is not None):
            raise ValueError("saved with another streaming path")
        if self._fused is not None:
            for j, name in ((2, "fused_state"), (3, "fused_control")):
                saved = arrays[name]
                if name == "fused_state" and saved.ndim == 1 and saved.size > self._fused[j].size:
                    # earlier states carried the bank kernel's scratch after the stream's state
                    saved = saved[: self._fused[j].size]
                if saved.shape != self._fused[j].shape:
                    raise ValueError(f"{name} has shape {arrays[name].shape}")
                np.copyto(self._fused[j], saved)
        else:
            streamer = dict(header["streamer"])
            if "streamer_rows" in arrays:
                streamer["rows"] = arrays["streamer_rows"]
                streamer["counter"] = arrays["streamer_counter"]
            self._streamer.load_state_dict(streamer)
        if self._strength_stream is not None:
            stream = self._strength_stream
            stream.load_state_arrays(arrays["strength_fbuf"], arrays["strength_ibuf"])
        if self._age_stream is not None:
            saved = (arrays["age_scalars"], arrays["age_values"], arrays["age_r0"],
                     arrays.get("age_fits"))  # fmt: skip
            self._streamer.write_parameters(*self._age_stream.load_state_arrays(*saved))
        if header["has_last_strength"]:
            self._last_strength = tuple(arrays[f"last_{name}"] for name in _STRENGTH_FIELDS)
        self._reader.load_state_dict(header["reader"])
        self._times = {int(k): (int(v[0]), float(v[1])) for k, v in header["times"].items()}
        self._n = int(header["n"])
        self._t = None if header["t"] is None else float(header["t"])

    def _start_streamer(self):
        # with an age estimate the streamer's NNFM(0) changes in place: a copy of the bank's own
        own = {"private": True} if self._age_stream is not None else {}
        self._streamer = self._diagnoser.bank.streamer(mode=self._diagnoser.mode, **own)
        streamer = self._streamer
        if self._age_stream is not None and self._age_stream.age != 0.0:
            streamer.write_parameters(*self._diagnoser.bank.age_parameters(self._age_stream.age))
        # a bank of nnfdi.nn NARX models: evaluated inside the decision kernel, the strength
        # estimate of strength-aware models too
        if self._strength_stream is None and isinstance(streamer, FusableStreamer):
            fc, ic, nst, ctl = streamer.one_stream_kernel()
            self._fused = (fc, ic, nst, ctl, np.empty(self._nan_row.shape))
        elif self._strength_stream is not None and isinstance(streamer, FusableGradedStreamer):
            columns = np.ascontiguousarray(streamer.grid_columns, dtype=np.int64)
            if columns.shape != self._streamed_shape[:2]:
                return  # not the grid of the decision's strength stage: the general path
            fc, ic, nst, ctl = streamer.one_stream_kernel()
            est = np.empty((int(streamer.n_estimates), self._plan.n_outputs))
            self._fused = (fc, ic, nst, ctl, est, columns, np.empty(self._streamed_shape))
            self._fused_graded = True

    def _growth_on(self):
        """Whether this sample may enter the growth fit of the size estimates."""
        # the detection sample is latched, so the previous sample's value is this one's
        # whenever the growth can be on (a full window after detection)
        return self._n > 0 and self._plan.growth_on(int(self._row_i[_O_DET_IDX]), self._n)

    def _graded_sample(self, values, missing):
        """One sample through the fused kernel of a strength-aware bank (models, size, decision)."""
        fc, ic, nst, ctl, est, columns, grid_r = self._fused
        stream = self._strength_stream
        _fused_graded_kernel(values, missing, self._growth_on(), fc, ic, nst, ctl, est, columns,
                             grid_r, *stream.packed(), self._fbuf, self._ibuf,
                             self._offsets)  # fmt: skip
        self._last_r = grid_r
        self._last_strength = stream.last_sample()
        if self._age_stream is not None:
            self._age_push(values, grid_r)

    def _streamer_update(self, values):
        r = self._streamer.update(np.array(values[:4]), np.array(values[4:]))
        r = np.ascontiguousarray(r, dtype=np.float64)
        if r.shape != self._streamed_shape:
            raise ValueError(
                f"bank streamer returned residuals of shape {r.shape}; expected "
                f"{self._streamed_shape}"
            )
        return r

    def update(self, sample):
        """Process one sample of the record.

        Parameters
        ----------
        sample : mapping or sequence
            t, CV, P1, P2, T1 and the bank's outputs X, F, ... (a dict, a
            pandas Series or a sequence in that order). Absent samples
            before it (time gap) are processed as missing samples first.

        Returns
        -------
        SampleDecision
            The decision of this sample (:meth:`update_all` also gives those
            of the absent samples before it).
        """
        return self._update(sample, None)

    def update_all(self, sample):
        """:meth:`update`, returning the decisions of the absent samples before it too.

        Returns
        -------
        list of SampleDecision
            One per absent sample filled before this one (quality
            ``"absent"``), then this sample's.
        """
        decisions = []
        decisions.append(self._update(sample, decisions))
        return decisions

    def _update(self, sample, gap_decisions):
        t, values, state, flags, gap = self._reader.read(sample)
        last_t = self._t
        suspended = state != Q_OK
        quality = describe_quality(state, flags, self._plan.signal_columns) if suspended else "ok"
        if self._streamer is None:
            self._start_streamer()
        dt = self._plan.dt
        if self._fused_graded:
            for j, (gap_values, gap_state) in enumerate(gap):
                self._graded_sample(np.array(gap_values, dtype=np.float64), True)
                d = self._decision(last_t + (j + 1) * dt, QUALITY_STATES[gap_state])
                if gap_decisions is not None:
                    gap_decisions.append(d)
            self._graded_sample(np.array(values, dtype=np.float64), suspended)
            return self._decision(t, quality)
        if self._fused is not None:
            fc, ic, nst, ctl, r = self._fused
            bufs = (self._fbuf, self._ibuf, self._offsets)
            ageing = self._age_stream is not None
            for j, (gap_values, gap_state) in enumerate(gap):
                held = np.array(gap_values, dtype=np.float64)
                _fused_kernel(held, True, fc, ic, nst, ctl, r, *bufs)
                d = self._decision(last_t + (j + 1) * dt, QUALITY_STATES[gap_state])
                if ageing:
                    self._age_push(held, r)
                if gap_decisions is not None:
                    gap_decisions.append(d)
            current = np.array(values, dtype=np.float64)
            _fused_kernel(current, suspended, fc, ic, nst, ctl, r, *bufs)
            self._last_r = r
            decision = self._decision(t, quality)
            if ageing:
                self._age_push(current, r)
            return decision
        for j, (gap_values, gap_state) in enumerate(gap):
            self._streamer_update(gap_values)
            d = self._step(self._nan_streamed, last_t + (j + 1) * dt, QUALITY_STATES[gap_state])
            if self._age_stream is not None:
                self._age_push(np.array(gap_values, dtype=np.float64), self._nan_streamed)
            if gap_decisions is not None:
                gap_decisions.append(d)
        r = self._streamer_update(values)
        if suspended:
            r = self._nan_streamed
        self._last_r = r
        decision = self._step(r, t, quality)
        if self._age_stream is not None:
            self._age_push(np.array(values, dtype=np.float64), r)
        return decision

    def update_residuals(self, residuals, t=None):
        """Process one sample of precomputed residuals.

        Parameters
        ----------
        residuals : array_like of shape (n_models, n_outputs)
            Residuals of the sample (NaN: missing); of shape (n_models,
            n_grid, n_outputs) for a bank of strength-aware models.
        t : float, optional
            Time in s; ``dt * sample number`` by default.

        Returns
        -------
        SampleDecision
        """
        r = np.ascontiguousarray(residuals, dtype=np.float64)
        if r.shape != self._streamed_shape:
            raise ValueError(f"residuals must have shape {self._streamed_shape}; got {r.shape}")
        if t is None:
            t = self._n * self._plan.dt
        return self._step(r, float(t))

    def _step(self, r, t, quality="ok"):
        if self._strength_stream is not None:
            out = self._strength_stream.update(r, self._growth_on())
            r = np.ascontiguousarray(out[0])
            # the intervals are widened when read (``_sizes``, ``diagnosis``), not per sample
            self._last_strength = (out.strength, out.strength_low, out.strength_high, *out[4:])
        _packed_kernel(r, self._fbuf, self._ibuf, self._offsets)
        return self._decision(t, quality)

    def _sizes(self, getter, best):
        """Strength fields of a SampleDecision (candidates', then the most probable's).

        ``getter`` picks the candidates' entries, as it does their probabilities.
        """
        if self._last_strength is None:
            return ()
        est, low, high, _, growth, significant = self._last_strength
        plan = self._plan
        cand = getter(est.tolist())
        if best < 0 or not plan.graded[best]:
            return (cand,)
        g = float(growth[best]) if significant[best] else math.nan
        e = float(est[best])
        lo, hi = plan.widen_one(e, float(low[best]), float(high[best]))
        return (cand, e, lo, hi, g)

    def _decision(self, t, quality="ok"):
        """The decision of the sample the kernel just processed, at time ``t``."""
        plan = self._plan
        n = self._n
        self._n = n + 1
        self._t = t
        row = self._row_i.tolist()
        times = self._times
        if row[_O_DET_IDX] == n:
            times[_O_DET_IDX] = (n, t)
        if row[_O_TAU] == n:
            times[_O_TAU] = (n, t)
        if row[_O_ISO_IDX] == n:
            times[_O_ISO_IDX] = (n, t)
        key = self._row_cand.tobytes()
        cached = self._cand_cache.get(key)
        if cached is None:
            idx = [int(m) for m in np.flatnonzero(self._row_cand)]
            labels = tuple(plan.labels[m] for m in idx)
            cached = (labels, _probability_getter(idx))
            if len(self._cand_cache) < _CACHE_LIMIT:
                self._cand_cache[key] = cached
        labels, getter = cached
        best = row[_O_BEST]
        sizes = self._sizes(getter, best if row[_O_DETECTED] == 1 else -1)
        return SampleDecision(
            t,
            row[_O_ALARM] == 1,
            row[_O_DETECTED] == 1,
            times[_O_DET_IDX][1] if row[_O_DET_IDX] >= 0 else None,
            row[_O_MISSING] == 1,
            labels,
            plan.group_or_empty_list[row[_O_GROUP]],
            plan.isolated_or_empty_list[row[_O_ISOLATED]],
            getter(self._row_p.tolist()),
            self._row_cf.tolist()[0],
            plan.labels_or_ff_list[row[_O_BEST]],
            row[_O_UNKNOWN] == 1,
            *sizes,
            quality=quality,
        )

    @property
    def diagnosis(self):
        """Diagnosis so far (as :attr:`DiagnosisResult.diagnosis` at this sample)."""
        if self._n == 0:
            return Diagnosis(False, None, None, scheme=self._plan.scheme_name)
        v = self._views
        by_index = dict(self._times.values())
        last = None
        if self._last_strength is not None:
            est, low, high, _, growth, significant = self._last_strength
            low, high = self._plan.widen(est, low, high)
            last = (est, low, high, growth, significant)
        return self._plan.final(
            v["out_p"][0],
            v["out_cf"][0],
            v["out_i"][0],
            v["out_cand"][0],
            by_index.__getitem__,
            last,
        )
