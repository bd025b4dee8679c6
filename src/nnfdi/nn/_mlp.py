"""Multilayer perceptron: flat weight layout, forward pass, Jacobian, initialisation.

The network has ``L = len(sizes) - 1`` layers. Layer ``l`` (``l = 1 .. L``) maps
``sizes[l-1]`` inputs to ``sizes[l]`` outputs; hidden layers use ``tanh``, the last
layer is linear.

Weight layout
-------------
All weights and biases live in one flat vector ``w`` of length
``sum((sizes[l-1] + 1) * sizes[l])``. For each layer in order, the vector holds

1. the weight matrix ``W_l`` of shape ``(sizes[l], sizes[l-1])`` in row-major (C)
   order, i.e. ``W_l[i, j]`` (from input ``j`` to unit ``i``) is at offset
   ``off_l + i * sizes[l-1] + j``;
2. the bias vector ``b_l`` of shape ``(sizes[l],)``.

Layer ``l`` computes ``a_l = phi_l(a_{l-1} @ W_l.T + b_l)`` for a batch of row
vectors ``a_{l-1}`` of shape ``(n_samples, sizes[l-1])``.
"""

from __future__ import annotations

import numpy as np

from ._kernels import _mlp_jacobian_backward

__all__ = [
    "mlp_forward",
    "mlp_jacobian",
    "mlp_layer_slices",
    "mlp_mean_weights",
    "mlp_n_weights",
    "nguyen_widrow",
    "unpack_weights",
]


def _check_sizes(sizes) -> tuple[int, ...]:
    sizes = tuple(int(s) for s in sizes)
    if len(sizes) < 2:
        raise ValueError(f"sizes must have at least 2 entries (inputs, outputs), got {sizes}")
    if any(s < 1 for s in sizes):
        raise ValueError(f"all layer sizes must be >= 1, got {sizes}")
    return sizes


def mlp_n_weights(sizes) -> int:
    """Number of weights and biases of an MLP.

    Parameters
    ----------
    sizes : sequence of int
        Layer widths ``(n_inputs, h_1, ..., h_k, n_outputs)``.

    Returns
    -------
    int
        ``sum((sizes[l-1] + 1) * sizes[l])``.
    """
    sizes = _check_sizes(sizes)
    return sum((sizes[i] + 1) * sizes[i + 1] for i in range(len(sizes) - 1))


def mlp_layer_slices(sizes) -> list[tuple[slice, slice]]:
    """Slices of the flat weight vector for each layer.

    Parameters
    ----------
    sizes : sequence of int
        Layer widths ``(n_inputs, h_1, ..., n_outputs)``.

    Returns
    -------
    list of (slice, slice)
        For each layer, the slice of ``W_l`` (row-major) and the slice of ``b_l``.
    """
    sizes = _check_sizes(sizes)
    out = []
    off = 0
    for i in range(len(sizes) - 1):
        nin, nout = sizes[i], sizes[i + 1]
        sw = slice(off, off + nin * nout)
        off += nin * nout
        sb = slice(off, off + nout)
        off += nout
        out.append((sw, sb))
    return out


def unpack_weights(w, sizes) -> list[tuple[np.ndarray, np.ndarray]]:
    """Views ``(W_l, b_l)`` of a flat weight vector.

    Parameters
    ----------
    w : ndarray of shape (n_weights,)
        Flat weight vector (layout in the module docstring).
    sizes : sequence of int
        Layer widths.

    Returns
    -------
    list of (ndarray of shape (sizes[l], sizes[l-1]), ndarray of shape (sizes[l],))
        Views into ``w`` (modifying them modifies ``w``).
    """
    sizes = _check_sizes(sizes)
    w = np.asarray(w)
    if w.ndim != 1 or w.shape[0] != mlp_n_weights(sizes):
        raise ValueError(
            f"weight vector must have shape ({mlp_n_weights(sizes)},) for sizes {sizes}, "
            f"got {w.shape}"
        )
    layers = []
    for i, (sw, sb) in enumerate(mlp_layer_slices(sizes)):
        layers.append((w[sw].reshape(sizes[i + 1], sizes[i]), w[sb]))
    return layers


def mlp_mean_weights(weights, sizes) -> tuple[np.ndarray, tuple[int, ...]]:
    """One MLP whose output is the mean of the outputs of several MLPs.

    The members' hidden units are put side by side: the first layer stacks
    their weight matrices, deeper hidden layers are block-diagonal (no
    connection between members) and the output layer averages. The merged
    network computes exactly what averaging the members does, so it trains,
    saves and runs in the bank's kernel like any other MLP.

    Parameters
    ----------
    weights : sequence of ndarray of shape (n_weights,)
        Flat weight vectors of the members, all of layer widths ``sizes``.
    sizes : sequence of int
        Layer widths ``(n_inputs, h_1, ..., h_k, n_outputs)`` of every member.

    Returns
    -------
    w : ndarray of shape (n_weights_merged,)
        Flat weights of the merged network.
    merged_sizes : tuple of int
        ``(n_inputs, K * h_1, ..., K * h_k, n_outputs)`` for ``K`` members.
    """
    sizes = _check_sizes(sizes)
    members = [unpack_weights(np.asarray(w, dtype=np.float64), sizes) for w in weights]
    if not members:
        raise ValueError("at least one network is needed")
    K = len(members)
    merged_sizes = (sizes[0], *(K * h for h in sizes[1:-1]), sizes[-1])
    w_out = np.zeros(mlp_n_weights(merged_sizes))
    merged = unpack_weights(w_out, merged_sizes)
    last = len(merged) - 1
    for k, layers in enumerate(members):
        for i, (W, b) in enumerate(layers):
            Wm, bm = merged[i]
            rows = slice(k * W.shape[0], (k + 1) * W.shape[0])
            cols = slice(k * W.shape[1], (k + 1) * W.shape[1])
            if i == 0 and i < last:
                Wm[rows, :] = W
                bm[rows] = b
            elif i < last:
                Wm[rows, cols] = W
                bm[rows] = b
            elif i == 0:  # no hidden layer: the mean of affine maps
                Wm += W / K
                bm += b / K
            else:
                Wm[:, cols] = W / K
                bm += b / K
    return w_out, merged_sizes


