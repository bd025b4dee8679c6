"""Scikit-learn style MLP regressor trained by Levenberg-Marquardt."""

from __future__ import annotations

import numbers

import numpy as np

from ._lm import LM_DEFAULTS, TrainingRecord, train_lm
from ._mlp import mlp_forward, mlp_mean_weights, mlp_n_weights, nguyen_widrow, unpack_weights
from ._scaling import MapMinMax

__all__ = ["MLPRegressorLM", "NotFittedError", "check_params", "fix_input", "mean_network"]


class NotFittedError(RuntimeError, AttributeError):
    """Raised when a model is used before ``fit``."""


def _is_int(v):
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _is_real(v):
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _check_hidden(v):
    if isinstance(v, (str, bytes)):
        return False
    try:
        t = tuple(v)
    except TypeError:
        return False
    return len(t) >= 1 and all(_is_int(h) and h >= 1 for h in t)


_LM_CONSTRAINTS = {
    "epochs": (_is_int, 0, None, "an int >= 0"),
    "goal": (_is_real, 0.0, None, "a real >= 0"),
    "max_fail": (_is_int, 1, None, "an int >= 1"),
    "min_grad": (_is_real, 0.0, None, "a real >= 0"),
    "mu": (_is_real, 0.0, None, "a real > 0"),
    "mu_dec": (_is_real, 0.0, 1.0, "a real in (0, 1)"),
    "mu_inc": (_is_real, 1.0, None, "a real > 1"),
    "mu_max": (_is_real, 0.0, None, "a real > 0"),
}
_STRICT = {"mu", "mu_dec", "mu_inc", "mu_max"}


def check_params(params, constraints):
    """Validate parameters against a constraint table.

    Parameters
    ----------
    params : dict
        Parameter values by name.
    constraints : dict
        ``name -> (predicate, low, high, description)``; ``low``/``high`` may be
        None. Bounds are inclusive except for the names in ``_STRICT``.

    Raises
    ------
    ValueError
        Naming the parameter, the allowed range and the value given.
    """
    for name, (pred, lo, hi, desc) in constraints.items():
        if name not in params:
            continue
        v = params[name]
        ok = pred(v)
        if ok and lo is not None:
            ok = v > lo if name in _STRICT else v >= lo
        if ok and hi is not None:
            ok = v < hi if name in _STRICT else v <= hi
        if not ok:
            raise ValueError(f"parameter {name!r} must be {desc}, got {v!r}")


def _check_random_state(v):
    return v is None or _is_int(v) or isinstance(v, np.random.Generator)


class ParamsMixin:
    """``get_params`` / ``set_params`` over the names in ``_PARAM_NAMES`` (scikit-learn style)."""

    _PARAM_NAMES: tuple[str, ...] = ()

    def get_params(self, deep=True):
        """Constructor parameters as a dict."""
        return {k: getattr(self, k) for k in self._PARAM_NAMES}

    def set_params(self, **params):
        """Set constructor parameters; returns self."""
        for k, v in params.items():
            if k not in self._PARAM_NAMES:
                raise ValueError(f"unknown parameter {k!r}")
            setattr(self, k, v)
        return self


