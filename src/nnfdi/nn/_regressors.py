"""NARX regressors of the actuator's records, the pressure predictor and the data split."""

from __future__ import annotations

import numpy as np

from nnfdi import defaults as D
from nnfdi.schema import (
    CHAMBER_AGE_COLUMN,
    INPUT_COLUMNS,
    KNOWN_OUTPUTS,
    OUTPUT_COLUMNS,
    STRENGTH_COLUMN,
)

from ._estimator import _is_int

__all__ = [
    "INPUT_COLUMNS",
    "OUTPUT_COLUMNS",
    "STRENGTH_COLUMN",
    "build_regressors",
    "check_outputs",
    "derive_seed",
    "fit_pressure_predictor",
    "record_arrays",
    "regressor_names",
    "split_records",
]


def derive_seed(random_state, *keys):
    """Derive a reproducible child seed from a seed and integer keys.

    Parameters
    ----------
    random_state : int >= 0 or None
        Parent seed; None gives None (fresh entropy downstream).
    *keys : int >= 0
        Keys such as a fault number or an output index.

    Returns
    -------
    int or None
        ``SeedSequence([random_state, *keys]).generate_state(1)[0]``.
    """
    if random_state is None:
        return None
    if not _is_int(random_state) or random_state < 0:
        raise ValueError(f"random_state must be an int >= 0 or None, got {random_state!r}")
    ss = np.random.SeedSequence([int(random_state), *(int(k) for k in keys)])
    return int(ss.generate_state(1, dtype=np.uint32)[0])


def _check_lags(input_lags, output_lags):
    try:
        il = tuple(int(v) for v in input_lags)
        ol = tuple(int(v) for v in output_lags)
    except (TypeError, ValueError):
        raise ValueError(
            f"input_lags and output_lags must be sequences of ints, got {input_lags!r}, "
            f"{output_lags!r}"
        ) from None
    if len(il) == 0:
        raise ValueError("input_lags must not be empty")
    if any(v < 0 for v in il) or len(set(il)) != len(il):
        raise ValueError(f"input_lags must be distinct ints >= 0, got {input_lags!r}")
    if any(v < 1 for v in ol) or len(set(ol)) != len(ol):
        raise ValueError(f"output_lags must be distinct ints >= 1, got {output_lags!r}")
    return il, ol


def _max_lag(il, ol, taps=0):
    return max(max(il) + taps, max(ol) if ol else 0)


def check_outputs(outputs, feedback_outputs=None):
    """Validated outputs of a model and the number of them fed back.

    Parameters
    ----------
    outputs : sequence of str
        Record columns the model estimates, X first (the position that the
        flow and pressure networks of a ``flow_from_position`` model take).
    feedback_outputs : sequence of str or None
        Outputs whose past measured values are regressors: the first entries
        of ``outputs``. None: all of them.

    Returns
    -------
    outputs : tuple of str
    n_feedback : int
    """
    if isinstance(outputs, str):
        raise ValueError(f"outputs must be a sequence of column names, got the string {outputs!r}")
    try:
        out = tuple(str(c) for c in outputs)
    except TypeError:
        raise ValueError(f"outputs must be a sequence of column names, got {outputs!r}") from None
    if not out or len(set(out)) != len(out):
        raise ValueError(f"outputs must be distinct column names, got {outputs!r}")
    unknown = [c for c in out if c not in KNOWN_OUTPUTS]
    if unknown:
        raise ValueError(f"unknown outputs {unknown}; expected some of {KNOWN_OUTPUTS}")
    if out[0] != "X":
        raise ValueError(f"the first output must be the position 'X', got {outputs!r}")
    if feedback_outputs is None:
        return out, len(out)
    if isinstance(feedback_outputs, str):
        raise ValueError(
            f"feedback_outputs must be a sequence of column names, got {feedback_outputs!r}"
        )
    fb = tuple(str(c) for c in feedback_outputs)
    if fb != out[: len(fb)]:
        raise ValueError(
            f"feedback_outputs must be the first outputs {out}, in order; got {feedback_outputs!r}"
        )
    return out, len(fb)


def _check_taps(taps):
    if not _is_int(taps) or taps < 0:
        raise ValueError(f"parameter 'pressure_taps' must be an int >= 0, got {taps!r}")
    return int(taps)


