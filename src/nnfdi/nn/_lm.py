"""Levenberg-Marquardt training with the semantics of MATLAB's ``trainlm``."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import lapack

from ._lm_kernels import BLOCK, _lm_normal_equations, _lm_sse
from ._mlp import mlp_n_weights

__all__ = ["LM_DEFAULTS", "STOP_MESSAGES", "LMResult", "TrainingRecord", "train_lm"]

#: Default training parameters (MATLAB ``trainlm``).
LM_DEFAULTS = {
    "epochs": 1000,
    "goal": 0.0,
    "max_fail": 6,
    "min_grad": 1e-7,
    "mu": 0.001,
    "mu_dec": 0.1,
    "mu_inc": 10.0,
    "mu_max": 1e10,
}

#: Stop reason codes and the corresponding MATLAB ``tr.stop`` messages.
STOP_MESSAGES = {
    "goal": "Performance goal met.",
    "epochs": "Maximum epoch reached.",
    "min_grad": "Minimum gradient reached.",
    "mu_max": "Maximum MU reached.",
    "max_fail": "Validation stop.",
}

_RECORD_FIELDS = ("epoch", "perf", "vperf", "mu", "gradient", "val_fail")


@dataclass
class TrainingRecord:
    """Per-epoch training record of ``train_lm``.

    Attributes
    ----------
    epoch : ndarray of int, shape (n_rows,)
        Epoch number, 0 for the initial network.
    perf : ndarray of shape (n_rows,)
        Training MSE (scaled target space) at the start of the epoch.
    vperf : ndarray of shape (n_rows,)
        Validation MSE (NaN without validation data).
    mu : ndarray of shape (n_rows,)
        Damping parameter at the start of the epoch.
    gradient : ndarray of shape (n_rows,)
        ``||J^T e||_2`` at the start of the epoch.
    val_fail : ndarray of int, shape (n_rows,)
        Validation failure counter at the start of the epoch.
    """

    epoch: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    perf: np.ndarray = field(default_factory=lambda: np.zeros(0))
    vperf: np.ndarray = field(default_factory=lambda: np.zeros(0))
    mu: np.ndarray = field(default_factory=lambda: np.zeros(0))
    gradient: np.ndarray = field(default_factory=lambda: np.zeros(0))
    val_fail: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def __len__(self):
        return int(self.epoch.shape[0])

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Record as a dict of 1-D arrays (keys ``epoch, perf, vperf, mu, gradient, val_fail``)."""
        return {k: np.asarray(getattr(self, k)) for k in _RECORD_FIELDS}

    @classmethod
    def from_arrays(cls, arrays) -> TrainingRecord:
        """Inverse of ``to_arrays``."""
        return cls(
            epoch=np.asarray(arrays["epoch"], dtype=np.int64),
            perf=np.asarray(arrays["perf"], dtype=np.float64),
            vperf=np.asarray(arrays["vperf"], dtype=np.float64),
            mu=np.asarray(arrays["mu"], dtype=np.float64),
            gradient=np.asarray(arrays["gradient"], dtype=np.float64),
            val_fail=np.asarray(arrays["val_fail"], dtype=np.int64),
        )

    def to_pandas(self):
        """Record as a pandas DataFrame with one row per epoch."""
        import pandas as pd

        return pd.DataFrame(self.to_arrays())


@dataclass
class LMResult:
    """Result of ``train_lm``.

    Attributes
    ----------
    weights : ndarray of shape (n_weights,)
        Weights of the best network (best validation MSE; best training MSE
        without validation data).
    best_epoch : int
        Epoch at which the returned network was reached.
    perf : float
        Training MSE of the returned network.
    vperf : float
        Validation MSE of the returned network (NaN without validation data).
    stop_reason : str
        One of the keys of ``STOP_MESSAGES``.
    n_epochs : int
        Number of the epoch at which training stopped (LM iterations done).
    record : TrainingRecord
        Per-epoch record.
    """

    weights: np.ndarray
    best_epoch: int
    perf: float
    vperf: float
    stop_reason: str
    n_epochs: int
    record: TrainingRecord


def _mse(w, X, T, sizes):
    """MSE of the MLP ``w`` on C-contiguous float64 ``X``, ``T`` (2-D)."""
    if T.size == 0:
        return float("nan")
    return _lm_sse(w, X, T, np.asarray(sizes, dtype=np.int64), BLOCK) / T.size