class MLPRegressorLM(ParamsMixin):
    """Multilayer perceptron regressor trained by Levenberg-Marquardt.

    tanh hidden layers, linear output layer, MATLAB ``mapminmax`` scaling of
    inputs and targets to [-1, 1], Nguyen-Widrow initialisation and
    ``trainlm`` training with early stopping on optional validation data.

    Parameters
    ----------
    hidden_layer_sizes : tuple of int, default (6, 3)
        Widths of the hidden layers.
    epochs : int, default 1000
        Maximum number of LM epochs.
    goal : float, default 0.0
        Performance goal (scaled-target MSE).
    max_fail : int, default 6
        Validation failures allowed before stopping.
    min_grad : float, default 1e-7
        Minimum gradient norm ``||J^T e||``.
    mu, mu_dec, mu_inc, mu_max : float, default 1e-3, 0.1, 10, 1e10
        Marquardt damping: initial value, decrease and increase factors, maximum.
    init_weights : ndarray of shape (n_weights,) or None, default None
        Initial weights in scaled space (flat layout of ``nnfdi.nn``), used
        instead of Nguyen-Widrow initialisation (warm start, e.g. in pruning).
    random_state : int, numpy.random.Generator or None, default 0
        Seed of the Nguyen-Widrow initialisation.

    Attributes
    ----------
    layer_sizes_ : tuple of int
        ``(n_inputs_used, *hidden_layer_sizes, n_outputs)``.
    weights_ : ndarray of shape (n_weights,)
        Flat weights of the returned (best-validation) network, scaled space.
    input_mask_ : ndarray of bool, shape (n_features_in_,)
        Input columns used; constant training columns are removed, as MATLAB's
        ``removeconstantrows`` does.
    x_scaler_ : MapMinMax
        Scaling of the used input columns.
    y_scaler_ : MapMinMax
        Scaling of the targets (a constant target passes through unchanged).
    n_features_in_ : int
        Number of input columns given to ``fit``.
    n_outputs_ : int
        Number of targets.
    record_ : TrainingRecord
        Per-epoch training record.
    stop_reason_ : str
        Why training stopped (key of ``nnfdi.nn.STOP_MESSAGES``).
    n_epochs_ : int
        Epoch at which training stopped.
    best_epoch_ : int
        Epoch of the returned network.
    train_mse_, val_mse_ : float
        Scaled-space MSE of the returned network on training and validation
        data (NaN without validation data).

    Notes
    -----
    Performance is the mean squared error over all samples and outputs in the
    scaled target space, as ``trainlm`` with ``mapminmax`` output processing.
    See ``nnfdi.nn.train_lm`` for the exact algorithm.
    """

    _parameter_constraints = dict(_LM_CONSTRAINTS)

    def __init__(
        self,
        hidden_layer_sizes=(6, 3),
        epochs=1000,
        goal=0.0,
        max_fail=6,
        min_grad=1e-7,
        mu=0.001,
        mu_dec=0.1,
        mu_inc=10.0,
        mu_max=1e10,
        init_weights=None,
        random_state=0,
    ):
        self.hidden_layer_sizes = hidden_layer_sizes
        self.epochs = epochs
        self.goal = goal
        self.max_fail = max_fail
        self.min_grad = min_grad
        self.mu = mu
        self.mu_dec = mu_dec
        self.mu_inc = mu_inc
        self.mu_max = mu_max
        self.init_weights = init_weights
        self.random_state = random_state

    _PARAM_NAMES = (
        "hidden_layer_sizes",
        "epochs",
        "goal",
        "max_fail",
        "min_grad",
        "mu",
        "mu_dec",
        "mu_inc",
        "mu_max",
        "init_weights",
        "random_state",
    )

    def _validate_params(self):
        check_params(self.get_params(), self._parameter_constraints)
        if not _check_hidden(self.hidden_layer_sizes):
            raise ValueError(
                "parameter 'hidden_layer_sizes' must be a non-empty sequence of ints >= 1, "
                f"got {self.hidden_layer_sizes!r}"
            )
        if not _check_random_state(self.random_state):
            raise ValueError(
                "parameter 'random_state' must be an int, a numpy Generator or None, "
                f"got {self.random_state!r}"
            )

    def lm_params(self) -> dict:
        """The ``trainlm`` parameters of this estimator as a dict."""
        return {k: getattr(self, k) for k in LM_DEFAULTS}

    def fit(self, X, y, X_val=None, y_val=None):
        """Train the network.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Training inputs.
        y : array-like of shape (n_samples,) or (n_samples, n_outputs)
            Training targets.
        X_val, y_val : array-like or None
            Validation data for early stopping; both or neither.

        Returns
        -------
        self : MLPRegressorLM
        """
        self._validate_params()
        X, y2, y_ndim = _check_xy(X, y, "X", "y")
        if (X_val is None) != (y_val is None):
            raise ValueError("give both X_val and y_val, or neither")
        x_scaler = MapMinMax().fit(X)
        mask = ~x_scaler.constant_
        if not mask.any():
            raise ValueError("all input columns of X are constant; nothing to learn from")
        x_scaler = MapMinMax().fit(X[:, mask])
        y_scaler = MapMinMax().fit(y2)
        Xs = x_scaler.transform(X[:, mask])
        Ts = y_scaler.transform(y2)
        Xv = Tv = None
        if X_val is not None:
            Xv_raw, yv2, _ = _check_xy(X_val, y_val, "X_val", "y_val")
            if Xv_raw.shape[1] != X.shape[1] or yv2.shape[1] != y2.shape[1]:
                raise ValueError("validation data must have the same columns as training data")
            Xv = x_scaler.transform(Xv_raw[:, mask])
            Tv = y_scaler.transform(yv2)
        sizes = (int(mask.sum()), *(int(h) for h in self.hidden_layer_sizes), y2.shape[1])
        nw = mlp_n_weights(sizes)
        if self.init_weights is not None:
            w0 = np.asarray(self.init_weights, dtype=np.float64)
            if w0.shape != (nw,):
                raise ValueError(
                    f"parameter 'init_weights' must have shape ({nw},) for layer sizes {sizes}, "
                    f"got {w0.shape}"
                )
        else:
            w0 = nguyen_widrow(sizes, self.random_state)
        res = train_lm(sizes, w0, Xs, Ts, Xv, Tv, **self.lm_params())
        return self._set_fitted(
            n_features_in=X.shape[1],
            n_outputs=y2.shape[1],
            y_ndim=y_ndim,
            input_mask=mask,
            x_scaler=x_scaler,
            y_scaler=y_scaler,
            layer_sizes=sizes,
            weights=res.weights,
            record=res.record,
            stop_reason=res.stop_reason,
            n_epochs=res.n_epochs,
            best_epoch=res.best_epoch,
            train_mse=res.perf,
            val_mse=res.vperf,
        )

    def _set_fitted(
        self,
        *,
        n_features_in,
        n_outputs,
        y_ndim,
        input_mask,
        x_scaler,
        y_scaler,
        layer_sizes,
        weights,
        record,
        stop_reason,
        n_epochs,
        best_epoch,
        train_mse,
        val_mse,
    ):
        """Set the whole fitted state (``fit``, ``from_dict`` and ``mean_network``)."""
        self.n_features_in_ = n_features_in
        self.n_outputs_ = n_outputs
        self._y_ndim = y_ndim
        self.input_mask_ = input_mask
        self.x_scaler_ = x_scaler
        self.y_scaler_ = y_scaler
        self.layer_sizes_ = layer_sizes
        self.weights_ = weights
        self.record_ = record
        self.stop_reason_ = stop_reason
        self.n_epochs_ = n_epochs
        self.best_epoch_ = best_epoch
        self.train_mse_ = train_mse
        self.val_mse_ = val_mse
        return self

    def _check_fitted(self):
        if not hasattr(self, "weights_"):
            raise NotFittedError(
                f"this {type(self).__name__} is not fitted yet; call fit before using it"
            )

    @property
    def n_weights_(self) -> int:
        """Number of weights and biases of the fitted network."""
        self._check_fitted()
        return mlp_n_weights(self.layer_sizes_)

    def predict_scaled(self, X):
        """Network outputs in the scaled target space.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features_in_)

        Returns
        -------
        ndarray of shape (n_samples, n_outputs_)
        """
        self._check_fitted()
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != self.n_features_in_:
            raise ValueError(f"X must have shape (n_samples, {self.n_features_in_}), got {X.shape}")
        Xs = self.x_scaler_.transform(X[:, self.input_mask_])
        return mlp_forward(self.weights_, Xs, self.layer_sizes_)

    def _scaled_mse(self, X, y):
        """Performance (scaled-target MSE, as ``train_mse_``) on data."""
        X, y2, _ = _check_xy(X, y, "X", "y")
        return float(np.mean((self.y_scaler_.transform(y2) - self.predict_scaled(X)) ** 2))

    def predict(self, X):
        """Predict targets in their original units.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features_in_)

        Returns
        -------
        ndarray of shape (n_samples,) or (n_samples, n_outputs_)
            1-D when ``fit`` was given 1-D ``y``.
        """
        self._check_fitted()
        Y = self.y_scaler_.inverse_transform(self.predict_scaled(X))
        return Y[:, 0] if self._y_ndim == 1 else Y

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict:
        """Plain-data form of the fitted model.

        Returns
        -------
        dict
            ``{"meta": <JSON-able dict>, "arrays": <dict of str -> ndarray>}``.
            ``meta`` holds the class name, the constructor parameters, the
            structure and the training summary; ``arrays`` holds the weights,
            the scaling minima and maxima, the input mask, the training record
            (``record/<field>``) and ``init_weights`` if given.
        """
        self._check_fitted()
        params = self.get_params()
        arrays = {
            "weights": np.asarray(self.weights_, dtype=np.float64),
            "input_mask": np.asarray(self.input_mask_, dtype=bool),
            "x_min": self.x_scaler_.x_min_,
            "x_max": self.x_scaler_.x_max_,
            "y_min": self.y_scaler_.x_min_,
            "y_max": self.y_scaler_.x_max_,
        }
        for k, v in self.record_.to_arrays().items():
            arrays[f"record/{k}"] = v
        if params["init_weights"] is not None:
            arrays["init_weights"] = np.asarray(params["init_weights"], dtype=np.float64)
        params["init_weights"] = params["init_weights"] is not None
        rs = params["random_state"]
        params["random_state"] = int(rs) if _is_int(rs) else None
        params["hidden_layer_sizes"] = [int(h) for h in params["hidden_layer_sizes"]]
        for k in LM_DEFAULTS:
            v = params[k]
            params[k] = int(v) if _is_int(v) else float(v)
        meta = {
            "class": "MLPRegressorLM",
            "params": params,
            "layer_sizes": [int(s) for s in self.layer_sizes_],
            "n_features_in": int(self.n_features_in_),
            "n_outputs": int(self.n_outputs_),
            "y_ndim": int(self._y_ndim),
            "stop_reason": self.stop_reason_,
            "n_epochs": int(self.n_epochs_),
            "best_epoch": int(self.best_epoch_),
            "train_mse": float(self.train_mse_),
            "val_mse": None if np.isnan(self.val_mse_) else float(self.val_mse_),
        }
        return {"meta": meta, "arrays": arrays}

    @classmethod
    def from_dict(cls, data) -> MLPRegressorLM:
        """Rebuild a fitted model from ``to_dict`` output.

        Parameters
        ----------
        data : dict
            ``{"meta": ..., "arrays": ...}`` as produced by ``to_dict``.

        Returns
        -------
        MLPRegressorLM
        """
        meta, arrays = data["meta"], data["arrays"]
        if meta.get("class") != "MLPRegressorLM":
            raise ValueError(f"not an MLPRegressorLM dict (class={meta.get('class')!r})")
        params = dict(meta["params"])
        params["hidden_layer_sizes"] = tuple(int(h) for h in params["hidden_layer_sizes"])
        params["init_weights"] = (
            np.array(arrays["init_weights"], dtype=np.float64) if params["init_weights"] else None
        )
        est = cls(**params)
        sizes = tuple(int(s) for s in meta["layer_sizes"])
        w = np.array(arrays["weights"], dtype=np.float64)
        if w.shape != (mlp_n_weights(sizes),):
            raise ValueError(f"weights have shape {w.shape}, expected ({mlp_n_weights(sizes)},)")
        mask = np.array(arrays["input_mask"], dtype=bool)
        if mask.shape != (int(meta["n_features_in"]),) or int(mask.sum()) != sizes[0]:
            raise ValueError("input_mask does not match the layer sizes")
        return est._set_fitted(
            n_features_in=int(meta["n_features_in"]),
            n_outputs=int(meta["n_outputs"]),
            y_ndim=int(meta["y_ndim"]),
            input_mask=mask,
            x_scaler=MapMinMax.from_min_max(arrays["x_min"], arrays["x_max"]),
            y_scaler=MapMinMax.from_min_max(arrays["y_min"], arrays["y_max"]),
            layer_sizes=sizes,
            weights=w,
            record=TrainingRecord.from_arrays(
                {k[len("record/") :]: v for k, v in arrays.items() if k.startswith("record/")}
            ),
            stop_reason=meta["stop_reason"],
            n_epochs=int(meta["n_epochs"]),
            best_epoch=int(meta["best_epoch"]),
            train_mse=float(meta["train_mse"]),
            val_mse=np.nan if meta["val_mse"] is None else float(meta["val_mse"]),
        )


