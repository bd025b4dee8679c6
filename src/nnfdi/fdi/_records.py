"""Validation of records and of streamed samples before diagnosis.

Handling of imperfect data (the same in batch and in streaming):

- a missing column, a time column that does not increase on the grid of the
  sampling period ``dt`` and a record whose typical step is not ``dt`` raise a
  :class:`~nnfdi.fdi.base.RecordError` subclass;
- a gap of k - 1 absent samples (a step of k * dt, k >= 2) is filled with k - 1
  absent samples (at most ``MAX_FILLED_SAMPLES``: the rest of a longer gap is
  skipped) when ``fill_gaps`` is true, else :class:`TimeGapError` is raised;
- every sample then passes the data-quality stage (:mod:`nnfdi.fdi._quality`):
  absent, invalid (NaN, infinite or outside ``[-range_tolerance, 1 +
  range_tolerance]``), frozen, refilling or ok. The models receive the last valid
  value of each signal where one is missing (0.5, mid-scale, before any valid
  value) so that their state stays defined; the residuals of every sample that is
  not ok are NaN, skipped in every sum and count, and the sample is flagged
  ``missing`` in the output. No sample is dropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ._quality import Q_OK, UNUSABLE_FLAGS, QualityTracker, assess_quality
from .base import (
    OUTPUT_COLUMNS,
    MissingColumnError,
    RecordError,
    SamplingPeriodError,
    TimeGapError,
    bank_outputs,
    record_columns,
)

__all__ = ["PreparedRecord", "prepare_record", "SampleReader", "HOLD_START", "map_records"]

#: Value given to the models for a column that has not had a valid value yet.
HOLD_START = 0.5
#: Absent samples filled for one gap, at most: enough to flush every window of the decision
#: (the regressors, the decision window, the strength and growth windows by default); the
#: rest of a longer gap (a plant stop, a clock jump) is skipped, and time jumps over it.
MAX_FILLED_SAMPLES = 3600
_GRID_TOL = 1e-6


@dataclass
class PreparedRecord:
    """A record on its regular time grid, ready for the bank.

    Attributes
    ----------
    frame : pandas.DataFrame
        Columns t, CV, P1, P2, T1 and the outputs on the grid; missing values held.
    missing : ndarray of shape (n_samples,), bool
        True where the sample is not ok for the decision: absent, invalid,
        frozen or refilling (``quality != 0``).
    n_nan : int
        Samples of the record with a NaN, infinite or out-of-range value.
    n_filled : int
        Samples inserted to fill time gaps.
    quality : ndarray of shape (n_samples,), int8
        Data-quality state, an index into ``nnfdi.fdi.QUALITY_STATES``.
    quality_flags : ndarray of shape (n_samples, n_signals), uint8
        Data-quality flags of each signal (CV, P1, P2, T1, outputs).
    """

    frame: pd.DataFrame
    missing: np.ndarray
    n_nan: int
    n_filled: int
    quality: np.ndarray | None = None
    quality_flags: np.ndarray | None = None


def _grid_steps(step, dt):
    """Number of sampling periods in each time step; raise if off the grid."""
    k = np.rint(step / dt)
    off = np.abs(step / dt - k) > _GRID_TOL * np.maximum(1.0, k)
    if np.any(step <= 0):
        i = int(np.argmax(step <= 0))
        raise SamplingPeriodError(
            f"time must increase strictly; step {i} -> {i + 1} is {float(step[i]):g} s"
        )
    if off.any():
        i = int(np.argmax(off))
        raise SamplingPeriodError(
            f"time step {float(step[i]):g} s (sample {i + 1}) is not a multiple of the "
            f"sampling period dt = {float(dt):g} s"
        )
    return k.astype(np.int64)


def _envelope_columns(envelope, value_columns):
    """Positions of the envelope's signals among the record's value columns."""
    if envelope is None:
        return None
    absent = [c for c in envelope.signals if c not in value_columns]
    if absent:
        raise ValueError(f"the training envelope has signal(s) {absent} the record has not")
    return [list(value_columns).index(c) for c in envelope.signals]


def prepare_record(
    record,
    dt=1.0,
    fill_gaps=True,
    range_tolerance=0.0,
    outputs=OUTPUT_COLUMNS,
    frozen_limits=None,
    refill_samples=0,
    envelope=None,
):
    """Validate a record and put it on its regular time grid.

    Parameters
    ----------
    record : pandas.DataFrame or mapping of column name to array
        Columns t (s), CV, P1, P2, T1 and the outputs (normalised, in [0, 1]);
        extra columns are ignored.
    dt : float, default 1.0
        Sampling period in s.
    fill_gaps : bool, default True
        Fill absent samples with NaN samples (flagged missing) instead of
        raising :class:`TimeGapError`.
    range_tolerance : float, default 0.0
        Valid values lie in ``[-range_tolerance, 1 + range_tolerance]``; others are
        invalid (data quality), like NaN.
    outputs : sequence of str, default ("X", "F")
        The measured outputs (a bank's ``outputs``).
    frozen_limits : sequence of int, optional
        Per signal (CV, P1, P2, T1, outputs), the repeats of one value that make
        it frozen (0: never); none by default.
    refill_samples : int, default 0
        Samples after a bad one that are refilling (the bank's ``max_lag``).
    envelope : TrainingEnvelope, optional
        The bank's training envelope: samples outside it are not ok.

    Returns
    -------
    PreparedRecord

    Raises
    ------
    MissingColumnError, SamplingPeriodError, TimeGapError, RecordError
        See the module notes.
    """
    if not isinstance(record, pd.DataFrame):
        try:
            record = pd.DataFrame(record)
        except (TypeError, ValueError) as exc:
            raise RecordError(f"cannot read the record as a table: {exc}") from exc
    required = record_columns(outputs)
    value_columns = required[1:]
    absent = [c for c in required if c not in record.columns]
    if absent:
        raise MissingColumnError(f"record lacks column(s) {absent}; required: {list(required)}")
    if len(record) == 0:
        raise RecordError("record has no samples")
    try:
        timepts = record["t"].to_numpy(dtype=np.float64)
        values = record[list(value_columns)].to_numpy(dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise RecordError(f"record columns must be numeric: {exc}") from exc
    if not np.all(np.isfinite(timepts)):
        i = int(np.argmax(~np.isfinite(timepts)))
        where = f"after t = {timepts[i - 1]:g} s" if i else "the first sample"
        raise SamplingPeriodError(
            f"time t of sample {i + 1} ({where}) is {timepts[i]!s}; expected a finite time in s"
        )
    n = len(timepts)
    k = np.ones(max(n - 1, 0), dtype=np.int64)
    if n > 1:
        k = _grid_steps(np.diff(timepts), dt)
        if np.median(k) != 1:
            period = float(np.median(np.diff(timepts)))
            raise SamplingPeriodError(
                f"record is sampled every {period:g} s; the decision engine expects dt = {dt:g} s"
            )
    if not fill_gaps and (k > 1).any():
        i = int(np.argmax(k > 1))
        raise TimeGapError(
            f"{int((k - 1).sum())} sample(s) absent from the {dt:g} s grid; first gap after "
            f"t = {timepts[i]:g} s (use fill_gaps=True to flag them as missing)"
        )
    k = np.minimum(k, MAX_FILLED_SAMPLES + 1)
    positions = np.concatenate(([0], np.cumsum(k))).astype(np.int64)
    n_grid = int(positions[-1]) + 1
    n_filled = n_grid - n
    # a filled sample lies j * dt after the last present one (as in streaming)
    grid_index = np.arange(n_grid, dtype=np.int64)
    previous = np.searchsorted(positions, grid_index, side="right") - 1
    grid_t = timepts[previous] + dt * (grid_index - positions[previous])
    grid = np.full((n_grid, len(value_columns)), np.nan)
    grid[positions] = values
    absent = np.ones(n_grid, dtype=bool)
    absent[positions] = False
    quality, flags = assess_quality(
        grid, absent, frozen_limits, refill_samples, range_tolerance,
        envelope, _envelope_columns(envelope, value_columns),
    )  # fmt: skip
    # frozen and out-of-envelope values are measurements: the models get them
    unusable = (flags & np.uint8(UNUSABLE_FLAGS)) != 0
    n_nan = int(unusable[positions].any(axis=1).sum())
    if unusable.any():
        grid[unusable] = np.nan
        grid = pd.DataFrame(grid).ffill().fillna(HOLD_START).to_numpy()
    frame = pd.DataFrame(grid, columns=list(value_columns))
    frame.insert(0, "t", grid_t)
    return PreparedRecord(
        frame=frame,
        missing=quality != Q_OK,
        n_nan=n_nan,
        n_filled=n_filled,
        quality=quality,
        quality_flags=flags,
    )


class SampleReader:
    """Streaming twin of :func:`prepare_record` for one sample at a time.

    Parameters
    ----------
    dt : float
        Sampling period in s.
    fill_gaps : bool
        Fill absent samples instead of raising :class:`TimeGapError`.
    range_tolerance : float
        Tolerance on the range [0, 1] of finite values.
    outputs : sequence of str, default ("X", "F")
        The measured outputs (a bank's ``outputs``).
    frozen_limits, refill_samples, envelope
        As in :func:`prepare_record`.

    Notes
    -----
    A record sampled at a multiple of ``dt`` cannot be told from a record
    with gaps one sample at a time: it is treated as gaps.
    """

    def __init__(
        self,
        dt=1.0,
        fill_gaps=True,
        range_tolerance=0.0,
        outputs=OUTPUT_COLUMNS,
        frozen_limits=None,
        refill_samples=0,
        envelope=None,
    ):
        self.dt = float(dt)
        self.fill_gaps = bool(fill_gaps)
        self.range_tolerance = float(range_tolerance)
        self.columns = record_columns(outputs)
        self.quality = QualityTracker(
            len(self.columns) - 1, frozen_limits, refill_samples, range_tolerance,
            envelope, _envelope_columns(envelope, self.columns[1:]),
        )  # fmt: skip
        self.reset()

    def reset(self):
        """Forget the previous samples."""
        self._held = [HOLD_START] * (len(self.columns) - 1)
        self._last_t = None
        self.quality.reset()

    @property
    def held(self):
        """ndarray: last valid CV, P1, P2, T1 and outputs."""
        return np.array(self._held)

    def state_dict(self):
        """The reader's state as plain data (for a monitor that restarts)."""
        return {"held": list(self._held), "last_t": self._last_t,
                "quality": self.quality.state_dict()}  # fmt: skip

    def load_state_dict(self, state):
        """Resume from :meth:`state_dict`."""
        held = [float(v) for v in state["held"]]
        if len(held) != len(self._held):
            raise ValueError(f"reader state holds {len(held)} signals; expected {len(self._held)}")
        self._held = held
        self._last_t = None if state["last_t"] is None else float(state["last_t"])
        self.quality.load_state_dict(state["quality"])

    def _row(self, sample):
        columns = self.columns
        if hasattr(sample, "keys"):
            try:
                raw = [sample[c] for c in columns]
            except KeyError as exc:
                absent = [c for c in columns if c not in sample]
                raise MissingColumnError(
                    f"sample lacks field(s) {absent}; required: {list(columns)}"
                ) from exc
        else:
            # a NumPy row converts to Python floats in one call
            raw = sample.tolist() if isinstance(sample, np.ndarray) else list(sample)
            if len(raw) != len(columns):
                raise MissingColumnError(
                    f"sample has {len(raw)} values; expected {len(columns)}: {list(columns)}"
                )
        try:
            return [float(v) for v in raw]
        except (TypeError, ValueError) as exc:
            raise RecordError(f"sample values must be numeric: {exc}") from exc

    def _absent_before(self, t):
        """Samples absent between the last sample and time ``t`` (raises if off the grid)."""
        if self._last_t is None:
            return 0
        step = t - self._last_t
        if abs(step - self.dt) <= _GRID_TOL * self.dt:
            return 0
        if step <= 0:
            raise SamplingPeriodError(
                f"time t = {t:g} s does not increase (the previous sample is at "
                f"{self._last_t:g} s); expected a later time"
            )
        n_absent = int(_grid_steps(np.array([step]), self.dt)[0]) - 1
        if n_absent and not self.fill_gaps:
            raise TimeGapError(
                f"{n_absent} sample(s) absent between t = {self._last_t:g} s and "
                f"t = {t:g} s (use fill_gaps=True to flag them as missing)"
            )
        return min(n_absent, MAX_FILLED_SAMPLES)

    def read(self, sample):
        """Parse and validate one sample and give its data quality.

        Parameters
        ----------
        sample : mapping or sequence
            Mapping with keys t, CV, P1, P2, T1 and the outputs (a dict or a
            pandas Series), or a sequence in that order.

        Returns
        -------
        t : float
            Time of the sample in s.
        values : list of float
            CV, P1, P2, T1 and the outputs, with missing values held.
        quality : int
            Data-quality state of the sample (index into ``QUALITY_STATES``).
        flags : list of int
            Data-quality flags of each signal.
        gap : list of (list of float, int)
            For each sample absent before this one: the held values given to the
            models and its data-quality state.
        """
        row = self._row(sample)
        t = row[0]
        if not math.isfinite(t):
            raise SamplingPeriodError(f"time t of the sample is {t!s}; expected a finite time in s")
        n_absent = self._absent_before(t)
        gap = [(list(self._held), self.quality.absent()[0]) for _ in range(n_absent)]
        self._last_t = t
        state, flags = self.quality.update(row[1:])
        held = self._held
        for j, f in enumerate(flags):
            if not f & UNUSABLE_FLAGS:
                held[j] = row[j + 1]
        return t, list(held), state, flags, gap


def compute_residuals(
    bank,
    record,
    dt=1.0,
    mode=None,
    fill_gaps=True,
    range_tolerance=0.0,
    grid=False,
    frozen_limits=None,
    refill_samples=None,
    envelope=None,
):
    """Validate a record and compute the residuals of every model of a bank.

    Parameters
    ----------
    bank : ResidualBank
        Model bank.
    record : pandas.DataFrame
        Record with columns t, CV, P1, P2, T1 and the bank's outputs.
    dt, fill_gaps, range_tolerance
        See :func:`prepare_record`.
    mode : optional
        Passed to ``bank.residuals``.
    grid : bool, default False
        Residuals at every strength of the bank's ``strength_grid``
        (``bank.grid_residuals``), for a bank of strength-aware models.
    frozen_limits : sequence of int, optional
        See :func:`prepare_record`.
    refill_samples : int, optional
        See :func:`prepare_record`; default the bank's ``max_lag``.
    envelope : TrainingEnvelope, optional
        See :func:`prepare_record`.

    Returns
    -------
    prepared : PreparedRecord
    residuals : ndarray of shape (n_samples, n_models, n_outputs)
        Measured minus estimate; NaN at samples that are not ok (data quality)
        and during warm-up.
        With ``grid``, of shape (n_samples, n_models, n_grid, n_outputs).
    """
    if refill_samples is None:
        refill_samples = int(getattr(bank, "max_lag", 0))
    prepared = prepare_record(
        record, dt=dt, fill_gaps=fill_gaps, range_tolerance=range_tolerance,
        outputs=bank_outputs(bank), frozen_limits=frozen_limits, refill_samples=refill_samples,
        envelope=envelope,
    )  # fmt: skip
    compute = bank.grid_residuals if grid else bank.residuals
    residuals = np.array(compute(prepared.frame, mode=mode), dtype=np.float64)
    n = len(prepared.frame)
    ndim = 4 if grid else 3
    if residuals.ndim != ndim or residuals.shape[0] != n or residuals.shape[1] != len(bank):
        raise ValueError(
            f"bank residuals have shape {residuals.shape}; expected ({n}, {len(bank)}, "
            f"{'n_grid, ' if grid else ''}n_outputs)"
        )
    residuals[prepared.missing] = np.nan
    return prepared, residuals


def map_records(function, items, n_jobs=None):
    """``[function(item) for item in items]``, on ``n_jobs`` threads of this process.

    Calibration diagnoses many records one by one; their time goes to the
    record-level kernels (the bank's estimates, the strength estimate, the
    decision), which release the GIL, so records in threads run side by side
    without a process or a copy of the bank each.

    Parameters
    ----------
    function : callable
        Called with one item; it must not change state that other items read.
    items : iterable
    n_jobs : int or None, default None
        Threads; None or 1: in the calling thread, one item after the other.

    Returns
    -------
    list
        In the order of ``items``, the same for every ``n_jobs``.

    Notes
    -----
    Warnings raised in the threads follow the calling thread's filters: set
    them (``warnings.catch_warnings``) around the whole call, not in
    ``function``, since the filters are global to the process.
    """
    items = list(items)
    n = 1 if n_jobs is None else int(n_jobs)
    if n < 1:
        raise ValueError(f"n_jobs must be None or an int >= 1, got {n_jobs!r}")
    if n == 1 or len(items) < 2:
        return [function(item) for item in items]
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=min(n, len(items))) as pool:
        return list(pool.map(function, items))