def _solve_damped(JJ, JE, mu):
    """Solve ``(JJ + mu I) dx = JE`` by Cholesky; ``None`` if ill-conditioned.

    The step is rejected (``None``) when the factorisation fails or the LAPACK
    reciprocal condition estimate is below machine epsilon, which is when
    MATLAB's backslash warns that the matrix is close to singular.
    """
    A = JJ.copy()
    A[np.diag_indices_from(A)] += mu
    anorm = float(np.max(np.sum(np.abs(A), axis=0)))
    if not np.isfinite(anorm):
        return None
    c, info = lapack.dpotrf(A, lower=0, clean=1, overwrite_a=1)
    if info != 0:
        return None
    rcond, info = lapack.dpocon(c, anorm)
    if info != 0 or not rcond >= np.finfo(np.float64).eps:
        return None
    dx, info = lapack.dpotrs(c, JE, lower=0)
    if info != 0 or not np.all(np.isfinite(dx)):
        return None
    return dx


def _blas_limit(n_threads):
    """Context limiting BLAS threads (no-op without threadpoolctl or when None)."""
    if n_threads is None:
        return contextlib.nullcontext()
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl ships with scikit-learn
        return contextlib.nullcontext()
    return threadpool_limits(limits=int(n_threads), user_api="blas")


def train_lm(
    sizes,
    w0,
    X,
    T,
    X_val=None,
    T_val=None,
    *,
    epochs=1000,
    goal=0.0,
    max_fail=6,
    min_grad=1e-7,
    mu=0.001,
    mu_dec=0.1,
    mu_inc=10.0,
    mu_max=1e10,
    callback=None,
    blas_threads=1,
) -> LMResult:
    """Train an MLP by Levenberg-Marquardt with early stopping (``trainlm``).

    Parameters
    ----------
    sizes : sequence of int
        Layer widths ``(n_inputs, h_1, ..., n_outputs)``.
    w0 : ndarray of shape (n_weights,)
        Initial weights (not modified).
    X : ndarray of shape (n_samples, n_inputs)
        Training inputs (scaled).
    T : ndarray of shape (n_samples, n_outputs)
        Training targets (scaled).
    X_val, T_val : ndarray or None
        Validation inputs and targets; both or neither.
    epochs, goal, max_fail, min_grad, mu, mu_dec, mu_inc, mu_max
        ``trainlm`` parameters, defaults as in MATLAB (``LM_DEFAULTS``).
    callback : callable or None
        Called as ``callback(epoch, perf, vperf, mu, gradient, val_fail)`` at the
        start of each epoch.
    blas_threads : int or None, default 1
        BLAS threads used during training (through ``threadpoolctl`` when it is
        installed); None leaves the setting alone. One thread is the default
        because multi-threaded OpenBLAS on these small matrices is slow on a
        loaded machine, and it makes results independent of the thread count.

    Returns
    -------
    LMResult

    Notes
    -----
    Performance is the MSE over all samples and outputs,
    ``perf = mean((T - Y)**2)``. Each epoch, with ``e = T - Y`` flattened and
    ``J = dY/dw`` (full batch), ``JE = J^T e`` and ``JJ = J^T J`` (sums) and
    ``gradient = ||JE||_2``. The stop checks, in order, at the start of each
    epoch are: ``perf <= goal``, ``epoch == epochs``, ``gradient <= min_grad``,
    ``mu >= mu_max``, ``val_fail >= max_fail``. The step loop solves
    ``(JJ + mu I) dx = JE`` (Cholesky), and accepts ``w + dx`` only if its MSE is
    strictly below ``perf`` and the solve was well conditioned, then
    ``mu = max(mu * mu_dec, 1e-20)``; otherwise ``mu *= mu_inc``; it repeats
    while ``mu <= mu_max``. ``mu`` carries over between epochs. After an
    accepted step the validation MSE is computed: strictly better than the best
    stores the network and resets ``val_fail``; strictly worse increments
    ``val_fail``; equal leaves it unchanged. Without validation data the best
    network is the one with the lowest training MSE. Every stop returns the
    best network.

    References
    ----------
    M. T. Hagan, M. B. Menhaj, "Training feedforward networks with the
    Marquardt algorithm", IEEE Trans. Neural Networks 5(6), 1994.
    """
    sizes = tuple(int(s) for s in sizes)
    X = np.ascontiguousarray(X, dtype=np.float64)
    T = np.ascontiguousarray(T, dtype=np.float64)
    if T.ndim == 1:
        T = T[:, None]
    nw = mlp_n_weights(sizes)
    w = np.array(w0, dtype=np.float64, copy=True)
    if w.shape != (nw,):
        raise ValueError(f"w0 must have shape ({nw},), got {w.shape}")
    if X.ndim != 2 or X.shape[1] != sizes[0] or T.shape != (X.shape[0], sizes[-1]):
        raise ValueError(f"X {X.shape} and T {T.shape} do not match sizes {sizes}")
    has_val = X_val is not None
    if has_val != (T_val is not None):
        raise ValueError("give both X_val and T_val, or neither")
    if has_val:
        X_val = np.ascontiguousarray(X_val, dtype=np.float64)
        T_val = np.ascontiguousarray(T_val, dtype=np.float64)
        if T_val.ndim == 1:
            T_val = T_val[:, None]
        if X_val.shape[0] == 0:
            has_val = False

    with _blas_limit(blas_threads):
        return _train_lm(
            sizes,
            w,
            X,
            T,
            X_val,
            T_val,
            has_val,
            epochs,
            goal,
            max_fail,
            min_grad,
            float(mu),
            mu_dec,
            mu_inc,
            mu_max,
            callback,
        )


