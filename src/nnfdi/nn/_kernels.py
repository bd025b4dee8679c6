"""Numba kernels of ``nnfdi.nn`` (no validation, no I/O; callers allocate ``out``)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["_mlp_jacobian_backward", "_tanh"]


@njit(cache=True, inline="always")
def _tanh(x):
    """tanh through one exp: about twice as fast as libm's (the LM trainer's forward pass).

    Absolute error below 4e-16 (the cancellation near 0 is absolute, not
    relative), far under the models' own errors.
    """
    if x > 20.0:
        return 1.0
    if x < -20.0:
        return -1.0
    return 1.0 - 2.0 / (math.exp(2.0 * x) + 1.0)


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