#: Inputs that get a one-step predictor (column numbers in ``INPUT_COLUMNS``).
PREDICTED_INPUTS = (1, 2)


def regressor_names(
    input_lags=(0,), output_lags=(1,), pressure_taps=0, feedback_outputs=OUTPUT_COLUMNS
) -> list[str]:
    """Names of the regressor columns, e.g. ``"CV(t-0)"``, ``"X(t-1)"``.

    Parameters
    ----------
    input_lags, output_lags : sequence of int
    pressure_taps : int, default 0
        With ``pressure_taps > 0`` the predicted pressures follow, named
        ``"P1_pred(t-0)"`` and so on (see ``fit_pressure_predictor``).
    feedback_outputs : sequence of str, default ("X", "F")
        Outputs fed back at each output lag.

    Returns
    -------
    list of str
        For each input lag, the 4 inputs; then for each output lag, the fed-back
        outputs; then, with predictors, P1_pred and P2_pred at each input lag.
    """
    il, ol = _check_lags(input_lags, output_lags)
    names = [f"{c}(t-{lag})" for lag in il for c in INPUT_COLUMNS]
    names += [f"{c}(t-{lag})" for lag in ol for c in feedback_outputs]
    if _check_taps(pressure_taps):
        names += [f"{INPUT_COLUMNS[q]}_pred(t-{lag})" for lag in il for q in PREDICTED_INPUTS]
    return names


def _n_regressors(il, ol, taps, n_feedback=2):
    return 4 * len(il) + n_feedback * len(ol) + (len(PREDICTED_INPUTS) * len(il) if taps else 0)


def _past_samples(u, taps):
    """Rows ``[u(t-1), ..., u(t-taps), 1]`` for t = taps, ..., len(u) - 1."""
    n = u.shape[0]
    cols = [u[taps - k : n - k] for k in range(1, taps + 1)]
    return np.column_stack([*cols, np.ones(max(n - taps, 0))])


def fit_pressure_predictor(records, taps):
    """Least-squares one-step predictors of P1 and P2 from their own past.

    ``P_pred(t) = sum_k a_k P(t - k) + c`` over ``k = 1..taps``, fitted on
    the measured pressures of the records (never across records). The
    transducer noise is white, so the prediction from past samples is an
    unbiased estimate of the noise-free pressure at t, with less noise the
    more taps (figures in docs/models.md, from ``benchmarks/bench_models.py``).

    Parameters
    ----------
    records : DataFrame or list of DataFrame
        Records with columns ``CV, P1, P2, T1, X, F`` (normalised units).
    taps : int >= 1
        Number of past samples.

    Returns
    -------
    ndarray of shape (2, taps + 1)
        Coefficients of P1 and P2: ``a_1 .. a_taps``, then ``c``.
    """
    taps = _check_taps(taps)
    if taps == 0:
        raise ValueError("taps must be >= 1")
    blocks = [record_arrays(r, ())[0] for r in _as_record_list(records)]
    coef = np.zeros((len(PREDICTED_INPUTS), taps + 1))
    for i, q in enumerate(PREDICTED_INPUTS):
        A = [_past_samples(U[:, q], taps) for U in blocks if U.shape[0] > taps]
        b = [U[taps:, q] for U in blocks if U.shape[0] > taps]
        if not A:
            raise ValueError(f"the records are too short for {taps} pressure taps")
        if not all(np.isfinite(U[:, q]).all() for U in blocks):
            raise ValueError("the pressures of the training records must be finite (no NaN)")
        coef[i] = np.linalg.lstsq(np.vstack(A), np.concatenate(b), rcond=None)[0]
    return coef


def _predicted_pressures(U, coef):
    """``(n, 2)`` one-step predictions of P1, P2; NaN for the first ``taps`` rows."""
    taps = coef.shape[1] - 1
    out = np.full((U.shape[0], len(PREDICTED_INPUTS)), np.nan)
    if U.shape[0] > taps:
        for i, q in enumerate(PREDICTED_INPUTS):
            out[taps:, i] = _past_samples(U[:, q], taps) @ coef[i]
    return out


