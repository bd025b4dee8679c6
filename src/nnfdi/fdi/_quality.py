"""The data-quality stage: what each sample's data are worth before any decision.

Every sample of a record (and of a stream) gets a data-quality *state*, and every
signal of it a set of data-quality *flags*, before the residuals reach the
decision. The rules, the same in batch (:func:`assess_quality`) and in streaming
(:class:`QualityTracker`):

- **absent**: no sample at this time of the grid (a time gap, filled), or a
  sample without a single value (every signal NaN: a disconnected source);
- **invalid**: some signal is NaN or infinite, or a finite value lies outside
  ``[-range_tolerance, 1 + range_tolerance]`` (normalised transducer outputs);
  the models receive that signal's last valid value instead;
- **frozen**: some signal has repeated exactly the same value for at least its
  frozen limit of samples (a stuck transducer or a stalled data link). The limits
  are learnt per signal from the fault-free calibration records
  (:func:`learn_frozen_limits`): one more than the longest run of one value seen
  there, so that a noisy transducer, which never repeats a value, is frozen at
  its first exact repeat, before a stale value reaches the decision; a signal
  that holds still in its own fault-free data (a noise-free simulation, a
  controller in manual) is never called frozen. A value at an end of the range (exactly 0 or 1: a
  transducer saturated at its range, as DABLib's are) is saturation, not a
  frozen signal, and breaks a run;
- **outside**: the operating point (CV, P1, P2, T1) lies outside the bank's
  training envelope (:class:`~nnfdi.fdi.TrainingEnvelope`): a signal outside its
  range, or a combination never seen; the models would extrapolate;
- **refilling**: the sample is valid, but one of the last ``refill_samples``
  samples was not (the bank's ``max_lag``): the models' lagged regressors still
  hold values from before, so the residuals would compare the plant with a model
  fed stale data;
- **ok**: none of the above.

Only the residuals of **ok** samples reach detection, isolation, probabilities
and size estimation; the residuals of every other sample are NaN, skipped in
every sum and count (the decision is *suspended*). The models still receive
every sample (held values where a signal is missing), so their state stays
defined and is refilled with valid data as soon as the data come back.

A frozen signal is reported as a data-quality problem, never as a fault: the
decision is suspended while it lasts. DABLib's sensor faults (f13 on X, f14 on
Ps', f19 on F) are biases and drifts of a live signal, which a frozen value is
not, so no fault label is the matching one.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "QUALITY_STATES",
    "QualityTracker",
    "assess_quality",
    "learn_frozen_limits",
    "describe_quality",
]

#: Data-quality states of a sample, by code.
QUALITY_STATES = ("ok", "absent", "invalid", "frozen", "refilling", "outside")
Q_OK, Q_ABSENT, Q_INVALID, Q_FROZEN, Q_REFILLING, Q_OUTSIDE = range(6)

#: Data-quality flags of a signal at a sample (bits).
FLAG_ABSENT = 1
FLAG_NOT_FINITE = 2
FLAG_OUT_OF_RANGE = 4
FLAG_FROZEN = 8
FLAG_OUTSIDE = 16
#: Flags of a value the models cannot use (they get the signal's last valid value instead).
UNUSABLE_FLAGS = FLAG_ABSENT | FLAG_NOT_FINITE | FLAG_OUT_OF_RANGE

#: Fewest samples of one value that make a signal frozen, whatever was learnt.
MIN_FROZEN_SAMPLES = 2
#: A signal that repeats one value over this share of a fault-free record is never frozen.
STILL_SHARE = 0.1


def _sample_states(flags, refill_samples):
    """State codes (n,) from per-signal flags (n, n_signals), refilling included."""
    n = len(flags)
    state = np.full(n, Q_OK, dtype=np.int8)
    outside = (flags & FLAG_OUTSIDE).any(axis=1)
    frozen = (flags & FLAG_FROZEN).any(axis=1)
    invalid = (flags & (FLAG_NOT_FINITE | FLAG_OUT_OF_RANGE)).any(axis=1)
    absent = (flags & FLAG_ABSENT).any(axis=1)
    state[outside] = Q_OUTSIDE
    state[frozen] = Q_FROZEN
    state[invalid] = Q_INVALID
    state[absent] = Q_ABSENT
    bad = state != Q_OK
    if refill_samples > 0 and bad.any():
        index = np.arange(n)
        last_bad = np.maximum.accumulate(np.where(bad, index, -1))
        refilling = ~bad & (last_bad >= 0) & (index - last_bad <= refill_samples)
        state[refilling] = Q_REFILLING
    return state


def _repeat_runs(values):
    """Per column, how many samples in a row (this one included) hold this exact value.

    Non-finite values and the range's ends (0 and 1, saturation) count 0 and
    break a run.
    """
    n, s = values.shape
    runs = np.zeros((n, s), dtype=np.int64)
    if n == 0:
        return runs
    with np.errstate(invalid="ignore"):
        finite = np.isfinite(values) & (values != 0.0) & (values != 1.0)
    same = np.zeros((n, s), dtype=bool)
    same[1:] = (values[1:] == values[:-1]) & finite[1:] & finite[:-1]
    index = np.arange(n)[:, None]
    # a run starts wherever the value is not the previous one's
    start = np.where(same, -1, index)
    start = np.maximum.accumulate(start, axis=0)
    runs = np.where(finite, index - start + 1, 0)
    return runs


def assess_quality(
    values,
    absent,
    frozen_limits=None,
    refill_samples=0,
    range_tolerance=0.0,
    envelope=None,
    envelope_columns=None,
):
    """Data-quality flags and states of a record on its time grid.

    Parameters
    ----------
    values : ndarray of shape (n_samples, n_signals)
        The signals as recorded (NaN where absent or not a number).
    absent : ndarray of shape (n_samples,), bool
        Samples inserted to fill time gaps.
    frozen_limits : sequence of int or None, optional
        Per signal, the repeats of one value that make it frozen (0 or None: never).
    refill_samples : int, default 0
        Samples after a bad one whose regressors still hold its data.
    range_tolerance : float, default 0.0
        Valid values lie in ``[-range_tolerance, 1 + range_tolerance]``.
    envelope : TrainingEnvelope, optional
        The bank's training envelope; none by default.
    envelope_columns : sequence of int, optional
        Columns of ``values`` holding the envelope's signals, in its order.

    Returns
    -------
    state : ndarray of shape (n_samples,), int8
        Index into :data:`QUALITY_STATES`.
    flags : ndarray of shape (n_samples, n_signals), uint8
        ``FLAG_*`` bits per signal.
    """
    values = np.asarray(values, dtype=np.float64)
    n, s = values.shape
    flags = np.zeros((n, s), dtype=np.uint8)
    # a sample without a single value is no sample (a source that is disconnected)
    absent = np.asarray(absent, dtype=bool) | (np.isnan(values).all(axis=1) if s else False)
    flags[absent] |= FLAG_ABSENT
    not_finite = ~np.isfinite(values) & ~absent[:, None]
    flags[not_finite] |= FLAG_NOT_FINITE
    lo, hi = -range_tolerance, 1.0 + range_tolerance
    with np.errstate(invalid="ignore"):
        outside = np.isfinite(values) & ((values < lo) | (values > hi))
    flags[outside] |= FLAG_OUT_OF_RANGE
    limits = _limits(frozen_limits, s)
    if limits.any():
        usable = np.where(outside, np.nan, values)
        runs = _repeat_runs(usable)
        frozen = (limits > 0) & (runs >= np.where(limits > 0, limits, 1))
        flags[frozen] |= FLAG_FROZEN
    if envelope is not None:
        cols = list(envelope_columns)
        judged = np.where(outside, np.nan, values)[:, cols]
        out = envelope.outside(judged) & (flags[:, cols] == 0)
        sub = flags[:, cols]
        sub[out] |= FLAG_OUTSIDE
        flags[:, cols] = sub
    return _sample_states(flags, int(refill_samples)), flags


def _limits(frozen_limits, n_signals):
    if frozen_limits is None:
        return np.zeros(n_signals, dtype=np.int64)
    limits = np.array([0 if v is None else int(v) for v in frozen_limits], dtype=np.int64)
    if limits.shape != (n_signals,):
        raise ValueError(f"frozen limits for {limits.size} signals; the record has {n_signals}")
    return limits


class QualityTracker:
    """Streaming twin of :func:`assess_quality`, one sample at a time.

    Parameters
    ----------
    n_signals : int
        Signals per sample (CV, P1, P2, T1 and the outputs).
    frozen_limits, refill_samples, range_tolerance
        As in :func:`assess_quality`.
    """

    def __init__(
        self,
        n_signals,
        frozen_limits=None,
        refill_samples=0,
        range_tolerance=0.0,
        envelope=None,
        envelope_columns=None,
    ):
        self.n_signals = int(n_signals)
        self.frozen_limits = _limits(frozen_limits, self.n_signals).tolist()
        self.refill_samples = int(refill_samples)
        self.range_tolerance = float(range_tolerance)
        self.envelope = envelope
        self.envelope_columns = None if envelope is None else list(envelope_columns)
        self.reset()

    def reset(self):
        """Forget the past samples."""
        self._last = [math.nan] * self.n_signals
        self._runs = [0] * self.n_signals
        self._since_bad = None  # samples since the last bad one (None: none yet)

    def state_dict(self):
        """The tracker's state as plain data (for a monitor that restarts)."""
        return {
            "last": [None if math.isnan(v) else v for v in self._last],
            "runs": list(self._runs),
            "since_bad": self._since_bad,
        }

    def load_state_dict(self, state):
        """Resume from :meth:`state_dict`."""
        self._last = [math.nan if v is None else float(v) for v in state["last"]]
        self._runs = [int(v) for v in state["runs"]]
        since = state["since_bad"]
        self._since_bad = None if since is None else int(since)

    def _state(self, bad):
        if bad != Q_OK:
            self._since_bad = 0
            return bad
        if self._since_bad is None:
            return Q_OK
        self._since_bad += 1
        if self._since_bad <= self.refill_samples:
            return Q_REFILLING
        self._since_bad = None
        return Q_OK

    def absent(self):
        """Quality of an absent sample (a time gap): ``(state, flags)``."""
        self._runs = [0] * self.n_signals
        self._last = [math.nan] * self.n_signals
        return self._state(Q_ABSENT), [FLAG_ABSENT] * self.n_signals

    def update(self, row):
        """Quality of one sample.

        Parameters
        ----------
        row : sequence of float
            The signals as received (NaN where not a number).

        Returns
        -------
        state : int
            Index into :data:`QUALITY_STATES`.
        flags : list of int
            ``FLAG_*`` bits per signal.
        """
        if row[0] != row[0] and all(v != v for v in row):  # no value at all: an absent sample
            return self.absent()
        lo, hi = -self.range_tolerance, 1.0 + self.range_tolerance
        flags = [0] * self.n_signals
        invalid = frozen = False
        last, runs, limits = self._last, self._runs, self.frozen_limits
        isfinite = math.isfinite
        for j, v in enumerate(row):
            if not isfinite(v):
                flags[j] = FLAG_NOT_FINITE
                invalid = True
                runs[j] = 0
                last[j] = math.nan
                continue
            if v < lo or v > hi:
                flags[j] = FLAG_OUT_OF_RANGE
                invalid = True
                runs[j] = 0
                last[j] = math.nan
                continue
            if v == 0.0 or v == 1.0:
                runs[j] = 0  # saturated at the range's end
                last[j] = math.nan
                continue
            runs[j] = runs[j] + 1 if v == last[j] else 1
            last[j] = v
            if limits[j] and runs[j] >= limits[j]:
                flags[j] = FLAG_FROZEN
                frozen = True
        outside = False
        if self.envelope is not None:
            cols = self.envelope_columns
            judged = [math.nan if flags[j] & FLAG_OUT_OF_RANGE else row[j] for j in cols]
            for j, out in zip(cols, self.envelope.outside_one(judged), strict=True):
                if out and not flags[j]:
                    flags[j] = FLAG_OUTSIDE
                    outside = True
        if invalid:
            bad = Q_INVALID
        elif frozen:
            bad = Q_FROZEN
        else:
            bad = Q_OUTSIDE if outside else Q_OK
        return self._state(bad), flags


