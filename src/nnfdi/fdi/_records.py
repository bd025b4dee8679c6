"""Validation of records and of streamed samples before diagnosis.

Handling of imperfect data (the same in batch and in streaming):

- a missing column, a time column that does not increase on the grid of the
  sampling period ``dt``, a record whose typical step is not ``dt``, and
  finite values outside ``[-range_tolerance, 1 + range_tolerance]`` raise a
  :class:`~nnfdi.fdi.base.RecordError` subclass;
- a gap of k - 1 absent samples (a step of k * dt, k >= 2) is filled with k - 1
  NaN samples when ``fill_gaps`` is true, else :class:`TimeGapError` is raised;
- a NaN (or infinite) value, or a filled gap, makes the sample *missing*: the
  models receive the last valid value of each column (0.5, mid-scale, before
  any valid value) so that their state stays defined, the residuals of that
  sample are set to NaN, skipped in every sum and count, and the sample is
  flagged ``missing`` in the output. No sample is dropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from .base import (
    OUTPUT_COLUMNS,
    MissingColumnError,
    OutOfRangeError,
    RecordError,
    SamplingPeriodError,
    TimeGapError,
    bank_outputs,
    record_columns,
)

__all__ = ["PreparedRecord", "prepare_record", "SampleReader", "HOLD_START"]

#: Value given to the models for a column that has not had a valid value yet.
HOLD_START = 0.5
_GRID_TOL = 1e-6


@dataclass
class PreparedRecord:
    """A record on its regular time grid, ready for the bank.

    Attributes
    ----------
    frame : pandas.DataFrame
        Columns t, CV, P1, P2, T1 and the outputs on the grid; missing values held.
    missing : ndarray of shape (n_samples,), bool
        True where the record had a NaN value or no sample at all.
    n_nan : int
        Samples of the record with a NaN or infinite value.
    n_filled : int
        Samples inserted to fill time gaps.
    """

    frame: pd.DataFrame
    missing: np.ndarray
    n_nan: int
    n_filled: int


def _check_range(values, timepts, range_tolerance, columns):
    lo, hi = -range_tolerance, 1.0 + range_tolerance
    with np.errstate(invalid="ignore"):
        bad = np.isfinite(values) & ((values < lo) | (values > hi))
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise OutOfRangeError(
            f"column {columns[j]!r} has {int(bad[:, j].sum())} value(s) outside "
            f"[{lo:g}, {hi:g}] (normalised transducer outputs); first at t = {timepts[i]:g} s: "
            f"{values[i, j]!r}"
        )


def _grid_steps(step, dt):
    """Number of sampling periods in each time step; raise if off the grid."""
    k = np.rint(step / dt)
    off = np.abs(step / dt - k) > _GRID_TOL * np.maximum(1.0, k)
    if np.any(step <= 0):
        i = int(np.argmax(step <= 0))
        raise SamplingPeriodError(
            f"time must increase strictly; step {i} -> {i + 1} is {step[i]!r} s"
        )
    if off.any():
        i = int(np.argmax(off))
        raise SamplingPeriodError(
            f"time step {step[i]!r} s (sample {i + 1}) is not a multiple of the "
            f"sampling period dt = {dt!r} s"
        )
    return k.astype(np.int64)


def prepare_record(record, dt=1.0, fill_gaps=True, range_tolerance=0.0, outputs=OUTPUT_COLUMNS):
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
        Finite values may lie in ``[-range_tolerance, 1 + range_tolerance]``.
    outputs : sequence of str, default ("X", "F")
        The measured outputs (a bank's ``outputs``).

    Returns
    -------
    PreparedRecord

    Raises
    ------
    MissingColumnError, SamplingPeriodError, TimeGapError, OutOfRangeError, RecordError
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
        raise SamplingPeriodError("time column t has NaN or infinite values")
    _check_range(values, timepts, range_tolerance, value_columns)
    n = len(timepts)
    if n > 1:
        k = _grid_steps(np.diff(timepts), dt)
        if np.median(k) != 1:
            period = float(np.median(np.diff(timepts)))
            raise SamplingPeriodError(
                f"record is sampled every {period:g} s; the decision engine expects dt = {dt!r} s"
            )
        positions = np.concatenate(([0], np.cumsum(k)))
    else:
        positions = np.zeros(1, dtype=np.int64)
    n_grid = int(positions[-1]) + 1
    n_filled = n_grid - n
    if n_filled and not fill_gaps:
        i = int(np.argmax(np.diff(positions) > 1))
        raise TimeGapError(
            f"{n_filled} sample(s) absent from the {dt:g} s grid; first gap after "
            f"t = {timepts[i]:g} s (use fill_gaps=True to flag them as missing)"
        )
    # a filled sample lies j * dt after the last present one (as in streaming)
    grid_index = np.arange(n_grid, dtype=np.int64)
    previous = np.searchsorted(positions, grid_index, side="right") - 1
    grid_t = timepts[previous] + dt * (grid_index - positions[previous])
    grid = np.full((n_grid, len(value_columns)), np.nan)
    grid[positions] = values
    bad = ~np.isfinite(grid)
    missing = bad.any(axis=1)
    n_nan = int(missing[positions].sum())
    if missing.any():
        grid[bad] = np.nan
        held = pd.DataFrame(grid).ffill().fillna(HOLD_START).to_numpy()
        grid = held
    frame = pd.DataFrame(grid, columns=list(value_columns))
    frame.insert(0, "t", grid_t)
    return PreparedRecord(frame=frame, missing=missing, n_nan=n_nan, n_filled=n_filled)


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

    Notes
    -----
    A record sampled at a multiple of ``dt`` cannot be told from a record
    with gaps one sample at a time: it is treated as gaps.
    """

    def __init__(self, dt=1.0, fill_gaps=True, range_tolerance=0.0, outputs=OUTPUT_COLUMNS):
        self.dt = float(dt)
        self.fill_gaps = bool(fill_gaps)
        self.range_tolerance = float(range_tolerance)
        self.columns = record_columns(outputs)
        self._held = [HOLD_START] * (len(self.columns) - 1)
        self._last_t = None

    def reset(self):
        """Forget the previous sample."""
        self._held = [HOLD_START] * (len(self.columns) - 1)
        self._last_t = None

    @property
    def held(self):
        """ndarray: last valid CV, P1, P2, T1 and outputs."""
        return np.array(self._held)

    def read(self, sample):
        """Parse and validate one sample.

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
        missing : bool
            The sample had a NaN or infinite value.
        n_absent : int
            Samples absent between the previous sample and this one.
        gap_values : list of float or None
            Held values for the absent samples (None when ``n_absent == 0``).
        """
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
            raw = list(sample)
            if len(raw) != len(columns):
                raise MissingColumnError(
                    f"sample has {len(raw)} values; expected {len(columns)}: {list(columns)}"
                )
        try:
            row = [float(v) for v in raw]
        except (TypeError, ValueError) as exc:
            raise RecordError(f"sample values must be numeric: {exc}") from exc
        t = row[0]
        if not math.isfinite(t):
            raise SamplingPeriodError("time t of the sample is NaN or infinite")
        lo, hi = -self.range_tolerance, 1.0 + self.range_tolerance
        missing = False
        for j in range(1, len(row)):
            v = row[j]
            if not math.isfinite(v):
                missing = True
            elif v < lo or v > hi:
                raise OutOfRangeError(
                    f"column {columns[j]!r} value {v!r} at t = {t:g} s is outside "
                    f"[{lo:g}, {hi:g}] (normalised transducer outputs)"
                )
        n_absent = 0
        gap_values = None
        if self._last_t is not None:
            step = t - self._last_t
            if abs(step - self.dt) <= _GRID_TOL * self.dt:
                k = 1
            else:
                k = int(_grid_steps(np.array([step]), self.dt)[0])
            n_absent = k - 1
            if n_absent:
                if not self.fill_gaps:
                    raise TimeGapError(
                        f"{n_absent} sample(s) absent between t = {self._last_t:g} s and "
                        f"t = {t:g} s (use fill_gaps=True to flag them as missing)"
                    )
                gap_values = list(self._held)
        self._last_t = t
        if missing:
            held = self._held
            for j in range(1, len(row)):
                if math.isfinite(row[j]):
                    held[j - 1] = row[j]
        else:
            self._held = row[1:]
        return t, list(self._held), missing, n_absent, gap_values


def compute_residuals(
    bank, record, dt=1.0, mode=None, fill_gaps=True, range_tolerance=0.0, grid=False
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

    Returns
    -------
    prepared : PreparedRecord
    residuals : ndarray of shape (n_samples, n_models, n_outputs)
        Measured minus estimate; NaN at missing samples and during warm-up.
        With ``grid``, of shape (n_samples, n_models, n_grid, n_outputs).
    """
    prepared = prepare_record(
        record, dt=dt, fill_gaps=fill_gaps, range_tolerance=range_tolerance,
        outputs=bank_outputs(bank),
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