def record_arrays(record, outputs=OUTPUT_COLUMNS) -> tuple[np.ndarray, np.ndarray]:
    """Inputs and outputs of one record as float arrays.

    Parameters
    ----------
    record : pandas.DataFrame
        Columns ``CV, P1, P2, T1`` and the outputs (``t`` optional), one row
        per sample.
    outputs : sequence of str, default ("X", "F")
        Output columns, in order.

    Returns
    -------
    U : ndarray of shape (n_samples, 4)
        CV, P1, P2, T1.
    Y : ndarray of shape (n_samples, len(outputs))
        The outputs.
    """
    cols = getattr(record, "columns", None)
    if cols is None:
        raise TypeError(f"record must be a pandas DataFrame, got {type(record).__name__}")
    missing = [c for c in (*INPUT_COLUMNS, *outputs) if c not in cols]
    if missing:
        raise ValueError(f"record is missing columns {missing}")
    U = np.ascontiguousarray(record[list(INPUT_COLUMNS)].to_numpy(dtype=np.float64))
    Y = np.ascontiguousarray(record[list(outputs)].to_numpy(dtype=np.float64))
    return U, Y


def _as_record_list(records):
    if hasattr(records, "columns"):
        return [records]
    if records is None:
        return []
    out = list(records)
    for r in out:
        if not hasattr(r, "columns"):
            raise TypeError(f"records must be DataFrames, got {type(r).__name__}")
    return out


def _regressors_arrays(U, Y, il, ol, coef=None, n_feedback=2):
    n = U.shape[0]
    taps = 0 if coef is None else coef.shape[1] - 1
    L = _max_lag(il, ol, taps)
    rows = np.arange(L, n)
    if rows.size == 0:
        d = _n_regressors(il, ol, taps, n_feedback)
        return np.zeros((0, d)), np.zeros((0, Y.shape[1])), rows
    parts = [U[rows - lag] for lag in il] + [Y[rows - lag, :n_feedback] for lag in ol]
    if taps:
        pred = _predicted_pressures(U, coef)
        parts += [pred[rows - lag] for lag in il]
    return np.hstack(parts), Y[rows], rows


def _check_predictor(pressure_predictor):
    if pressure_predictor is None:
        return None
    coef = np.asarray(pressure_predictor, dtype=np.float64)
    if coef.ndim != 2 or coef.shape[0] != len(PREDICTED_INPUTS) or coef.shape[1] < 2:
        raise ValueError(
            f"pressure_predictor must have shape (2, taps + 1) with taps >= 1, got {coef.shape}"
        )
    if not np.all(np.isfinite(coef)):
        raise ValueError("pressure_predictor must be finite")
    return coef


def build_regressors(
    records,
    input_lags=(0,),
    output_lags=(1,),
    pressure_predictor=None,
    outputs=OUTPUT_COLUMNS,
    feedback_outputs=None,
):
    """Regressor matrix and targets of one or several records.

    Parameters
    ----------
    records : DataFrame or list of DataFrame
        Records with columns ``CV, P1, P2, T1`` and the outputs. Regressor rows
        never use samples of another record.
    input_lags : sequence of int >= 0, default (0,)
        Lags of the inputs ``[CV, P1, P2, T1](t - lag)``.
    output_lags : sequence of int >= 1, default (1,)
        Lags of the fed-back outputs ``[X, F](t - lag)``; empty for a model
        without output feedback.
    pressure_predictor : ndarray of shape (2, taps + 1), optional
        Coefficients from ``fit_pressure_predictor``: the predicted pressures
        at each input lag are appended, and rows start ``taps`` samples later.
    outputs : sequence of str, default ("X", "F")
        Output columns (the targets), X first.
    feedback_outputs : sequence of str or None
        The first outputs, fed back at each output lag; None: all of them.

    Returns
    -------
    Phi : ndarray of shape (n_rows, n_regressors)
        Regressors, columns as ``regressor_names``: ``4 * len(input_lags) +
        n_feedback * len(output_lags)``, plus ``2 * len(input_lags)`` with a
        predictor.
    T : ndarray of shape (n_rows, len(outputs))
        Targets, the outputs at t.
    index : ndarray of shape (n_rows, 2) of int
        ``(record number, sample number)`` of each row; sample numbers start at
        ``max_lag`` in each record.
    """
    il, ol = _check_lags(input_lags, output_lags)
    outputs, nb = check_outputs(outputs, feedback_outputs)
    coef = _check_predictor(pressure_predictor)
    P, T, idx = [], [], []
    for i, rec in enumerate(_as_record_list(records)):
        U, Y = record_arrays(rec, outputs)
        p, t, rows = _regressors_arrays(U, Y, il, ol, coef, nb)
        P.append(p)
        T.append(t)
        idx.append(np.column_stack([np.full(rows.size, i), rows]))
    d = _n_regressors(il, ol, 0 if coef is None else coef.shape[1] - 1, nb)
    if not P:
        empty = np.zeros((0, 2), dtype=np.int64)
        return np.zeros((0, d)), np.zeros((0, len(outputs))), empty
    return np.vstack(P), np.vstack(T), np.vstack(idx).astype(np.int64)