def learn_frozen_limits(records, columns):
    """Per signal, the repeats of one value that make it frozen, from fault-free records.

    A signal's limit is one more than the longest run of one exact value seen
    in the records (values at the range's ends excluded), and at least
    :data:`MIN_FROZEN_SAMPLES`: the signal is frozen as soon as it holds a
    value longer than it ever does when healthy. A signal that holds one value
    over :data:`STILL_SHARE` of some record (it does not move in its own
    fault-free data) gets 0: never frozen.

    Parameters
    ----------
    records : iterable of pandas.DataFrame
        Fault-free records.
    columns : sequence of str
        The signals, in the order of the samples (CV, P1, P2, T1, outputs).

    Returns
    -------
    list of int
        One limit per column (0: never frozen).
    """
    longest = np.zeros(len(columns), dtype=np.int64)
    still = np.zeros(len(columns), dtype=bool)
    n_records = 0
    for record in records:
        values = record[list(columns)].to_numpy(dtype=np.float64)
        if len(values) == 0:
            continue
        n_records += 1
        runs = _repeat_runs(values).max(axis=0)
        longest = np.maximum(longest, runs)
        still |= runs > STILL_SHARE * len(values)
    if n_records == 0:
        return [0] * len(columns)
    limits = np.maximum(MIN_FROZEN_SAMPLES, longest + 1).astype(np.int64)
    limits[still] = 0
    return [int(v) for v in limits]


def describe_quality(state, flags, columns):
    """One phrase for a sample's quality, e.g. ``"frozen: X"`` or ``"ok"``.

    Parameters
    ----------
    state : int
        Index into :data:`QUALITY_STATES`.
    flags : sequence of int
        ``FLAG_*`` bits per signal.
    columns : sequence of str
        Signal names, in the order of ``flags``.
    """
    name = QUALITY_STATES[int(state)]
    if state in (Q_OK, Q_ABSENT, Q_REFILLING):
        return name
    if state == Q_OUTSIDE:
        name, bits = "outside the training envelope", FLAG_OUTSIDE
    elif state == Q_FROZEN:
        bits = FLAG_FROZEN
    else:
        bits = FLAG_NOT_FINITE | FLAG_OUT_OF_RANGE
    signals = [c for c, f in zip(columns, flags, strict=True) if int(f) & bits]
    return f"{name}: {', '.join(signals)}" if signals else name
