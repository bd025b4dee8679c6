"""Input signals of the actuator: CV, P1, P2, T1.

Inputs are in engineering units: CV as a fraction (0..1, 1 closes the
valve), P1 and P2 in Pa, T1 in degC. Three kinds exist:

- the DGen sinusoids of the benchmark's Step I (the default);
- a constant operating point;
- a user time series (DataFrame, CSV or Parquet with columns ``t, CV, P1,
  P2, T1``), interpolated linearly at the RK4 stage times; the real
  actuator-3 hour of the Lublin sugar factory is one such series.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from nnfdi.schema import INPUT_COLUMNS

__all__ = [
    "INPUT_COLUMNS",
    "InputError",
    "InputSignals",
    "constant_inputs",
    "dgen_inputs",
    "read_table",
    "series_inputs",
]


class InputError(ValueError):
    """Input signals that cannot drive the simulator."""


@dataclass(frozen=True)
class InputSignals:
    """Input signals in the form the compiled kernel takes.

    Use :func:`dgen_inputs`, :func:`constant_inputs` or :func:`series_inputs`
    rather than building this directly.

    Attributes
    ----------
    kind : {"dgen", "constant", "series"}
        What the inputs are.
    sine : ndarray of shape (4, 3)
        For ``dgen`` and ``constant``: per input (CV, P1, P2, T1) the
        offset c, amplitude A and frequency f [Hz] of ``c + A sin(2 pi f t)``.
    table_t : ndarray of shape (n,)
        For ``series``: strictly increasing sample times [s].
    table_values : ndarray of shape (n, 4)
        For ``series``: CV, P1 [Pa], P2 [Pa], T1 [degC] at ``table_t``.
    description : str
        One line for reports.
    """

    kind: str
    sine: np.ndarray = field(default_factory=lambda: np.zeros((4, 3)))
    table_t: np.ndarray = field(default_factory=lambda: np.zeros(2))
    table_values: np.ndarray = field(default_factory=lambda: np.zeros((2, 4)))
    description: str = ""

    @property
    def mode_code(self) -> int:
        """0 for analytic sources, 1 for an interpolated table (kernel switch)."""
        return 1 if self.kind == "series" else 0

    @property
    def end_s(self) -> float:
        """Last time the inputs are defined at [s] (inf for analytic sources)."""
        return float(self.table_t[-1]) if self.kind == "series" else math.inf

    def at(self, t: float | np.ndarray) -> np.ndarray:
        """Inputs at time(s) ``t`` [s]: array of shape (..., 4)."""
        t = np.asarray(t, dtype=float)
        if self.kind == "series":
            cols = [np.interp(t, self.table_t, self.table_values[:, j]) for j in range(4)]
        else:
            cols = [c + a * np.sin(2.0 * np.pi * f * t) for c, a, f in self.sine]
        return np.stack(cols, axis=-1)


def dgen_inputs() -> InputSignals:
    """The DGen sinusoids of the benchmark's Step I (spec §3.3).

    CV = 0.5 + 0.25 sin(2 pi 0.01 t), P1 = 3.5e6 + 1.75e5 sin(2 pi 0.1 t) Pa,
    P2 = 2.6e6 + 2.6e4 sin(2 t) Pa, T1 = 43 degC.
    """
    sine = np.array(
        [
            [0.5, 0.25, 0.01],
            [3.5e6, 1.75e5, 0.1],
            [2.6e6, 2.6e4, 1.0 / math.pi],
            [43.0, 0.0, 0.0],
        ]
    )
    return InputSignals(kind="dgen", sine=sine, description="DGen sinusoids (Step I)")


def constant_inputs(
    CV: float = 0.5, P1: float = 3.5e6, P2: float = 2.6e6, T1: float = 43.0
) -> InputSignals:
    """A constant operating point (defaults: the DGen means).

    Parameters
    ----------
    CV : float
        Control value, fraction in [0, 1].
    P1, P2 : float
        Valve inlet and outlet pressure [Pa].
    T1 : float
        Medium temperature [degC].
    """
    values = np.array([CV, P1, P2, T1], dtype=float)
    _check_ranges(values[None, :], "constant inputs")
    sine = np.zeros((4, 3))
    sine[:, 0] = values
    desc = f"constant CV={CV:g}, P1={P1:g} Pa, P2={P2:g} Pa, T1={T1:g} degC"
    return InputSignals(kind="constant", sine=sine, description=desc)


def read_table(
    path: str | Path, sep: str = ",", check_time: bool = True, record: bool = False
) -> pd.DataFrame:
    """Read a CSV or Parquet file into a DataFrame, with clear errors.

    CSV files: a UTF-8 byte-order mark is accepted; a last line without a newline at
    its end is incomplete (a file still being written) and is ignored, with an
    :class:`~nnfdi._io.IncompleteLineWarning` naming the line. In both formats a time
    column ``t`` must hold a finite number on every row (unless ``check_time`` is
    false: a plant's table may hold ISO timestamps there). A ``record`` (nnfdi's
    records and input tables, not a plant's own tables) must also have times that
    increase, and numbers or empty fields in its signal columns (``CV``, ``P1``,
    ``P2``, ``T1``, ``X``, ``F``, ``Ps``, where present).

    Parameters
    ----------
    path : str or Path
        A ``.csv`` / ``.txt`` or ``.parquet`` file.
    sep : str, default ","
        Field separator of a text file.
    check_time : bool, default True
        Refuse a column ``t`` that is not finite numbers.
    record : bool, default False
        Also refuse times that do not increase and signal fields that are not
        numbers, naming the line, in the words of ``nnfdi monitor``'s line reader.

    Raises
    ------
    InputError
        A missing file, an unsupported suffix, content that is not a table, a
        time ``t`` that is not a number or does not increase, or a field of a
        record column that is not a number (naming the line of a CSV file, the
        row of a Parquet file).
    nnfdi._io.FileOperationError
        The file cannot be read (permission, a folder, ...): ``cannot read <path>:
        <reason>``.
    """
    import errno
    import io
    import os
    import warnings

    from nnfdi._io import (
        FileOperationError,
        IncompleteLineWarning,
        number_column_problem,
        one_line,
        split_incomplete_line,
        time_column_problem,
        time_order_problem,
    )
    from nnfdi.schema import KNOWN_OUTPUTS, RECORD_COLUMNS

    path = Path(path)
    if not path.exists():
        raise InputError(f"input file not found: {path}")
    if path.is_dir():
        error = IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(path))
        raise FileOperationError("read", path, error)
    suffix = path.suffix.lower()
    if suffix not in (".parquet", ".pq", ".csv", ".txt"):
        shown = repr(suffix) if suffix else "(none)"
        raise InputError(f"{path}: unsupported file type {shown} (use .csv or .parquet)")
    text = None
    try:
        if suffix in (".parquet", ".pq"):
            df = pd.read_parquet(path)
        else:
            with open(path, "rb") as fh:
                text = fh.read()
            text, note = split_incomplete_line(text)
            if note is not None:
                warnings.warn(f"{path}: {note}", IncompleteLineWarning, stacklevel=2)
            if not text.strip():
                raise InputError(f"{path}: no complete line (empty, or still being written)")
            df = pd.read_csv(io.BytesIO(text), sep=sep, encoding="utf-8-sig")
            if len(df.columns) == 1:
                other = next((c for c in ";\t|" if c != sep and c in str(df.columns[0])), None)
                if other is not None:
                    shown = {"\t": "tabs"}.get(other, repr(other))
                    raise InputError(
                        f"{path}: the header is one field ({str(df.columns[0])[:40]!r}); its "
                        f"fields seem separated by {shown}, expected {sep!r}"
                    )
    except InputError:
        raise
    except OSError as exc:
        if exc.errno is not None:
            raise FileOperationError("read", path, exc) from exc
        raise InputError(f"cannot read {path}: {one_line(exc)}") from exc
    except Exception as exc:  # pandas/pyarrow raise many types for bad files
        raise InputError(f"cannot read {path}: {one_line(exc)}") from exc
    if check_time and "t" in df.columns:
        problem = time_column_problem(df["t"], text)
        if problem is None and record:
            problem = time_order_problem(df["t"], text)
        if problem is not None:
            raise InputError(f"{path}: {problem}")
    if record:
        signals = [c for c in dict.fromkeys((*RECORD_COLUMNS, *KNOWN_OUTPUTS)) if c != "t"]
        problem = number_column_problem(df, signals, text)
        if problem is not None:
            raise InputError(f"{path}: {problem}")
    return df


def series_inputs(data: pd.DataFrame | str | Path, description: str | None = None) -> InputSignals:
    """Inputs from a time series, interpolated linearly between samples.

    Parameters
    ----------
    data : DataFrame or path
        Columns ``t`` [s], ``CV`` (fraction), ``P1``, ``P2`` [Pa], ``T1``
        [degC]; a path to a ``.csv`` or ``.parquet`` file with those columns.
        Other columns are ignored.
    description : str, optional
        One line for reports (default: the file name).

    Raises
    ------
    InputError
        Missing columns, non-numeric or NaN values, fewer than two rows,
        non-increasing time, or values outside the physical ranges.
    """
    name = description
    if not isinstance(data, pd.DataFrame):
        name = name or f"series from {Path(data).name}"
        data = read_table(data, record=True)
    name = name or "user time series"
    missing = [c for c in ("t", *INPUT_COLUMNS) if c not in data.columns]
    if missing:
        raise InputError(
            f"input series is missing column(s) {', '.join(missing)}; "
            "expected t, CV, P1, P2, T1 (s, fraction, Pa, Pa, degC)"
        )
    try:
        t = data["t"].to_numpy(dtype=float)
        values = data[list(INPUT_COLUMNS)].to_numpy(dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"input series has non-numeric values: {exc}") from exc
    if len(t) < 2:
        raise InputError("input series needs at least two rows")
    bad = ~np.isfinite(t)
    if bad.any():
        raise InputError(f"input series: t is NaN or infinite at row {int(np.argmax(bad))}")
    bad_rows = ~np.isfinite(values).all(axis=1)
    if bad_rows.any():
        row = int(np.argmax(bad_rows))
        raise InputError(f"input series: NaN or infinite value at row {row} (t = {t[row]:g} s)")
    steps = np.diff(t)
    if (steps <= 0).any():
        row = int(np.argmax(steps <= 0)) + 1
        raise InputError(
            f"input series: time is not strictly increasing at row {row} (t = {t[row]:g} s)"
        )
    _check_ranges(values, "input series")
    return InputSignals(
        kind="series",
        # writable copies: a read-only view (pandas' copy on write) is another type to the
        # simulator's kernel, which would compile a second time for it
        table_t=np.array(t, dtype=float),
        table_values=np.array(values, dtype=float, order="C"),
        description=name,
    )


def _check_ranges(values: np.ndarray, what: str) -> None:
    """Refuse inputs far outside what the actuator model is defined for."""
    limits = {
        "CV": (0.0, 1.0),
        "P1": (0.0, 4.0e6),
        "P2": (0.0, 4.0e6),
        "T1": (0.0, 200.0),
    }
    if values[:, 1].max() < 1e4:
        raise InputError(
            f"{what}: P1 never exceeds {values[:, 1].max():g} Pa; pressures must be in Pa "
            "(this looks like kPa or MPa)"
        )
    for j, (name, (lo, hi)) in enumerate(limits.items()):
        col = values[:, j]
        if (col < lo).any() or (col > hi).any():
            bad = col[(col < lo) | (col > hi)][0]
            unit = {"CV": "fraction", "P1": "Pa", "P2": "Pa", "T1": "degC"}[name]
            raise InputError(
                f"{what}: {name} = {bad:g} is outside [{lo:g}, {hi:g}] {unit}"
                + (" (pressures are in Pa, not kPa or MPa)" if name in ("P1", "P2") else "")
            )