def split_records(records, fractions=D.FRACTIONS):
    """Contiguous train / validation / test blocks of each record.

    Parameters
    ----------
    records : DataFrame or list of DataFrame
        Time-ordered records.
    fractions : sequence of 2 or 3 floats, default ``nnfdi.defaults.FRACTIONS``
        Fractions of each record for training, validation and (the rest) test.
        They must be >= 0 and sum to at most 1; the test block is what remains.

    Returns
    -------
    train, val, test : list of DataFrame
        For each record, its first ``round(f_train * n)`` samples go to
        ``train``, the next ``round(f_val * n)`` to ``val`` and the rest to
        ``test`` (empty blocks are left out). Blocks are never shuffled, so no
        neighbouring samples leak across the split.
    """
    fr = [float(f) for f in fractions]
    if len(fr) not in (2, 3) or any(f < 0 for f in fr) or sum(fr[:2]) > 1 + 1e-12:
        raise ValueError(f"fractions must be 2 or 3 values >= 0 summing to <= 1, got {fractions}")
    train, val, test = [], [], []
    for rec in _as_record_list(records):
        n = len(rec)
        n_tr = int(round(fr[0] * n))
        n_va = min(int(round(fr[1] * n)), n - n_tr)
        for lst, blk in (
            (train, rec.iloc[:n_tr]),
            (val, rec.iloc[n_tr : n_tr + n_va]),
            (test, rec.iloc[n_tr + n_va :]),
        ):
            if len(blk) > 0:
                lst.append(blk)
    return train, val, test


def _record_strength(record, column=STRENGTH_COLUMN, what="a strength-aware model",
                     meaning="the unsigned fault strength"):  # fmt: skip
    cols = getattr(record, "columns", None)
    if cols is None or column not in cols:
        raise ValueError(f"{what} needs the record column {column!r} ({meaning})")
    theta = record[column].to_numpy(dtype=np.float64)
    if not np.all(np.isfinite(theta)) or np.any((theta < 0) | (theta > 1)):
        raise ValueError(f"column {column!r} must be finite and in [0, 1]")
    return theta


def _record_age(record):
    return _record_strength(record, CHAMBER_AGE_COLUMN, "an age-aware model", "the chamber age")


def _regressors_of(records, il, ol, coef, graded, outputs=OUTPUT_COLUMNS, n_feedback=2,
                   aged=False):  # fmt: skip
    """``build_regressors``, with the strength appended as the last column when graded, and
    the chamber age after it when ``aged``."""
    Phi, T, idx = build_regressors(records, il, ol, coef, outputs, outputs[:n_feedback])
    if not graded:
        return Phi, T, idx
    recs = _as_record_list(records)
    readers = [_record_strength, _record_age] if aged else [_record_strength]
    extra = np.empty((Phi.shape[0], len(readers)))
    for i, rec in enumerate(recs):
        sel = idx[:, 0] == i
        for k, read in enumerate(readers):
            extra[sel, k] = read(rec)[idx[sel, 1]]
    return np.column_stack([Phi, extra]), T, idx


def _network_inputs(Phi, T, k, position):
    """Inputs of network ``k`` (0: X, 1: F, 2: Ps', ...) of a separate-output model.

    With ``position``, every network after the X network also takes the
    position X(t) (the first column of ``T``): the valve's flow is a static
    function of the plug position and the pressures, so given X(t) it is
    learnt to about 1e-5 instead of inheriting the error of the one-step X
    estimate; the chamber pressure balances the spring at X(t).
    """
    if k >= 1 and position:
        return np.column_stack([Phi, T[:, 0]])
    return Phi
