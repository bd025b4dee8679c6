"""NARX regressors, contiguous data split and the NARX model of the actuator."""

from __future__ import annotations

import numpy as np

from nnfdi import defaults as D
from nnfdi.schema import INPUT_COLUMNS, KNOWN_OUTPUTS, OUTPUT_COLUMNS, STRENGTH_COLUMN

from . import _narx_kernels as NK
from ._estimator import (
    _LM_CONSTRAINTS,
    MLPRegressorLM,
    NotFittedError,
    ParamsMixin,
    _check_hidden,
    _is_int,
    check_params,
    fix_input,
    mean_network,
)
from ._lm import LM_DEFAULTS
from ._mlp import mlp_n_weights, unpack_weights
from ._narx_kernels import _narx_run, state_length

__all__ = [
    "COMBINE_RESTARTS",
    "INPUT_COLUMNS",
    "OUTPUT_COLUMNS",
    "RESIDUAL_MODES",
    "STRENGTH_COLUMN",
    "NARXEvaluator",
    "NARXModel",
    "build_regressors",
    "derive_seed",
    "fit_pressure_predictor",
    "record_arrays",
    "regressor_names",
    "split_records",
]

#: How a NARX model computes its estimates: one step ahead, or free run (not the fault modes
#: of ``nnfdi.damadics.MODES``).
RESIDUAL_MODES = ("series-parallel", "parallel")
#: What ``NARXModel`` makes of the restarts of a network (keep the best, or average).
COMBINE_RESTARTS = ("best", "mean")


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