def _forward_all(w, X, sizes):
    layers = unpack_weights(w, sizes)
    acts = [X]
    a = X
    n_layers = len(layers)
    for k, (W, b) in enumerate(layers):
        z = a @ W.T
        z += b
        if k < n_layers - 1:
            np.tanh(z, out=z)
        acts.append(z)
        a = z
    return acts, layers


def mlp_forward(w, X, sizes) -> np.ndarray:
    """Forward pass of the MLP.

    Parameters
    ----------
    w : ndarray of shape (n_weights,)
        Flat weight vector.
    X : ndarray of shape (n_samples, sizes[0])
        Inputs (already scaled).
    sizes : sequence of int
        Layer widths.

    Returns
    -------
    ndarray of shape (n_samples, sizes[-1])
        Network outputs.
    """
    X = np.asarray(X, dtype=np.float64)
    acts, _ = _forward_all(w, X, sizes)
    return acts[-1]


def mlp_jacobian(w, X, sizes) -> tuple[np.ndarray, np.ndarray]:
    """Outputs and Jacobian of all outputs with respect to all weights.

    Parameters
    ----------
    w : ndarray of shape (n_weights,)
        Flat weight vector.
    X : ndarray of shape (n_samples, sizes[0])
        Inputs.
    sizes : sequence of int
        Layer widths.

    Returns
    -------
    Y : ndarray of shape (n_samples, n_outputs)
        Network outputs.
    J : ndarray of shape (n_samples * n_outputs, n_weights)
        ``J[s * n_outputs + k, j] = d Y[s, k] / d w[j]`` (rows in the order of
        ``Y.ravel()``).

    Notes
    -----
    Back-propagation of the identity through the layers, vectorised over
    samples and outputs: with ``D_L = I`` and
    ``D_{l-1} = (D_l @ W_l) * (1 - a_{l-1}**2)``, the derivative of output
    ``k`` of sample ``s`` with respect to ``W_l[i, j]`` is
    ``D_l[s, k, i] * a_{l-1}[s, j]`` and with respect to ``b_l[i]`` it is
    ``D_l[s, k, i]``. The forward pass is vectorised NumPy; the
    back-propagation into the rows of ``J`` is a compiled loop over samples
    (``_kernels._mlp_jacobian_backward``).
    """
    sizes = _check_sizes(sizes)
    X = np.ascontiguousarray(X, dtype=np.float64)
    w = np.ascontiguousarray(w, dtype=np.float64)
    acts, _ = _forward_all(w, X, sizes)
    n = X.shape[0]
    A = np.hstack(acts[:-1]) if len(acts) > 2 else acts[0]
    J = np.empty((n * sizes[-1], mlp_n_weights(sizes)))
    _mlp_jacobian_backward(np.ascontiguousarray(A), w, np.array(sizes, dtype=np.int64), J)
    return acts[-1], J


def nguyen_widrow(sizes, random_state=None) -> np.ndarray:
    """Nguyen-Widrow initial weights for a tanh MLP with inputs in [-1, 1].

    Parameters
    ----------
    sizes : sequence of int
        Layer widths ``(n_inputs, h_1, ..., n_outputs)``.
    random_state : int, numpy.random.Generator or None
        Seed of the random directions.

    Returns
    -------
    ndarray of shape (n_weights,)
        Flat weight vector.

    Notes
    -----
    As MATLAB's ``initnw`` for a layer of ``h`` tanh units with ``m`` inputs whose
    range is [-1, 1] (true after ``mapminmax`` and for the outputs of a tanh
    layer): the rows of ``W`` are random directions (uniform in [-1, 1], then
    normalised to unit length) scaled by ``0.7 * h**(1/m)``, and the biases are
    ``0.7 * h**(1/m) * linspace(-1, 1, h) * sign(W[:, 0])`` (zero when
    ``h == 1``), so that the active regions of the units tile the input range.
    The linear output layer gets uniform random weights and biases in [-1, 1],
    as ``initnw`` does for layers without a finite active range.

    References
    ----------
    D. Nguyen, B. Widrow, "Improving the learning speed of 2-layer neural
    networks by choosing initial values of the adaptive weights", IJCNN 1990.
    """
    sizes = _check_sizes(sizes)
    rng = np.random.default_rng(random_state)
    w = np.empty(mlp_n_weights(sizes))
    layers = unpack_weights(w, sizes)
    n_layers = len(layers)
    for k, (W, b) in enumerate(layers):
        h, m = W.shape
        if k < n_layers - 1:
            mag = 0.7 * h ** (1.0 / m)
            d = rng.uniform(-1.0, 1.0, size=(h, m))
            norm = np.sqrt(np.sum(d**2, axis=1, keepdims=True))
            norm[norm == 0.0] = 1.0
            W[...] = mag * d / norm
            if h == 1:
                b[...] = 0.0
            else:
                sgn = np.sign(W[:, 0])
                sgn[sgn == 0.0] = 1.0
                b[...] = mag * np.linspace(-1.0, 1.0, h) * sgn
        else:
            W[...] = rng.uniform(-1.0, 1.0, size=(h, m))
            b[...] = rng.uniform(-1.0, 1.0, size=h)
    return w
