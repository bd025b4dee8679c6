"""Numba kernels of ``nnfdi.nn`` (no validation, no I/O; callers allocate ``out``)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["_mlp_jacobian_backward", "_narx_run"]

_YMIN = -1.0  # mapminmax lower bound of the scaled range


@njit(cache=True, inline="always")
def _tanh(x):
    """tanh through one exp: about twice as fast as libm's in this hot loop.

    Absolute error below 4e-16 (the cancellation near 0 is absolute, not
    relative), far under the models' own errors; batch and streaming share it.
    """
    if x > 20.0:
        return 1.0
    if x < -20.0:
        return -1.0
    return 1.0 - 2.0 / (math.exp(2.0 * x) + 1.0)


@njit(cache=True, inline="always")
def _mlp_eval_one(W, m, sizes, a_in, a_out, n_layers):
    """Forward pass of model ``m`` of a stacked weight array, in place in buffers.

    ``a_in[:sizes[0]]`` holds the scaled inputs; the function returns the
    buffer that holds the ``sizes[-1]`` outputs.
    """
    off = 0
    src = a_in
    dst = a_out
    for l in range(n_layers):
        nin = sizes[l]
        nout = sizes[l + 1]
        boff = off + nin * nout
        for i in range(nout):
            acc = 0.0
            row = off + i * nin
            for j in range(nin):
                acc += src[j] * W[m, row + j]
            acc += W[m, boff + i]
            if l < n_layers - 1:
                acc = _tanh(acc)
            dst[i] = acc
        off = boff + nout
        tmp = src
        src = dst
        dst = tmp
    return src


@njit(cache=True)
def _narx_run(
    U,
    Y,
    u_hist,
    y_hist,
    yhat_hist,
    count,
    parallel,
    free_from,
    max_lag,
    in_lags,
    out_lags,
    sizes,
    W,
    xoff,
    xgain,
    yoff,
    ygain,
    out,
):
    """Main body of the NARX evaluator (``ModelBank.estimates`` and streamers).

    Parameters (all arrays C-contiguous float64 unless stated)
    ----------
    U : (T, S, n_u) inputs at each step; Y : (T, S, n_y) measured outputs.
    u_hist : (S, Lu, n_u) past inputs, index 0 = previous step (updated).
    y_hist : (S, Ly, n_y) past measured outputs (updated).
    yhat_hist : (S, M, Ly, n_y) past outputs seen by each model (updated):
        own estimates in parallel mode once free-running, else measured.
    count : int64 (1,) samples seen so far (updated).
    parallel : bool; free_from : int64, first sample index to estimate.
    max_lag : int64; in_lags, out_lags : int64 lag lists.
    sizes : int64 (L+1,) layer widths (common to the M models).
    W : (M, n_weights); xoff, xgain : (M, d); yoff, ygain : (M, n_y).
    out : (T, S, M, n_y) estimates, NaN where not computed.
    """
    T = U.shape[0]
    S = U.shape[1]
    n_u = U.shape[2]
    n_y = Y.shape[2]
    M = W.shape[0]
    Lu = u_hist.shape[1]
    Ly = y_hist.shape[1]
    n_layers = sizes.shape[0] - 1
    width = 0
    for l in range(sizes.shape[0]):
        if sizes[l] > width:
            width = sizes[l]
    a = np.empty(width)
    b = np.empty(width)
    n_in = in_lags.shape[0]
    n_out = out_lags.shape[0]
    for t in range(T):
        c = count[0]
        active = c >= max_lag and c >= free_from
        for s in range(S):
            for m in range(M):
                if active:
                    k = 0
                    for i in range(n_in):
                        lag = in_lags[i]
                        for q in range(n_u):
                            if lag == 0:
                                v = U[t, s, q]
                            else:
                                v = u_hist[s, lag - 1, q]
                            a[k] = (v - xoff[m, k]) * xgain[m, k] + _YMIN
                            k += 1
                    for i in range(n_out):
                        lag = out_lags[i]
                        for q in range(n_y):
                            if parallel:
                                v = yhat_hist[s, m, lag - 1, q]
                            else:
                                v = y_hist[s, lag - 1, q]
                            a[k] = (v - xoff[m, k]) * xgain[m, k] + _YMIN
                            k += 1
                    res = _mlp_eval_one(W, m, sizes, a, b, n_layers)
                    for q in range(n_y):
                        out[t, s, m, q] = (res[q] - _YMIN) / ygain[m, q] + yoff[m, q]
                else:
                    for q in range(n_y):
                        out[t, s, m, q] = np.nan
                # history of the outputs this model sees
                for j in range(Ly - 1, 0, -1):
                    for q in range(n_y):
                        yhat_hist[s, m, j, q] = yhat_hist[s, m, j - 1, q]
                if Ly > 0:
                    for q in range(n_y):
                        if parallel and active:
                            yhat_hist[s, m, 0, q] = out[t, s, m, q]
                        else:
                            yhat_hist[s, m, 0, q] = Y[t, s, q]
            for j in range(Lu - 1, 0, -1):
                for q in range(n_u):
                    u_hist[s, j, q] = u_hist[s, j - 1, q]
            if Lu > 0:
                for q in range(n_u):
                    u_hist[s, 0, q] = U[t, s, q]
            for j in range(Ly - 1, 0, -1):
                for q in range(n_y):
                    y_hist[s, j, q] = y_hist[s, j - 1, q]
            if Ly > 0:
                for q in range(n_y):
                    y_hist[s, 0, q] = Y[t, s, q]
        count[0] = c + 1


@njit(cache=True)
def _mlp_jacobian_backward(A, w, sizes, J):
    """Main body of ``mlp_jacobian``: back-propagation into the Jacobian rows.

    A : (n, sum(sizes[:-1])) activations ``a_0 .. a_{L-1}`` side by side (inputs
    first); w : (n_weights,); sizes : int64 (L+1,); J : (n * K, n_weights) out,
    rows in the order of ``Y.ravel()``, columns in the flat weight layout.
    """
    n = A.shape[0]
    n_layers = sizes.shape[0] - 1
    K = sizes[n_layers]
    width = 0
    for l in range(sizes.shape[0]):
        if sizes[l] > width:
            width = sizes[l]
    offs = np.empty(n_layers + 1, dtype=np.int64)
    aoffs = np.empty(n_layers + 1, dtype=np.int64)
    offs[0] = 0
    aoffs[0] = 0
    for l in range(n_layers):
        offs[l + 1] = offs[l] + sizes[l] * sizes[l + 1] + sizes[l + 1]
        aoffs[l + 1] = aoffs[l] + sizes[l]
    delta = np.empty(width)
    delta_prev = np.empty(width)
    for s in range(n):
        for k in range(K):
            row = s * K + k
            for i in range(K):
                delta[i] = 0.0
            delta[k] = 1.0
            for l in range(n_layers - 1, -1, -1):
                nin = sizes[l]
                nout = sizes[l + 1]
                off = offs[l]
                ao = aoffs[l]
                boff = off + nin * nout
                for i in range(nout):
                    d = delta[i]
                    for j in range(nin):
                        J[row, off + i * nin + j] = d * A[s, ao + j]
                    J[row, boff + i] = d
                if l > 0:
                    for j in range(nin):
                        acc = 0.0
                        for i in range(nout):
                            acc += delta[i] * w[off + i * nin + j]
                        a = A[s, ao + j]
                        delta_prev[j] = acc * (1.0 - a * a)
                    for j in range(nin):
                        delta[j] = delta_prev[j]