def mean_network(networks, X, y, X_val=None, y_val=None, record_from=0) -> MLPRegressorLM:
    """One fitted network whose estimate is the mean of several networks' estimates.

    The networks must have been trained on the same data (same input columns
    and scaling) with the same layer sizes, typically from different
    initialisations: averaging them cancels much of the part of their error
    that depends on the initialisation. The result is an ordinary
    ``MLPRegressorLM`` whose hidden layers are ``K`` times wider
    (``mlp_mean_weights``); it saves, loads and runs like any other.

    Parameters
    ----------
    networks : sequence of MLPRegressorLM
        The fitted members.
    X, y : array-like
        Training data, for the merged network's ``train_mse_``.
    X_val, y_val : array-like or None
        Validation data, for its ``val_mse_`` (NaN without).
    record_from : int, default 0
        Member whose training record, stop reason and epochs the merged
        network carries (the members' own records are not kept).

    Returns
    -------
    MLPRegressorLM
        ``hidden_layer_sizes`` and ``layer_sizes_`` are the merged widths;
        ``init_weights`` is None and ``random_state`` that of the first member.
    """
    nets = list(networks)
    if not nets:
        raise ValueError("at least one network is needed")
    for net in nets:
        net._check_fitted()
    first = nets[0]
    same = all(
        tuple(n.layer_sizes_) == tuple(first.layer_sizes_)
        and np.array_equal(n.input_mask_, first.input_mask_)
        and all(
            np.array_equal(getattr(n, s).x_min_, getattr(first, s).x_min_)
            and np.array_equal(getattr(n, s).x_max_, getattr(first, s).x_max_)
            for s in ("x_scaler_", "y_scaler_")
        )
        for n in nets
    )
    if not same:
        raise ValueError(
            "the networks must share layer sizes, input columns and scaling "
            "(train them on the same data)"
        )
    if not 0 <= int(record_from) < len(nets):
        raise ValueError(f"record_from must index one of the {len(nets)} networks")
    w, sizes = mlp_mean_weights([n.weights_ for n in nets], first.layer_sizes_)
    params = first.get_params()
    params.update(hidden_layer_sizes=tuple(sizes[1:-1]), init_weights=None)
    src = nets[int(record_from)]
    # The MSEs are the merged network's own, so they are computed once it is set up.
    merged = MLPRegressorLM(**params)._set_fitted(
        n_features_in=first.n_features_in_,
        n_outputs=first.n_outputs_,
        y_ndim=first._y_ndim,
        input_mask=first.input_mask_.copy(),
        x_scaler=first.x_scaler_,
        y_scaler=first.y_scaler_,
        layer_sizes=sizes,
        weights=w,
        record=src.record_,
        stop_reason=src.stop_reason_,
        n_epochs=src.n_epochs_,
        best_epoch=src.best_epoch_,
        train_mse=np.nan,
        val_mse=np.nan,
    )
    merged.train_mse_ = merged._scaled_mse(X, y)
    merged.val_mse_ = np.nan if X_val is None else merged._scaled_mse(X_val, y_val)
    return merged