def _train_lm(
    sizes,
    w,
    X,
    T,
    X_val,
    T_val,
    has_val,
    epochs,
    goal,
    max_fail,
    min_grad,
    mu,
    mu_dec,
    mu_inc,
    mu_max,
    callback,
):
    """Main body of ``train_lm``."""

    sizes_arr = np.asarray(sizes, dtype=np.int64)
    nw = w.shape[0]
    # J^T J and J^T e straight from the samples (J is never formed); the
    # buffers are reused because each epoch's matrices replace the previous.
    JJ_buf = np.empty((nw, nw))
    JE_buf = np.empty(nw)

    def evaluate(wv):
        sse = _lm_normal_equations(wv, X, T, sizes_arr, JJ_buf, JE_buf, BLOCK)
        perf_ = sse / T.size if T.size else float("nan")
        return perf_, JE_buf, JJ_buf, float(np.sqrt(JE_buf @ JE_buf))

    perf, JE, JJ, gradient = evaluate(w)
    vperf = _mse(w, X_val, T_val, sizes) if has_val else np.nan
    best_w = w.copy()
    best_perf, best_vperf, best_epoch = perf, vperf, 0
    val_fail = 0

    rec = {k: [] for k in _RECORD_FIELDS}
    stop = None
    epoch = 0
    for epoch in range(int(epochs) + 1):
        for k, v in zip(_RECORD_FIELDS, (epoch, perf, vperf, mu, gradient, val_fail), strict=True):
            rec[k].append(v)
        if callback is not None:
            callback(epoch, perf, vperf, mu, gradient, val_fail)
        if perf <= goal:
            stop = "goal"
        elif epoch == epochs:
            stop = "epochs"
        elif gradient <= min_grad:
            stop = "min_grad"
        elif mu >= mu_max:
            stop = "mu_max"
        elif val_fail >= max_fail:
            stop = "max_fail"
        if stop is not None:
            break

        accepted = False
        while mu <= mu_max:
            dx = _solve_damped(JJ, JE, mu)
            if dx is not None:
                w2 = w + dx
                perf2 = _mse(w2, X, T, sizes)
                if perf2 < perf:
                    w = w2
                    mu = max(mu * mu_dec, 1e-20)
                    accepted = True
                    break
            mu = mu * mu_inc
        if not accepted:
            continue

        perf, JE, JJ, gradient = evaluate(w)
        if has_val:
            vperf = _mse(w, X_val, T_val, sizes)
            if vperf < best_vperf:
                best_w, best_perf, best_vperf, best_epoch = w.copy(), perf, vperf, epoch + 1
                val_fail = 0
            elif vperf > best_vperf:
                val_fail += 1
        elif perf < best_perf:
            best_w, best_perf, best_epoch = w.copy(), perf, epoch + 1

    record = TrainingRecord(
        epoch=np.asarray(rec["epoch"], dtype=np.int64),
        perf=np.asarray(rec["perf"], dtype=np.float64),
        vperf=np.asarray(rec["vperf"], dtype=np.float64),
        mu=np.asarray(rec["mu"], dtype=np.float64),
        gradient=np.asarray(rec["gradient"], dtype=np.float64),
        val_fail=np.asarray(rec["val_fail"], dtype=np.int64),
    )
    return LMResult(
        weights=best_w,
        best_epoch=int(best_epoch),
        perf=float(best_perf),
        vperf=float(best_vperf),
        stop_reason=stop,
        n_epochs=int(epoch),
        record=record,
    )