def split_records(records, fractions=(0.7, 0.15, 0.15)):
    """Contiguous train / validation / test blocks of each record.

    Parameters
    ----------
    records : DataFrame or list of DataFrame
        Time-ordered records.
    fractions : sequence of 2 or 3 floats, default (0.7, 0.15, 0.15)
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


# ----------------------------------------------------------------------------- evaluator
def _flatten_networks(models, d):
    """Flat ``fc`` / ``ic`` buffers of the bank kernel (``_narx_kernels``).

    Networks of the same shape are gathered in packs whose weights are
    interleaved network by network, so that the kernel's innermost loop runs
    over the networks of a pack. Each network reads only the regressor
    columns it uses; shorter input lists are padded with a constant column
    of zero weight. The networks after the X network of a
    ``flow_from_position`` model (flow, chamber pressure) take X(t) as
    regressor column ``d`` and are put in a second stage, after the X
    networks. With pressure predictors, the predicted pressures of
    model ``m`` are read from the columns ``width + 1 + o * K`` of the
    kernel's regressor rows, where ``o`` is the first model with the same
    predictor as ``m`` (each model of a bank has its own predictor; the
    strengths of a strength-aware model share one) and ``K`` is the number of
    predicted regressors of a model. Networks that share their first layer's
    weighted sum come after the others in their pack
    (``_shared_first_layers``).
    """
    position = any(getattr(m, "flow_from_position", False) for m in models)
    width = d + 1 if position else d
    il, ol = models[0].input_lags_, models[0].output_lags_
    taps = models[0].pressure_taps_
    ny, nb = len(models[0].outputs_), models[0].n_feedback_
    base = 4 * len(il) + nb * len(ol)
    K = d - base
    packs = {}
    yoff = np.zeros((len(models), ny))
    ygain = np.ones((len(models), ny))
    for mi, model in enumerate(models):
        q0 = 0
        for net in model.networks_:
            stage = int(q0 >= 1 and bool(getattr(model, "flow_from_position", False)))
            if net.n_features_in_ != d + stage:
                raise ValueError("network inputs do not match the model's regressors")
            sizes = tuple(int(s) for s in net.layer_sizes_)
            k = sizes[-1]
            yoff[mi, q0 : q0 + k] = net.y_scaler_.x_offset_
            ygain[mi, q0 : q0 + k] = net.y_scaler_.gain_
            packs.setdefault((stage, sizes[1:]), []).append((mi, q0, net))
            q0 += k
        if q0 != ny:
            raise ValueError(f"the networks of a NARX model must have {ny} outputs in total")
    owner = _predictor_owners(models) if taps else list(range(len(models)))
    table_at = NK.HEADER + len(il) + len(ol)
    int_at = table_at + NK.PACK_FIELDS * len(packs)
    floats, ints, table = [], [], []
    float_at, buffer = 0, 1
    for (stage, tail), nets in sorted(packs.items(), key=lambda kv: kv[0]):
        nets, lead, n_leaders = _shared_first_layers(nets, models, base, K)
        P = len(nets)
        nin = max(int(net.input_mask_.sum()) for _, _, net in nets)
        sizes = (nin, *tail)
        buffer = max(buffer, max(sizes) * P)
        cols = np.full((nin, P), width, dtype=np.int64)  # column ``width`` holds 0.0
        xoff = np.zeros((nin, P))
        xgain = np.zeros((nin, P))
        layers = [
            (np.zeros((a, b, P)), np.zeros((b, P)))
            for a, b in zip(sizes[:-1], sizes[1:], strict=True)
        ]
        for n, (mi, _, net) in enumerate(nets):
            used = np.flatnonzero(net.input_mask_)
            predicted = (used >= base) & (used < base + K)
            cols[: used.size, n] = np.where(
                predicted, used + width + 1 + owner[mi] * K - base, used
            )
            xoff[: used.size, n] = net.x_scaler_.x_offset_
            xgain[: used.size, n] = net.x_scaler_.gain_
            for (W, b), (Wp, bp) in zip(
                unpack_weights(net.weights_, net.layer_sizes_), layers, strict=True
            ):
                Wp[: W.shape[1], :, n] = W.T
                bp[:, n] = b
        row = np.zeros(NK.PACK_FIELDS, dtype=np.int64)
        row[NK.P_NETS], row[NK.P_LAYERS], row[NK.P_STAGE] = P, len(sizes) - 1, stage
        row[NK.P_LEADERS] = n_leaders
        for field, arr in (
            (NK.P_LEAD, np.asarray(lead, dtype=np.int64)),
            (NK.P_SIZES, np.array(sizes, dtype=np.int64)),
            (NK.P_COLS, cols.ravel()),
            (NK.P_MODEL, np.array([mi for mi, _, _ in nets], dtype=np.int64)),
            (NK.P_Q0, np.array([q0 for _, q0, _ in nets], dtype=np.int64)),
        ):
            row[field] = int_at
            ints.append(arr)
            int_at += arr.size
        row[NK.P_X] = float_at
        row[NK.P_W] = float_at + 2 * xoff.size
        parts = [xoff.ravel(), xgain.ravel()]
        for Wp, bp in layers:
            parts += [Wp.ravel(), bp.ravel()]
        floats += parts
        float_at += sum(x.size for x in parts)
        table.append(row)
    header = np.zeros(NK.HEADER, dtype=np.int64)
    header[NK.H_MODELS], header[NK.H_PACKS] = len(models), len(packs)
    header[NK.H_N_IN_LAGS], header[NK.H_N_OUT_LAGS] = len(il), len(ol)
    header[NK.H_MAX_LAG] = _max_lag(il, ol, taps)
    header[NK.H_LU] = max(max(il), taps)
    header[NK.H_LY] = max(ol) if ol else 0
    header[NK.H_WIDTH] = width
    header[NK.H_POSITION] = int(position)
    header[NK.H_BUFFER] = buffer
    header[NK.H_YOFF] = float_at
    header[NK.H_TAPS] = taps
    header[NK.H_PREDICTOR] = float_at + yoff.size + ygain.size
    header[NK.H_ROW] = width + 1 + len(models) * K
    header[NK.H_PRED_ROWS] = max(il) + 1 if taps else 0
    header[NK.H_PRED_OWNER] = int_at
    header[NK.H_NY], header[NK.H_NFB] = ny, nb
    ints.append(np.asarray(owner, dtype=np.int64))
    lags = np.array([*il, *ol], dtype=np.int64)
    ic = np.concatenate([header, lags, *table, *ints]).astype(np.int64)
    coefs = [m.pressure_predictor_.ravel() for m in models if taps]
    fc = np.concatenate([*floats, yoff.ravel(), ygain.ravel(), *coefs])
    return np.ascontiguousarray(fc), np.ascontiguousarray(ic)


def _predictor_owners(models):
    """Per model, the first model with the same pressure predictor (which computes it)."""
    first, owner = {}, []
    for mi, model in enumerate(models):
        key = np.ascontiguousarray(model.pressure_predictor_).tobytes()
        owner.append(first.setdefault(key, mi))
    return owner


def _shared_first_layers(nets, models, base, K):
    """Order a pack's networks leaders first; each follower's leader computes its sum.

    Two networks share the weighted sum of their first layer when they read the
    same regressors with the same scaling and first-layer weights; predicted
    pressures are the same regressors when their models' predictors are equal.
    A strength-aware model held at each strength of a grid gives such networks
    (``fix_input`` changes the first layer's biases only).

    Returns
    -------
    nets : list
        Leaders first, in their original order, then the followers.
    lead : list of int
        Per network of ``nets``, the position of its leader (its own for a leader).
    n_leaders : int
    """
    keys = []
    for mi, _, net in nets:
        used = np.flatnonzero(net.input_mask_)
        predicted = bool(((used >= base) & (used < base + K)).any())
        coef = models[mi].pressure_predictor_ if predicted else None
        W1, _ = unpack_weights(net.weights_, net.layer_sizes_)[0]
        keys.append(
            (
                used.tobytes(),
                None if coef is None else np.ascontiguousarray(coef).tobytes(),
                net.x_scaler_.x_offset_.tobytes(),
                net.x_scaler_.gain_.tobytes(),
                np.ascontiguousarray(W1).tobytes(),
            )
        )
    first = {}
    for n, key in enumerate(keys):
        first.setdefault(key, n)
    leaders = [n for n in range(len(nets)) if first[keys[n]] == n]
    followers = [n for n in range(len(nets)) if first[keys[n]] != n]
    order = leaders + followers
    position = {n: k for k, n in enumerate(order)}
    lead = [position[first[keys[n]]] for n in order]
    return [nets[n] for n in order], lead, len(leaders)


class NARXEvaluator:
    """Compiled evaluation of several NARX models with common lags.

    The networks of all models are flattened into two buffers and evaluated
    by one numba kernel, networks of the same shape side by side
    (``nnfdi.nn._narx_kernels``).

    Parameters
    ----------
    models : list of NARXModel
        Fitted models with identical ``input_lags``, ``output_lags``,
        ``pressure_taps``, outputs and fed-back outputs.

    Attributes
    ----------
    outputs : tuple of str
        The outputs every model estimates, in order.
    fc, ic : ndarray of float64, int64
        The flattened bank (layout in ``nnfdi.nn._narx_kernels``).
    state_size : int
        Length of one stream's state: past inputs, past measured outputs and
        the past outputs each model sees.
    """

    def __init__(self, models):
        if len(models) == 0:
            raise ValueError("at least one model is needed")
        il, ol = models[0].input_lags_, models[0].output_lags_
        taps = models[0].pressure_taps_
        outputs, nb = models[0].outputs_, models[0].n_feedback_
        for m in models:
            if m.input_lags_ != il or m.output_lags_ != ol or m.pressure_taps_ != taps:
                raise ValueError("all models must share input_lags, output_lags and pressure_taps")
            if m.outputs_ != outputs or m.n_feedback_ != nb:
                raise ValueError(
                    f"all models must share their outputs and fed-back outputs; "
                    f"got {outputs} and {m.outputs_}"
                )
        self.input_lags = il
        self.output_lags = ol
        self.outputs = outputs
        self.n_feedback = nb
        self.max_lag = _max_lag(il, ol, taps)
        self.n_models = len(models)
        self.fc, self.ic = _flatten_networks(models, _n_regressors(il, ol, taps, nb))
        self._Lu, self._Ly = int(self.ic[NK.H_LU]), int(self.ic[NK.H_LY])
        self.state_size = state_length(self.ic)

    def new_state(self, n_streams):
        """Fresh evaluation state: ``(per-stream rows, sample counter)``."""
        return np.zeros((int(n_streams), self.state_size)), np.zeros(1, dtype=np.int64)

    def resync(self, state):
        """Make every model's past outputs equal to the measured ones (free-run restart)."""
        rows = state[0]
        lo = 4 * self._Lu
        hi = lo + self.n_feedback * self._Ly
        seen = rows[:, hi : hi + self.n_feedback * self._Ly * self.n_models].reshape(
            rows.shape[0], self.n_models, -1
        )
        seen[...] = rows[:, None, lo:hi]

    def run(self, U, Y, state, parallel, free_from=0, out=None):
        """Estimates for a block of steps.

        Parameters
        ----------
        U : ndarray of shape (n_steps, n_streams, 4)
        Y : ndarray of shape (n_steps, n_streams, n_outputs)
        state : tuple
            From ``new_state`` (updated in place).
        parallel : bool
            Free-run (True) or one-step-ahead (False).
        free_from : int
            First sample number (counted from the start of the state) to
            estimate; earlier samples give NaN and feed measured outputs.
        out : ndarray of shape (n_steps, n_streams, n_models, n_outputs), optional
            Where to write the estimates.

        Returns
        -------
        ndarray of shape (n_steps, n_streams, n_models, n_outputs)
        """
        U = np.ascontiguousarray(U, dtype=np.float64)
        Y = np.ascontiguousarray(Y, dtype=np.float64)
        if out is None:
            out = np.empty((U.shape[0], U.shape[1], self.n_models, len(self.outputs)))
        _narx_run(U, Y, out, self.fc, self.ic, state[0], state[1], bool(parallel), int(free_from))
        return out

    def estimates(self, U, Y, mode="series-parallel", start=None):
        """Batch estimates of one record.

        Parameters
        ----------
        U : ndarray of shape (n_samples, 4)
        Y : ndarray of shape (n_samples, n_outputs)
        mode : {"series-parallel", "parallel"}
        start : int or None
            First sample to estimate (default ``max_lag``); in parallel mode
            the free run starts there from the measured past outputs.

        Returns
        -------
        ndarray of shape (n_samples, n_models, n_outputs)
            NaN before ``max(start, max_lag)``.
        """
        parallel = _check_mode(mode)
        start = self.max_lag if start is None else int(start)
        if start < 0:
            raise ValueError(f"start must be >= 0, got {start}")
        state = self.new_state(1)
        return self.run(U[:, None, :], Y[:, None, :], state, parallel, start)[:, 0]


def _check_mode(mode):
    if mode not in RESIDUAL_MODES:
        raise ValueError(f"mode must be one of {RESIDUAL_MODES}, got {mode!r}")
    return mode == "parallel"


# ----------------------------------------------------------------------------- model
class NARXModel(ParamsMixin):
    """NARX neural model of the actuator: ``[CV, P1, P2, T1, X, F] -> [X, F](t)``.

    The defaults are the project's (``nnfdi.defaults``), the same as ``nnfdi
    train`` and ``ModelSettings``.

    Parameters
    ----------
    hidden_layer_sizes : tuple of int, default (10, 8)
        Hidden layer widths of each network.
    outputs : tuple of str, default ("X", "F")
        Record columns the model estimates, X first; ``("X", "F", "Ps")``
        adds the chamber-pressure transducer Ps' of DABLib's ExtAct block.
    feedback_outputs : tuple of str or None, default None
        The first outputs, whose past measured values are regressors at each
        output lag; None: all outputs. A measurement fault such as f14 (a gain
        on Ps') is hidden from a model that feeds the faulty signal back, so
        Ps' is best estimated without its own past: ``feedback_outputs=("X",
        "F")``.
    input_lags : tuple of int, default (0, 1, 2)
        Lags of the inputs ``CV, P1, P2, T1``.
    output_lags : tuple of int, default (1,)
        Lags of the outputs ``X, F`` fed back; ``()`` for no output feedback.
    separate_outputs : bool, default True
        False: one network with all outputs; True: one network per output.
    flow_from_position : bool, default True
        The flow network (and the network of every later output) also takes
        the position X(t): measured in series-parallel evaluation, the model's
        own estimate of X(t) in parallel (free-run) evaluation. Needs
        ``separate_outputs=True``.
    pressure_taps : int, default 20
        With ``N > 0``, linear one-step predictors of P1 and P2 from their own
        past N samples are fitted on the training records
        (``fit_pressure_predictor``), and the predicted pressures at each
        input lag are added to the regressors. The position responds to the
        pressures through the plug force, so the transducer noise on P1', P2'
        passes into the X estimate; the predictions carry much less of it,
        and the network learns how to blend them with the measured values.
    n_restarts : int >= 1, default 1
        Networks trained per output from different initialisations, combined
        as ``combine_restarts`` says. Their MSE on the validation records
        (training records without) ranks them: on noisy records early
        stopping sometimes ends a run long before it has converged, and the
        validation MSE tells such runs apart (see docs/models.md). Training time
        grows in proportion.
    combine_restarts : {"best", "mean"}, default "best"
        What becomes of the ``n_restarts`` networks of an output: ``"best"``
        keeps the one with the lowest validation MSE; ``"mean"`` keeps them
        all (those with a finite MSE) as one network whose estimate is their
        mean (``mean_network``: hidden layers ``n_restarts`` times wider,
        block-diagonal). On noisy
        records the mean cancels much of the error that depends on the
        initialisation (see docs/models.md); evaluation costs grow with the
        width.
    strength_input : bool, default False
        A strength-aware model of a faulty behaviour: every network also
        takes the fault strength theta(t) (the records' ``strength`` column,
        unsigned, in [0, 1]) as its last regressor, so one model covers the
        fault's whole range. Its estimates need a strength: ``at_strength``
        gives the ordinary model at one strength (the strength folded into
        the first layer's biases), which the bank evaluates at every
        strength of its grid.
    epochs, goal, max_fail, min_grad, mu, mu_dec, mu_inc, mu_max
        Levenberg-Marquardt parameters (see ``MLPRegressorLM``).
    random_state : int >= 0 or None, default 0
        Seed of the initialisation (per-output networks use
        ``derive_seed(random_state, k)``; restart ``r >= 1`` of a network
        seeded ``s`` uses ``derive_seed(s, r)``).

    Attributes
    ----------
    networks_ : list of MLPRegressorLM
        One network (all outputs) or one per output, in the order of ``outputs``.
    outputs_ : tuple of str
        Validated outputs.
    n_feedback_ : int
        Number of fed-back outputs (the first ``n_feedback_`` of ``outputs_``).
    input_lags_, output_lags_ : tuple of int
        Validated lags.
    max_lag_ : int
        Largest lag, counting the pressure taps; the first ``max_lag_``
        samples of a record have no estimate.
    n_regressors_ : int
        Regressor length ``4 * len(input_lags) + n_feedback_ * len(output_lags)``, plus
        ``2 * len(input_lags)`` with pressure predictors (without the strength
        of a strength-aware model, which comes after them).
    pressure_taps_ : int
        Taps of the pressure predictors (0: none).
    pressure_predictor_ : ndarray of shape (2, pressure_taps_ + 1) or None
        Their coefficients (``fit_pressure_predictor``).
    records_ : list of TrainingRecord
        Training record of each network.
    stop_reasons_ : list of str
        Stop reason of each network.
    n_epochs_ : list of int
        Epochs of each network.
    restart_mse_ : list of list of float or None
        Per network, the scaled-space MSE that chose among the restarts
        (validation, else training), one entry per restart; with
        ``combine_restarts="best"`` the kept network is the first with the
        lowest, with ``"mean"`` the merged network carries that restart's
        training record, stop reason and epochs. None for models assembled from networks
        (pruning) or loaded from files written before restarts existed.

    Notes
    -----
    The regressor of sample t is, for each input lag ``d``,
    ``CV, P1, P2, T1`` at ``t - d``, then for each output lag ``d``, ``X, F`` at
    ``t - d`` (``regressor_names`` gives the column names); with
    ``flow_from_position`` the flow network's regressor ends with ``X(t)``.
    Regressor columns that are constant in the training data are removed by the
    networks. Training is always series-parallel (measured past outputs in the
    regressors), with early stopping on the validation records. Estimates can
    be computed series-parallel (one step ahead) or parallel (free run on the
    model's own past estimates, initialised from measured outputs).
    """

    _PARAM_NAMES = (
        "hidden_layer_sizes",
        "outputs",
        "feedback_outputs",
        "input_lags",
        "output_lags",
        "separate_outputs",
        "flow_from_position",
        "pressure_taps",
        "n_restarts",
        "combine_restarts",
        "strength_input",
        *LM_DEFAULTS,
        "random_state",
    )

    def __init__(
        self,
        hidden_layer_sizes=D.HIDDEN_LAYER_SIZES,
        outputs=OUTPUT_COLUMNS,
        feedback_outputs=None,
        input_lags=D.INPUT_LAGS,
        output_lags=D.OUTPUT_LAGS,
        separate_outputs=D.SEPARATE_OUTPUTS,
        flow_from_position=D.FLOW_FROM_POSITION,
        pressure_taps=D.PRESSURE_TAPS,
        n_restarts=D.N_RESTARTS,
        combine_restarts=D.COMBINE_RESTARTS,
        strength_input=False,
        epochs=1000,
        goal=0.0,
        max_fail=6,
        min_grad=1e-7,
        mu=0.001,
        mu_dec=0.1,
        mu_inc=10.0,
        mu_max=1e10,
        random_state=0,
    ):
        self.hidden_layer_sizes = hidden_layer_sizes
        self.outputs = outputs
        self.feedback_outputs = feedback_outputs
        self.input_lags = input_lags
        self.output_lags = output_lags
        self.separate_outputs = separate_outputs
        self.flow_from_position = flow_from_position
        self.pressure_taps = pressure_taps
        self.n_restarts = n_restarts
        self.combine_restarts = combine_restarts
        self.strength_input = strength_input
        self.epochs = epochs
        self.goal = goal
        self.max_fail = max_fail
        self.min_grad = min_grad
        self.mu = mu
        self.mu_dec = mu_dec
        self.mu_inc = mu_inc
        self.mu_max = mu_max
        self.random_state = random_state

    def _validate_params(self):
        check_params(self.get_params(), _LM_CONSTRAINTS)
        if not _check_hidden(self.hidden_layer_sizes):
            raise ValueError(
                "parameter 'hidden_layer_sizes' must be a non-empty sequence of ints >= 1, "
                f"got {self.hidden_layer_sizes!r}"
            )
        if not isinstance(self.separate_outputs, (bool, np.bool_)):
            raise ValueError(
                f"parameter 'separate_outputs' must be a bool, got {self.separate_outputs!r}"
            )
        if not isinstance(self.flow_from_position, (bool, np.bool_)):
            raise ValueError(
                f"parameter 'flow_from_position' must be a bool, got {self.flow_from_position!r}"
            )
        if self.flow_from_position and not self.separate_outputs:
            raise ValueError("flow_from_position=True needs separate_outputs=True")
        if not isinstance(self.strength_input, (bool, np.bool_)):
            raise ValueError(
                f"parameter 'strength_input' must be a bool, got {self.strength_input!r}"
            )
        _check_taps(self.pressure_taps)
        if not (_is_int(self.n_restarts) and self.n_restarts >= 1):
            raise ValueError(f"parameter 'n_restarts' must be an int >= 1, got {self.n_restarts!r}")
        combine = self.combine_restarts
        if not (isinstance(combine, str) and combine in COMBINE_RESTARTS):
            raise ValueError(
                f"parameter 'combine_restarts' must be one of {COMBINE_RESTARTS}, got {combine!r}"
            )
        rs = self.random_state
        if not (rs is None or (_is_int(rs) and rs >= 0)):
            raise ValueError(f"parameter 'random_state' must be an int >= 0 or None, got {rs!r}")
        check_outputs(self.outputs, self.feedback_outputs)
        return _check_lags(self.input_lags, self.output_lags)

    def _network(self, random_state):
        lm = {k: getattr(self, k) for k in LM_DEFAULTS}
        return MLPRegressorLM(
            hidden_layer_sizes=tuple(int(h) for h in self.hidden_layer_sizes),
            random_state=random_state,
            **lm,
        )

    def _fit_network(self, seed, X, y, Xv, yv):
        """Train ``n_restarts`` networks; keep the lowest validation (else training)
        MSE, or their mean with ``combine_restarts="mean"``."""
        nets, best, best_score, scores = [], 0, np.inf, []
        for r in range(int(self.n_restarts)):
            net = self._network(seed if r == 0 else derive_seed(seed, r)).fit(X, y, Xv, yv)
            score = float(net.val_mse_ if Xv is not None else net.train_mse_)
            scores.append(score)
            # a NaN score (diverged run) never beats a finite one
            if np.isfinite(score) and score < best_score:
                best, best_score = r, score
            nets.append(net)
        # a diverged run would spoil the mean: average the finite ones only
        finite = [r for r, score in enumerate(scores) if np.isfinite(score)]
        if self.combine_restarts == "mean" and len(finite) > 1:
            members = [nets[r] for r in finite]
            return mean_network(members, X, y, Xv, yv, record_from=finite.index(best)), scores
        return nets[best], scores

    def fit(self, records, val_records=None):
        """Train series-parallel on the training records.

        Parameters
        ----------
        records : DataFrame or list of DataFrame
            Training records (columns ``CV, P1, P2, T1``, the outputs, and
            ``strength`` for a strength-aware model).
        val_records : DataFrame, list of DataFrame or None
            Validation records for early stopping.

        Returns
        -------
        self : NARXModel
        """
        il, ol = self._validate_params()
        outputs, nb = check_outputs(self.outputs, self.feedback_outputs)
        taps = int(self.pressure_taps)
        coef = fit_pressure_predictor(records, taps) if taps else None
        graded = bool(self.strength_input)
        Phi, T, _ = _regressors_of(records, il, ol, coef, graded, outputs, nb)
        if Phi.shape[0] == 0:
            raise ValueError("the training records are too short for the lags")
        Pv = Tv = None
        if val_records is not None and len(_as_record_list(val_records)) > 0:
            Pv, Tv, _ = _regressors_of(val_records, il, ol, coef, graded, outputs, nb)
            if Pv.shape[0] == 0:
                Pv = Tv = None
        if self.separate_outputs:
            position = bool(self.flow_from_position)
            fitted = []
            for k in range(len(outputs)):
                Xk = _network_inputs(Phi, T, k, position)
                Xvk = None if Pv is None else _network_inputs(Pv, Tv, k, position)
                yvk = None if Tv is None else Tv[:, k]
                seed = derive_seed(self.random_state, k)
                fitted.append(self._fit_network(seed, Xk, T[:, k], Xvk, yvk))
        else:
            fitted = [self._fit_network(self.random_state, Phi, T, Pv, Tv)]
        self._set_networks([net for net, _ in fitted], il, ol, coef)
        self.restart_mse_ = [scores for _, scores in fitted]
        return self

    def _set_networks(self, nets, il, ol, pressure_predictor=None):
        taps = 0 if pressure_predictor is None else pressure_predictor.shape[1] - 1
        self.outputs_, self.n_feedback_ = check_outputs(self.outputs, self.feedback_outputs)
        self.networks_ = list(nets)
        self.input_lags_ = tuple(il)
        self.output_lags_ = tuple(ol)
        self.pressure_taps_ = taps
        self.pressure_predictor_ = pressure_predictor
        self.max_lag_ = _max_lag(il, ol, taps)
        self.n_regressors_ = _n_regressors(il, ol, taps, self.n_feedback_)
        self.records_ = [n.record_ for n in nets]
        self.stop_reasons_ = [n.stop_reason_ for n in nets]
        self.n_epochs_ = [n.n_epochs_ for n in nets]
        self.restart_mse_ = None
        self._evaluator = None
        return self

    def _check_fitted(self):
        if not hasattr(self, "networks_"):
            raise NotFittedError("this NARXModel is not fitted yet; call fit before using it")

    @property
    def structure_(self) -> list[tuple[int, ...]]:
        """Layer sizes ``(n_inputs_used, *hidden, n_outputs)`` of each network."""
        self._check_fitted()
        return [tuple(n.layer_sizes_) for n in self.networks_]

    @property
    def n_weights_(self) -> int:
        """Total number of weights and biases of the networks."""
        self._check_fitted()
        return sum(n.n_weights_ for n in self.networks_)

    def regressors(self, records):
        """Regressors and targets of records as this model sees them.

        ``build_regressors`` with the model's lags and pressure predictors,
        and the records' strength as the last column of a strength-aware model.

        Returns
        -------
        Phi, T, index
            As ``build_regressors``.
        """
        self._check_fitted()
        return _regressors_of(
            records,
            self.input_lags_,
            self.output_lags_,
            self.pressure_predictor_,
            bool(self.strength_input),
            self.outputs_,
            self.n_feedback_,
        )

    def evaluator(self) -> NARXEvaluator:
        """Compiled evaluator of this model (cached)."""
        self._check_fitted()
        if self.strength_input:
            raise ValueError(
                "a strength-aware model has no evaluator of its own; use at_strength(theta)"
            )
        if getattr(self, "_evaluator", None) is None:
            self._evaluator = NARXEvaluator([self])
        return self._evaluator

    def predict_regressors(self, Phi, position=None):
        """Estimates of the outputs at t from a regressor matrix.

        Parameters
        ----------
        Phi : ndarray of shape (n_rows, n_regressors_)
        position : ndarray of shape (n_rows,), optional
            X(t) for the later networks of a ``flow_from_position`` model:
            the measured position (series-parallel); by default the model's
            own estimate of X(t) (as in a free run).

        Returns
        -------
        ndarray of shape (n_rows, len(outputs_))
        """
        self._check_fitted()
        if len(self.networks_) == 1:
            return self.networks_[0].predict(Phi)
        x_hat = self.networks_[0].predict(Phi)
        later = Phi
        if getattr(self, "flow_from_position", False):
            x_in = x_hat if position is None else np.asarray(position, dtype=np.float64)
            later = np.column_stack([Phi, x_in])
        return np.column_stack([x_hat, *(net.predict(later) for net in self.networks_[1:])])

    def predict(self, record, mode="series-parallel", start=None):
        """Estimates of the outputs (X, F, ...) for every sample of one record.

        Parameters
        ----------
        record : DataFrame
            Columns ``CV, P1, P2, T1`` and the outputs.
        mode : {"series-parallel", "parallel"}, default "series-parallel"
            One-step-ahead on measured past outputs, or free run on the model's
            own past estimates.
        start : int or None
            First sample to estimate (default ``max_lag_``); in parallel mode
            the free run starts there, initialised from the measured outputs.

        Returns
        -------
        ndarray of shape (n_samples, len(outputs_))
            Estimates of the outputs, NaN before ``max(start, max_lag_)``.

        Notes
        -----
        A strength-aware model takes the record's ``strength`` column: at a
        constant strength it runs as ``at_strength(theta)``; a varying one
        is supported series-parallel only.
        """
        if self.strength_input:
            return self._graded_predict(record, mode, start)
        U, Y = record_arrays(record, self.outputs_)
        return self.evaluator().estimates(U, Y, mode, start)[:, 0, :]

    def _graded_predict(self, record, mode, start):
        self._check_fitted()
        theta = _record_strength(record)
        if theta.size and np.all(theta == theta[0]):
            return self.at_strength(float(theta[0])).predict(record, mode, start)
        if _check_mode(mode):
            raise ValueError("a varying strength is supported series-parallel only")
        Phi, T, idx = self.regressors(record)
        out = np.full((len(record), len(self.outputs_)), np.nan)
        rows = idx[:, 1]
        est = self.predict_regressors(Phi, position=T[:, 0])
        keep = rows >= (0 if start is None else int(start))
        out[rows[keep]] = est[keep]
        return out

    def at_strength(self, strength) -> NARXModel:
        """The model of the faulty behaviour at one fault strength.

        Parameters
        ----------
        strength : float in [0, 1]
            Unsigned fault strength.

        Returns
        -------
        NARXModel
            An ordinary fitted model (``strength_input=False``) whose networks
            compute exactly what this model's networks compute with the
            strength input at ``strength`` (``nnfdi.nn.fix_input``).
        """
        self._check_fitted()
        if not self.strength_input:
            raise ValueError("at_strength needs a strength-aware model (strength_input=True)")
        s = float(strength)
        if not 0.0 <= s <= 1.0:
            raise ValueError(f"strength must be in [0, 1], got {strength!r}")
        params = self.get_params()
        params["strength_input"] = False
        column = self.n_regressors_
        nets = [fix_input(net, column, s) for net in self.networks_]
        model = NARXModel(**params)._set_networks(
            nets, self.input_lags_, self.output_lags_, self.pressure_predictor_
        )
        model.restart_mse_ = self.restart_mse_
        return model

    def mse(self, records, mode="series-parallel"):
        """Mean squared error of the estimates over records and all outputs.

        Parameters
        ----------
        records : DataFrame or list of DataFrame
        mode : {"series-parallel", "parallel"}

        Returns
        -------
        float
            Mean of ``(Y - estimate)**2`` over all estimated samples and all
            outputs, in the units of the records (NaN if no sample).
        """
        self._check_fitted()
        se, n = 0.0, 0
        for rec in _as_record_list(records):
            U, Y = record_arrays(rec, self.outputs_)
            if U.shape[0] == 0:
                continue
            e = Y - self.predict(rec, mode)
            ok = np.all(np.isfinite(e), axis=1)
            se += float(np.sum(e[ok] ** 2))
            n += int(ok.sum()) * Y.shape[1]
        return se / n if n else float("nan")

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict:
        """Plain-data form: ``{"meta": JSON-able dict, "arrays": dict of ndarray}``.

        The arrays of network ``k`` are stored under ``net{k}/<name>`` (see
        ``MLPRegressorLM.to_dict``).
        """
        self._check_fitted()
        params = self.get_params()
        params["hidden_layer_sizes"] = [int(h) for h in params["hidden_layer_sizes"]]
        params["outputs"] = list(self.outputs_)
        params["feedback_outputs"] = list(self.outputs_[: self.n_feedback_])
        params["input_lags"] = [int(v) for v in params["input_lags"]]
        params["output_lags"] = [int(v) for v in params["output_lags"]]
        params["separate_outputs"] = bool(params["separate_outputs"])
        params["flow_from_position"] = bool(params["flow_from_position"])
        params["pressure_taps"] = int(params["pressure_taps"])
        params["n_restarts"] = int(params["n_restarts"])
        params["combine_restarts"] = str(params["combine_restarts"])
        params["strength_input"] = bool(params["strength_input"])
        for k in LM_DEFAULTS:
            v = params[k]
            params[k] = int(v) if _is_int(v) else float(v)
        rs = params["random_state"]
        params["random_state"] = None if rs is None else int(rs)
        nets_meta, arrays = [], {}
        for k, net in enumerate(self.networks_):
            d = net.to_dict()
            nets_meta.append(d["meta"])
            for name, arr in d["arrays"].items():
                arrays[f"net{k}/{name}"] = arr
        if self.pressure_predictor_ is not None:
            arrays["pressure_predictor"] = np.array(self.pressure_predictor_)
        meta = {
            "class": "NARXModel",
            "params": params,
            "input_lags": list(self.input_lags_),
            "output_lags": list(self.output_lags_),
            "pressure_taps": int(self.pressure_taps_),
            "networks": nets_meta,
        }
        if self.restart_mse_ is not None:
            meta["restart_mse"] = [[_json_float(v) for v in s] for s in self.restart_mse_]
        return {"meta": meta, "arrays": arrays}

    @classmethod
    def from_dict(cls, data) -> NARXModel:
        """Rebuild a fitted model from ``to_dict`` output."""
        meta, arrays = data["meta"], data["arrays"]
        if meta.get("class") != "NARXModel":
            raise ValueError(f"not a NARXModel dict (class={meta.get('class')!r})")
        params = dict(meta["params"])
        params["hidden_layer_sizes"] = tuple(params["hidden_layer_sizes"])
        params["input_lags"] = tuple(params["input_lags"])
        params["output_lags"] = tuple(params["output_lags"])
        # files written before the outputs were a parameter hold X and F, both fed back
        params["outputs"] = tuple(params.get("outputs", OUTPUT_COLUMNS))
        fb = params.get("feedback_outputs")
        params["feedback_outputs"] = None if fb is None else tuple(fb)
        outputs, nb = check_outputs(params["outputs"], params["feedback_outputs"])
        model = cls(**params)
        nets = []
        for k, nm in enumerate(meta["networks"]):
            pre = f"net{k}/"
            arrs = {n[len(pre) :]: a for n, a in arrays.items() if n.startswith(pre)}
            nets.append(MLPRegressorLM.from_dict({"meta": nm, "arrays": arrs}))
        if len(nets) not in (1, len(outputs)):
            raise ValueError(
                f"a NARXModel of {len(outputs)} outputs has 1 or {len(outputs)} networks, "
                f"got {len(nets)}"
            )
        il, ol = _check_lags(meta["input_lags"], meta["output_lags"])
        taps = _check_taps(meta.get("pressure_taps", 0))
        coef = None
        if taps:
            if "pressure_predictor" not in arrays:
                raise ValueError("the pressure predictor's coefficients are missing")
            coef = _check_predictor(arrays["pressure_predictor"])
            if coef.shape[1] != taps + 1:
                raise ValueError("the pressure predictor does not match pressure_taps")
        position = bool(params.get("flow_from_position", False))
        graded = int(bool(params.get("strength_input", False)))
        if position and len(nets) != len(outputs):
            raise ValueError("a flow_from_position model has one network per output")
        for k, net in enumerate(nets):
            extra = (1 if position and k >= 1 else 0) + graded
            if net.n_features_in_ != _n_regressors(il, ol, taps, nb) + extra:
                raise ValueError("network inputs do not match the lags")
        if sum(n.n_outputs_ for n in nets) != len(outputs):
            raise ValueError(f"the networks must have {len(outputs)} outputs in total")
        model._set_networks(nets, il, ol, coef)
        restart_mse = meta.get("restart_mse")
        if restart_mse is not None:
            ok = isinstance(restart_mse, list) and len(restart_mse) == len(nets)
            ok = ok and all(
                isinstance(s, list) and s and all(v is None or _is_number(v) for v in s)
                for s in restart_mse
            )
            if not ok:
                raise ValueError("restart_mse must list the restarts' MSEs of each network")
            model.restart_mse_ = [[_float_or_nan(v) for v in s] for s in restart_mse]
        return model


def _record_strength(record):
    cols = getattr(record, "columns", None)
    if cols is None or STRENGTH_COLUMN not in cols:
        raise ValueError(
            f"a strength-aware model needs the record column {STRENGTH_COLUMN!r} "
            "(the unsigned fault strength)"
        )
    theta = record[STRENGTH_COLUMN].to_numpy(dtype=np.float64)
    if not np.all(np.isfinite(theta)) or np.any((theta < 0) | (theta > 1)):
        raise ValueError(f"column {STRENGTH_COLUMN!r} must be finite and in [0, 1]")
    return theta


def _regressors_of(records, il, ol, coef, graded, outputs=OUTPUT_COLUMNS, n_feedback=2):
    """``build_regressors``, with the strength appended as the last column when graded."""
    Phi, T, idx = build_regressors(records, il, ol, coef, outputs, outputs[:n_feedback])
    if not graded:
        return Phi, T, idx
    recs = _as_record_list(records)
    theta = np.empty(Phi.shape[0])
    for i, rec in enumerate(recs):
        sel = idx[:, 0] == i
        theta[sel] = _record_strength(rec)[idx[sel, 1]]
    return np.column_stack([Phi, theta]), T, idx


def _json_float(v):
    v = float(v)
    return v if np.isfinite(v) else None


def _float_or_nan(v):
    return float("nan") if v is None else float(v)


def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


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


def _remove_hidden_unit(weights, sizes, layer, unit):
    """Weights and sizes of the network without hidden unit ``unit`` of ``layer``.

    ``layer`` counts hidden layers from 1. Row ``unit`` of ``W_layer`` and
    ``b_layer`` and column ``unit`` of ``W_{layer+1}`` are dropped.
    """
    sizes = tuple(sizes)
    new_sizes = list(sizes)
    new_sizes[layer] -= 1
    new_sizes = tuple(new_sizes)
    old = unpack_weights(np.asarray(weights), sizes)
    w = np.empty(mlp_n_weights(new_sizes))
    new = unpack_weights(w, new_sizes)
    for l, ((Wo, bo), (Wn, bn)) in enumerate(zip(old, new, strict=True)):
        Wt, bt = Wo, bo
        if l == layer - 1:
            Wt = np.delete(Wt, unit, axis=0)
            bt = np.delete(bt, unit)
        if l == layer:
            Wt = np.delete(Wt, unit, axis=1)
        Wn[...] = Wt
        bn[...] = bt
    return w, new_sizes