def fix_input(network, column, value) -> MLPRegressorLM:
    """The network with one input column held at a constant value, as a smaller network.

    The scaled input enters the first layer linearly, so holding column
    ``column`` at ``value`` adds ``W1[:, j] * scaled(value)`` to the first
    layer's biases; the result takes the other columns only and computes
    exactly what ``network`` computes with that column at ``value``. A
    strength-aware model uses this to give, for each strength of its grid,
    an ordinary network the bank's compiled kernel evaluates as any other.

    Parameters
    ----------
    network : MLPRegressorLM
        A fitted network.
    column : int
        Index of the input column in the network's ``n_features_in_`` columns.
    value : float
        Its value (in the units of the training data).

    Returns
    -------
    MLPRegressorLM
        ``n_features_in_`` one less; training record, stop reason and MSEs
        are those of ``network``.
    """
    network._check_fitted()
    n_in = int(network.n_features_in_)
    if not (_is_int(column) and 0 <= column < n_in):
        raise ValueError(f"column must index one of the network's {n_in} inputs, got {column!r}")
    if not (_is_real(value) and np.isfinite(value)):
        raise ValueError(f"value must be a finite real, got {value!r}")
    mask = np.asarray(network.input_mask_, dtype=bool)
    sizes = tuple(int(v) for v in network.layer_sizes_)
    w = np.array(network.weights_, dtype=np.float64)
    x_min, x_max = network.x_scaler_.x_min_, network.x_scaler_.x_max_
    if mask[column]:
        j = int(mask[:column].sum())  # position among the used columns
        if sizes[0] == 1:
            raise ValueError("cannot hold the network's only used input constant")
        xs = (float(value) - network.x_scaler_.x_offset_[j]) * network.x_scaler_.gain_[j] + float(
            network.x_scaler_.ymin
        )
        layers = unpack_weights(w, sizes)
        W1, b1 = layers[0]
        b1 = b1 + W1[:, j] * xs
        W1 = np.delete(W1, j, axis=1)
        new_sizes = (sizes[0] - 1, *sizes[1:])
        w_new = np.empty(mlp_n_weights(new_sizes))
        for (Wn, bn), (Wo, bo) in zip(
            unpack_weights(w_new, new_sizes), [(W1, b1), *layers[1:]], strict=True
        ):
            Wn[...] = Wo
            bn[...] = bo
        keep = np.delete(np.arange(x_min.size), j)
        x_scaler = MapMinMax.from_min_max(x_min[keep], x_max[keep])
    else:
        new_sizes, w_new = sizes, w
        x_scaler = MapMinMax.from_min_max(x_min, x_max)
    return MLPRegressorLM(**network.get_params())._set_fitted(
        n_features_in=n_in - 1,
        n_outputs=network.n_outputs_,
        y_ndim=network._y_ndim,
        input_mask=np.delete(mask, column),
        x_scaler=x_scaler,
        y_scaler=network.y_scaler_,
        layer_sizes=new_sizes,
        weights=w_new,
        record=network.record_,
        stop_reason=network.stop_reason_,
        n_epochs=network.n_epochs_,
        best_epoch=network.best_epoch_,
        train_mse=network.train_mse_,
        val_mse=network.val_mse_,
    )


def _check_xy(X, y, xname, yname):
    X = np.asarray(X, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if X.ndim != 2:
        raise ValueError(f"{xname} must be 2-D (n_samples, n_features), got shape {X.shape}")
    y_ndim = y.ndim
    if y.ndim == 1:
        y = y[:, None]
    if y.ndim != 2:
        raise ValueError(f"{yname} must be 1-D or 2-D, got shape {y.shape}")
    if y.shape[0] != X.shape[0]:
        raise ValueError(f"{xname} has {X.shape[0]} samples but {yname} has {y.shape[0]}")
    if X.shape[0] < 1:
        raise ValueError(f"{xname} must have at least one sample")
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(y))):
        raise ValueError(f"{xname} and {yname} must be finite (no NaN or inf)")
    return X, y, y_ndim
