"""Slow reference implementations for the tests of ``nnfdi.nn``."""

from __future__ import annotations

import numpy as np

from nnfdi.nn import mlp_forward


def jacobian_fd(w, X, sizes, h=1e-6):
    """Central finite-difference Jacobian, rows in the order of ``Y.ravel()``."""
    w = np.asarray(w, dtype=np.float64)
    cols = []
    for j in range(w.size):
        d = np.zeros_like(w)
        d[j] = h
        cols.append(
            ((mlp_forward(w + d, X, sizes) - mlp_forward(w - d, X, sizes)) / (2 * h)).ravel()
        )
    return np.column_stack(cols)


def lm_reference(
    sizes, w0, X, T, jac, epochs, mu=1e-3, mu_dec=0.1, mu_inc=10.0, mu_max=1e10, min_grad=1e-7
):
    """Plain trainlm loop without validation (np.linalg.cholesky / solve).

    Returns the list of (perf, mu) at the start of each epoch and the final weights.
    """
    w = np.array(w0, dtype=np.float64)
    hist = []
    for epoch in range(epochs + 1):
        Y, J = jac(w, X, sizes)
        e = (T - Y).ravel()
        perf = float(np.mean(e**2))
        je = J.T @ e
        hist.append((perf, mu))
        if perf <= 0 or epoch == epochs or np.linalg.norm(je) <= min_grad or mu >= mu_max:
            break
        jj = J.T @ J
        while mu <= mu_max:
            A = jj + mu * np.eye(w.size)
            try:
                L = np.linalg.cholesky(A)
                ok = 1.0 / np.linalg.cond(A) >= np.finfo(float).eps
            except np.linalg.LinAlgError:
                ok = False
            if ok:
                dx = np.linalg.solve(L.T, np.linalg.solve(L, je))
                w2 = w + dx
                e2 = (T - mlp_forward(w2, X, sizes)).ravel()
                if float(np.mean(e2**2)) < perf:
                    w = w2
                    mu = max(mu * mu_dec, 1e-20)
                    break
            mu *= mu_inc
    return hist, w


def predicted_pressures_reference(coef, U):
    """One-step predictions of P1, P2 (columns 1, 2 of U), one sum per sample."""
    if coef is None:
        return None
    taps = coef.shape[1] - 1
    out = np.full((U.shape[0], 2), np.nan)
    for t in range(taps, U.shape[0]):
        for q in range(2):
            acc = coef[q, taps]
            for k in range(1, taps + 1):
                acc += coef[q, k - 1] * U[t - k, 1 + q]
            out[t, q] = acc
    return out


def narx_parallel_reference(model, record, start=None):
    """Free-run simulation of a NARXModel, one numpy predict per step."""
    from nnfdi.nn import INPUT_COLUMNS

    U = record[list(INPUT_COLUMNS)].to_numpy(float)
    Y = record[list(model.outputs_)].to_numpy(float)
    nb = model.n_feedback_
    L = model.max_lag_
    start = L if start is None else max(start, L)
    seen = Y.copy()  # outputs the model sees: measured before start, own estimates after
    est = np.full_like(Y, np.nan)
    predicted = predicted_pressures_reference(model.pressure_predictor_, U)
    for t in range(start, len(record)):
        phi = [U[t - lag] for lag in model.input_lags_] + [
            seen[t - lag, :nb] for lag in model.output_lags_
        ]
        if predicted is not None:
            phi += [predicted[t - lag] for lag in model.input_lags_]
        est[t] = model.predict_regressors(np.concatenate(phi)[None, :])[0]
        # the later networks see the model's own X(t) (predict_regressors' default)
        seen[t] = est[t]
    return est


def jacobian_numpy(w, X, sizes):
    """Back-propagation of the identity, vectorised with NumPy broadcasting."""
    from nnfdi.nn import mlp_layer_slices, mlp_n_weights, unpack_weights

    layers = unpack_weights(np.asarray(w, dtype=np.float64), sizes)
    acts = [np.asarray(X, dtype=np.float64)]
    for k, (W, b) in enumerate(layers):
        z = acts[-1] @ W.T + b
        acts.append(np.tanh(z) if k < len(layers) - 1 else z)
    n, K = acts[0].shape[0], sizes[-1]
    J = np.empty((n, K, mlp_n_weights(sizes)))
    slices = mlp_layer_slices(sizes)
    D = np.broadcast_to(np.eye(K), (n, K, K))
    for l in range(len(layers) - 1, -1, -1):
        sw, sb = slices[l]
        J[:, :, sw] = (D[:, :, :, None] * acts[l][:, None, None, :]).reshape(n, K, -1)
        J[:, :, sb] = D
        if l > 0:
            D = (D @ layers[l][0]) * (1.0 - acts[l] ** 2)[:, None, :]
    return acts[-1], J.reshape(n * K, -1)
