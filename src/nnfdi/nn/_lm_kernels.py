"""Numba kernels of the Levenberg-Marquardt trainer (no validation; callers allocate outputs).

The flat weight layout is the one of ``_mlp`` (per layer: ``W_l`` row-major,
then ``b_l``). ``sizes`` is an int64 array ``(n_inputs, h_1, ..., n_outputs)``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._kernels import _tanh

__all__ = ["BLOCK", "_lm_normal_equations", "_lm_sse"]

#: Samples per block of the kernels below. Every caller passes it (no default argument):
#: numba compiles a kernel once for each way its arguments are given.
BLOCK = 256


@njit(cache=True)
def _layout(sizes):
    """Offsets of the layers in the weight vector, activation rows and unit rows.

    Returns ``offs`` (layer ``l`` weights start at ``offs[l]``, ``offs[L]`` is
    the number of weights), ``abase`` (inputs of layer ``l`` followed by a row
    of ones at rows ``abase[l] .. abase[l] + sizes[l]`` of the activation
    block) and ``ubase`` (units of layer ``l`` at rows ``ubase[l] ..`` of one
    output's derivative block; ``ubase[L]`` is the number of units).
    """
    n_layers = sizes.shape[0] - 1
    offs = np.empty(n_layers + 1, dtype=np.int64)
    abase = np.empty(n_layers + 1, dtype=np.int64)
    ubase = np.empty(n_layers + 1, dtype=np.int64)
    offs[0] = 0
    abase[0] = 0
    ubase[0] = 0
    for l in range(n_layers):
        offs[l + 1] = offs[l] + sizes[l] * sizes[l + 1] + sizes[l + 1]
        abase[l + 1] = abase[l] + sizes[l] + 1
        ubase[l + 1] = ubase[l] + sizes[l + 1]
    return offs, abase, ubase


@njit(cache=True, inline="always")
def _forward_block(w, X, start, nb, sizes, offs, abase, At, Yt):
    """Forward pass of samples ``start .. start + nb``, feature-major.

    Fills ``At`` (each layer's inputs and a row of ones, samples along the
    rows so that the loops over samples vectorise) and ``Yt`` (outputs,
    ``(K, block)``). Shared by ``_lm_sse`` and ``_lm_normal_equations`` so
    that the MSE of a weight vector is bitwise the same whichever computed it
    (trainlm's strict ``perf2 < perf`` compares the two).
    """
    n_layers = sizes.shape[0] - 1
    s0 = sizes[0]
    for sb in range(nb):
        for j in range(s0):
            At[j, sb] = X[start + sb, j]
        At[s0, sb] = 1.0
    for l in range(n_layers):
        nin = sizes[l]
        nout = sizes[l + 1]
        off = offs[l]
        boff = off + nin * nout
        src = abase[l]
        last = l == n_layers - 1
        for i in range(nout):
            z = Yt[i] if last else At[abase[l + 1] + i]
            b = w[boff + i]
            for sb in range(nb):
                z[sb] = b
            for j in range(nin):
                wij = w[off + i * nin + j]
                a = At[src + j]
                for sb in range(nb):
                    z[sb] += wij * a[sb]
            if not last:
                for sb in range(nb):
                    z[sb] = _tanh(z[sb])
        if not last:
            ones = At[abase[l + 1] + nout]
            for sb in range(nb):
                ones[sb] = 1.0


@njit(cache=True, inline="always")
def _sse_block(T, start, nb, K, Yt, Et):
    """Errors ``Et = T - Y`` of a block and their sum of squares (sample order)."""
    sse = 0.0
    for sb in range(nb):
        for k in range(K):
            e = T[start + sb, k] - Yt[k, sb]
            Et[k, sb] = e
            sse += e * e
    return sse


@njit(cache=True)
def _lm_sse(w, X, T, sizes, block):
    """Sum of squared errors ``sum((T - Y)**2)`` of the MLP ``w`` on ``X``.

    Parameters
    ----------
    w : ndarray of shape (n_weights,)
        Flat weight vector.
    X : ndarray of shape (n_samples, sizes[0])
        Inputs, C-contiguous.
    T : ndarray of shape (n_samples, sizes[-1])
        Targets, C-contiguous.
    sizes : ndarray of int64
        Layer widths.
    block : int
        Samples per block (must equal the one of ``_lm_normal_equations`` for
        bitwise equal results; the trainer gives both ``BLOCK``).

    Returns
    -------
    float
        The sum of squared errors (the caller divides by ``T.size``).
    """
    offs, abase, ubase = _layout(sizes)
    n_layers = sizes.shape[0] - 1
    K = sizes[n_layers]
    At = np.empty((abase[n_layers], block))
    Yt = np.empty((K, block))
    Et = np.empty((K, block))
    sse = 0.0
    n = X.shape[0]
    for start in range(0, n, block):
        nb = min(block, n - start)
        _forward_block(w, X, start, nb, sizes, offs, abase, At, Yt)
        sse += _sse_block(T, start, nb, K, Yt, Et)
    return sse


@njit(cache=True, inline="always")
def _backward_block(w, nb, sizes, offs, abase, ubase, At, Dk, k):
    """Derivatives of output ``k`` w.r.t. every unit's pre-activation, for a block.

    ``Dk`` rows ``ubase[l] ..`` hold layer ``l``'s units; back-propagation of
    the unit vector ``e_k`` through the transposed weights and ``1 - a**2``.
    """
    n_layers = sizes.shape[0] - 1
    top = ubase[n_layers - 1]
    for i in range(sizes[n_layers]):
        v = 1.0 if i == k else 0.0
        for sb in range(nb):
            Dk[top + i, sb] = v
    for l in range(n_layers - 1, 0, -1):
        nin = sizes[l]
        nout = sizes[l + 1]
        off = offs[l]
        for j in range(nin):
            d = Dk[ubase[l - 1] + j]
            for sb in range(nb):
                d[sb] = 0.0
            for i in range(nout):
                wij = w[off + i * nin + j]
                if wij != 0.0:
                    di = Dk[ubase[l] + i]
                    for sb in range(nb):
                        d[sb] += wij * di[sb]
            a = At[abase[l] + j]
            for sb in range(nb):
                d[sb] *= 1.0 - a[sb] * a[sb]


@njit(cache=True, fastmath={"reassoc", "contract", "nsz"})
def _dots_nt(L, nl, R, nr, nb, out):
    """``out[j, j2] += sum_sb L[j, sb] * R[j2, sb]`` for ``j < nl``, ``j2 < nr``.

    Tiles of 2 x 4 dot products share their loads (6 loads per 8
    multiply-adds instead of 2 per 1); ``reassoc`` and ``nsz`` let LLVM
    vectorise the sums over the samples (only their order changes).
    """
    j = 0
    while j < nl:
        two = j + 1 < nl
        x1row = L[j + 1] if two else L[j]
        x0row = L[j]
        j2 = 0
        while j2 + 4 <= nr:
            y0 = R[j2]
            y1 = R[j2 + 1]
            y2 = R[j2 + 2]
            y3 = R[j2 + 3]
            c00 = c01 = c02 = c03 = 0.0
            c10 = c11 = c12 = c13 = 0.0
            for sb in range(nb):
                x0 = x0row[sb]
                x1 = x1row[sb]
                c00 += x0 * y0[sb]
                c01 += x0 * y1[sb]
                c02 += x0 * y2[sb]
                c03 += x0 * y3[sb]
                c10 += x1 * y0[sb]
                c11 += x1 * y1[sb]
                c12 += x1 * y2[sb]
                c13 += x1 * y3[sb]
            out[j, j2] += c00
            out[j, j2 + 1] += c01
            out[j, j2 + 2] += c02
            out[j, j2 + 3] += c03
            if two:
                out[j + 1, j2] += c10
                out[j + 1, j2 + 1] += c11
                out[j + 1, j2 + 2] += c12
                out[j + 1, j2 + 3] += c13
            j2 += 4
        while j2 < nr:
            y0 = R[j2]
            c00 = 0.0
            c10 = 0.0
            for sb in range(nb):
                c00 += x0row[sb] * y0[sb]
                c10 += x1row[sb] * y0[sb]
            out[j, j2] += c00
            if two:
                out[j + 1, j2] += c10
            j2 += 1
        j += 2


@njit(cache=True)
def _pair_sizes(sizes):
    """Rows of ``P`` and ``Q`` for each layer pair ``l <= m`` and offsets into ``M``.

    Pairs are enumerated ``(0, 0), (0, 1), ..., (1, 1), ...``; on a diagonal
    pair (``l == m``) only the unordered unit pairs ``i <= i'`` and input pairs
    ``j <= j'`` are kept, since ``P`` and ``Q`` are then symmetric.
    """
    n_layers = sizes.shape[0] - 1
    n_pairs = n_layers * (n_layers + 1) // 2
    npr = np.empty(n_pairs, dtype=np.int64)
    nqr = np.empty(n_pairs, dtype=np.int64)
    moff = np.empty(n_pairs + 1, dtype=np.int64)
    moff[0] = 0
    t = 0
    for l in range(n_layers):
        for m in range(l, n_layers):
            a = sizes[l + 1]
            b = sizes[l] + 1
            if m == l:
                npr[t] = a * (a + 1) // 2
                nqr[t] = b * (b + 1) // 2
            else:
                npr[t] = a * sizes[m + 1]
                nqr[t] = b * (sizes[m] + 1)
            moff[t + 1] = moff[t] + npr[t] * nqr[t]
            t += 1
    return npr, nqr, moff


@njit(cache=True, fastmath={"reassoc", "contract", "nsz"})
def _accumulate_block(M, JE, At, Dt, Et, nb, sizes, offs, abase, ubase, P, Q, G, R):
    """Add one block of samples to ``J^T e`` and to the pair sums ``M``.

    With ``a~_l`` the inputs of layer ``l`` followed by a 1 (bias) and
    ``d_l^k`` the derivative of output ``k`` with respect to the
    pre-activations of layer ``l``,
    ``JJ[(l,i,j), (m,i',j')] = sum_s P_s[i,i'] Q_s[j,j']`` with
    ``P_s = sum_k d_l^k[i] d_m^k[i']`` and ``Q_s = a~_l[j] a~_m[j']``. Summing
    over the outputs first makes one multiply-add per entry and sample instead
    of one per output, and on the diagonal pairs ``P`` and ``Q`` are symmetric:
    about 40 % of the work of ``J^T J`` on the materialised ``J``, which is
    never stored. ``M`` holds, for each layer pair, ``sum_s P_s Q_s^T``
    (``_pair_sizes``); ``_scatter_pairs`` turns it into ``JJ``. ``At``
    (activations), ``Dt`` (output ``k`` at rows ``k * n_units``) and ``Et``
    (errors) are feature-major with the samples contiguous.
    """
    n_layers = sizes.shape[0] - 1
    K = sizes[n_layers]
    n_units = ubase[n_layers]
    # J^T e = sum_s (sum_k e_k d^k) a~
    for u in range(n_units):
        for sb in range(nb):
            G[0, sb] = Et[0, sb] * Dt[u, sb]
        for k in range(1, K):
            for sb in range(nb):
                G[0, sb] += Et[k, sb] * Dt[k * n_units + u, sb]
        l = 0
        while ubase[l + 1] <= u:
            l += 1
        i = u - ubase[l]
        nin = sizes[l]
        for j in range(nin + 1):
            R[0, j] = 0.0
        _dots_nt(G, 1, At[abase[l] :], nin + 1, nb, R)
        for j in range(nin):
            JE[offs[l] + i * nin + j] += R[0, j]
        JE[offs[l] + nin * sizes[l + 1] + i] += R[0, nin]
    mo = 0
    for l in range(n_layers):
        for m in range(l, n_layers):
            n_p = 0
            for i in range(sizes[l + 1]):
                r1 = ubase[l] + i
                for i2 in range(i if m == l else 0, sizes[m + 1]):
                    r2 = ubase[m] + i2
                    for sb in range(nb):
                        P[n_p, sb] = Dt[r1, sb] * Dt[r2, sb]
                    for k in range(1, K):
                        for sb in range(nb):
                            P[n_p, sb] += Dt[k * n_units + r1, sb] * Dt[k * n_units + r2, sb]
                    n_p += 1
            n_q = 0
            for j in range(sizes[l] + 1):
                a1 = At[abase[l] + j]
                for j2 in range(j if m == l else 0, sizes[m] + 1):
                    a2 = At[abase[m] + j2]
                    for sb in range(nb):
                        Q[n_q, sb] = a1[sb] * a2[sb]
                    n_q += 1
            Mt = M[mo : mo + n_p * n_q].reshape((n_p, n_q))
            _dots_nt(P, n_p, Q, n_q, nb, Mt)
            mo += n_p * n_q


@njit(cache=True, inline="always")
def _column(off, nin, nout, i, j):
    """Weight index of unit ``i``'s input ``j`` in a layer at ``off`` (``j == nin``: bias)."""
    if j < nin:
        return off + i * nin + j
    return off + nin * nout + i


@njit(cache=True)
def _scatter_pairs(M, sizes, offs, JJ):
    """Full symmetric ``JJ`` from the pair sums ``M`` of ``_accumulate_block``."""
    n_layers = sizes.shape[0] - 1
    nw = offs[n_layers]
    for c in range(nw):
        for c2 in range(nw):
            JJ[c, c2] = 0.0
    mo = 0
    for l in range(n_layers):
        nin_l = sizes[l]
        nout_l = sizes[l + 1]
        for m in range(l, n_layers):
            nin_m = sizes[m]
            nout_m = sizes[m + 1]
            diag = m == l
            n_q = (nin_l + 1) * (nin_l + 2) // 2 if diag else (nin_l + 1) * (nin_m + 1)
            ip = 0
            for i in range(nout_l):
                for i2 in range(i if diag else 0, nout_m):
                    iq = 0
                    for j in range(nin_l + 1):
                        for j2 in range(j if diag else 0, nin_m + 1):
                            v = M[mo + ip * n_q + iq]
                            iq += 1
                            c1 = _column(offs[l], nin_l, nout_l, i, j)
                            c2 = _column(offs[m], nin_m, nout_m, i2, j2)
                            JJ[c1, c2] = v
                            JJ[c2, c1] = v
                            if diag and i2 != i and j2 != j:
                                # P[i,i'] Q[j',j] is the entry of (i, j') and (i', j)
                                c1 = _column(offs[l], nin_l, nout_l, i, j2)
                                c2 = _column(offs[m], nin_m, nout_m, i2, j)
                                JJ[c1, c2] = v
                                JJ[c2, c1] = v
                    ip += 1
            mo += (nout_l * (nout_l + 1) // 2 if diag else nout_l * nout_m) * n_q


@njit(cache=True)
def _lm_normal_equations(w, X, T, sizes, JJ, JE, block):
    """``J^T J``, ``J^T e`` and the SSE of the MLP without forming ``J``.

    Parameters
    ----------
    w, X, T, sizes
        As in ``_lm_sse``.
    JJ : ndarray of shape (n_weights, n_weights)
        Out: ``J^T J`` (full, symmetric), ``J = dY/dw`` with rows in the order
        of ``Y.ravel()``.
    JE : ndarray of shape (n_weights,)
        Out: ``J^T e`` with ``e = (T - Y).ravel()``.
    block : int
        Samples per block: the block's activations and derivatives stay in
        cache while they are folded into ``JJ`` and ``JE``.

    Returns
    -------
    float
        The sum of squared errors, bitwise equal to ``_lm_sse`` with the same
        ``block`` (same forward loop, same summation order).
    """
    offs, abase, ubase = _layout(sizes)
    n_layers = sizes.shape[0] - 1
    K = sizes[n_layers]
    nw = offs[n_layers]
    n_units = ubase[n_layers]
    width = 0
    for l in range(n_layers + 1):
        width = max(width, sizes[l] + 1)
    At = np.empty((abase[n_layers], block))
    Yt = np.empty((K, block))
    Et = np.empty((K, block))
    Dt = np.empty((K * n_units, block))
    npr, nqr, moff = _pair_sizes(sizes)
    P = np.empty((max(npr.max(), 1), block))
    Q = np.empty((nqr.max(), block))
    G = np.empty((1, block))
    R = np.empty((1, width))
    M = np.zeros(moff[-1])
    for c in range(nw):
        JE[c] = 0.0
    sse = 0.0
    n = X.shape[0]
    for start in range(0, n, block):
        nb = min(block, n - start)
        _forward_block(w, X, start, nb, sizes, offs, abase, At, Yt)
        sse += _sse_block(T, start, nb, K, Yt, Et)
        for k in range(K):
            _backward_block(w, nb, sizes, offs, abase, ubase, At, Dt[k * n_units :], k)
        _accumulate_block(M, JE, At, Dt, Et, nb, sizes, offs, abase, ubase, P, Q, G, R)
    _scatter_pairs(M, sizes, offs, JJ)
    return sse
