"""Compiled evaluation of NARX models: their networks flattened for the bank kernel."""

from __future__ import annotations

import hashlib

import numpy as np

from . import _narx_kernels as NK
from ._mlp import unpack_weights
from ._narx_kernels import _narx_run, state_length
from ._regressors import _max_lag, _n_regressors

__all__ = ["RESIDUAL_MODES", "NARXEvaluator"]

#: How a NARX model computes its estimates: one step ahead, or free run (not the fault modes
#: of ``nnfdi.damadics.MODES``).
RESIDUAL_MODES = ("series-parallel", "parallel")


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
    predicted regressors of a model. Predictors may have different numbers of
    taps: each is stored over the largest, zero-padded, and the kernel runs
    over a model's own taps. Networks that share their first layer's
    weighted sum come after the others in their pack
    (``_shared_first_layers``).
    """
    position = any(getattr(m, "flow_from_position", False) for m in models)
    width = d + 1 if position else d
    il, ol = models[0].input_lags_, models[0].output_lags_
    taps = max(m.pressure_taps_ for m in models)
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
        nets, lead, n_leaders, tile = _shared_first_layers(nets, models, base, K)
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
        row[NK.P_LEADERS], row[NK.P_TILE] = n_leaders, tile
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
    header[NK.H_PRED_TAPS] = int_at + len(models)
    ints.append(np.array([m.pressure_taps_ for m in models], dtype=np.int64))
    lags = np.array([*il, *ol], dtype=np.int64)
    ic = np.concatenate([header, lags, *table, *ints]).astype(np.int64)
    coefs = [_padded_predictor(m.pressure_predictor_, taps).ravel() for m in models if taps]
    fc = np.concatenate([*floats, yoff.ravel(), ygain.ravel(), *coefs])
    return np.ascontiguousarray(fc), np.ascontiguousarray(ic)


def _identity(models):
    """SHA-256 of what the bank kernel computes from, model by model: lags, outputs,
    pressure predictor and networks (weights, input columns, scalings).

    Independent of how ``_flatten_networks`` lays the networks out, so that a
    saved monitor state still resumes after a change of the kernel's layout.
    """
    digest = hashlib.sha256()
    for m in models:
        head = (tuple(m.input_lags_), tuple(m.output_lags_), tuple(m.outputs_), m.n_feedback_,
                m.pressure_taps_, bool(getattr(m, "flow_from_position", False)))  # fmt: skip
        digest.update(repr(head).encode())
        if m.pressure_taps_:
            digest.update(np.ascontiguousarray(m.pressure_predictor_, dtype=np.float64).tobytes())
        for net in m.networks_:
            for array in (
                net.weights_,
                np.asarray(net.layer_sizes_, dtype=np.int64),
                np.asarray(net.input_mask_, dtype=bool),
                net.x_scaler_.x_offset_,
                net.x_scaler_.gain_,
                net.y_scaler_.x_offset_,
                net.y_scaler_.gain_,
            ):
                digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()


def _padded_predictor(coef, taps):
    """``(2, taps + 1)`` coefficients: a model's own taps, zeros, then its constant."""
    own = coef.shape[1] - 1
    out = np.zeros((coef.shape[0], taps + 1))
    out[:, :own] = coef[:, :own]
    out[:, taps] = coef[:, own]
    return out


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

    When every leader that has followers has the same number of them (a bank
    of strength-aware models on one grid), those leaders come first and the
    followers are laid out in blocks that repeat them in order, so that the
    kernel copies a block of sums at once instead of gathering each one.

    Returns
    -------
    nets : list
        Leaders first, then the followers.
    lead : list of int
        Per network of ``nets``, the position of its leader (its own for a leader).
    n_leaders : int
    tile : int
        The length of a block of followers (the follower at position
        ``L + k`` is led by position ``k % tile``), or 0 when the followers
        are not laid out in blocks.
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
    first, groups = {}, {}
    for n, key in enumerate(keys):
        leader = first.setdefault(key, n)
        if leader != n:
            groups.setdefault(leader, []).append(n)
    leaders = [n for n in range(len(nets)) if first[keys[n]] == n]
    counts = {len(followers) for followers in groups.values()}
    if len(counts) == 1:
        led = [n for n in leaders if n in groups]
        leaders = led + [n for n in leaders if n not in groups]
        followers = [groups[n][b] for b in range(counts.pop()) for n in led]
        tile = len(led)
    else:
        followers = [n for n in range(len(nets)) if first[keys[n]] != n]
        tile = 0
    order = leaders + followers
    position = {n: k for k, n in enumerate(order)}
    lead = [position[first[keys[n]]] for n in order]
    return [nets[n] for n in order], lead, len(leaders), tile


class NARXEvaluator:
    """Compiled evaluation of several NARX models with common lags.

    The networks of all models are flattened into two buffers and evaluated
    by one numba kernel, networks of the same shape side by side
    (``nnfdi.nn._narx_kernels``).

    Parameters
    ----------
    models : list of NARXModel
        Fitted models with identical ``input_lags``, ``output_lags``, outputs
        and fed-back outputs, and all with pressure predictors (of any number
        of taps) or all without.

    Attributes
    ----------
    outputs : tuple of str
        The outputs every model estimates, in order.
    fc, ic : ndarray of float64, int64
        The flattened bank (layout in ``nnfdi.nn._narx_kernels``).
    identity : str
        SHA-256 of the models' lags, outputs, predictors and networks, in
        order (not of the layout of ``fc`` and ``ic``).
    state_size : int
        Length of one stream's state: past inputs, past measured outputs and
        the past outputs each model sees.
    """

    def __init__(self, models):
        if len(models) == 0:
            raise ValueError("at least one model is needed")
        il, ol = models[0].input_lags_, models[0].output_lags_
        taps = max(m.pressure_taps_ for m in models)
        outputs, nb = models[0].outputs_, models[0].n_feedback_
        for m in models:
            if m.input_lags_ != il or m.output_lags_ != ol:
                raise ValueError("all models must share input_lags and output_lags")
            if (m.pressure_taps_ > 0) != (taps > 0):
                raise ValueError(
                    "models with pressure predictors (pressure_taps > 0) and models without "
                    "them cannot share a bank"
                )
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
        self.identity = _identity(models)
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
