"""Structure selection (paper Table 3) and pruning of hidden units."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._estimator import MLPRegressorLM, _is_real
from ._mlp import unpack_weights
from ._narx import NARXModel, _remove_hidden_unit
from ._regressors import _as_record_list, _network_inputs

__all__ = [
    "DEFAULT_CANDIDATES",
    "PruningResult",
    "StructureSelection",
    "prune_hidden_units",
    "select_structure",
]

#: Candidate hidden layer sizes of the paper's Table 3 (outputs = 2).
DEFAULT_CANDIDATES = ((6, 3), (10, 8), (21, 12), (26, 26))


@dataclass
class StructureSelection:
    """Result of ``select_structure``.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per candidate: ``structure`` (e.g. "(6, 3, 2)"),
        ``hidden_layer_sizes``, ``n_weights``, ``train_mse``, ``val_mse``,
        ``test_mse`` (series-parallel, units of the records), ``epochs``,
        ``stop_reason`` and ``selected``.
    selected : tuple of int
        Hidden layer sizes of the chosen structure.
    model : NARXModel
        The fitted model of the chosen structure.
    models : dict
        Fitted model of every candidate, keyed by hidden layer sizes.
    """

    table: object
    selected: tuple
    model: NARXModel
    models: dict = field(default_factory=dict)


def _check_tol(tol):
    if not _is_real(tol) or tol < 0:
        raise ValueError(f"parameter 'tol' must be a real >= 0, got {tol!r}")
    return float(tol)


def select_structure(
    train,
    val,
    test=None,
    candidates=DEFAULT_CANDIDATES,
    extra_candidates=(),
    tol=0.05,
    **narx_params,
) -> StructureSelection:
    """Train candidate structures and pick the smallest adequate one.

    Parameters
    ----------
    train, val : DataFrame or list of DataFrame
        Training and validation records (validation is used for early
        stopping and for the choice).
    test : DataFrame, list of DataFrame or None
        Test records, reported only.
    candidates : sequence of tuple of int, default ``DEFAULT_CANDIDATES``
        Hidden layer sizes to try.
    extra_candidates : sequence of tuple of int
        Further structures to try.
    tol : float, default 0.05
        Relative tolerance: the chosen structure is the one with the fewest
        weights whose validation MSE is ``<= (1 + tol) * best``.
    **narx_params
        Other ``NARXModel`` parameters (lags, LM settings, random_state, ...).

    Returns
    -------
    StructureSelection
    """
    import pandas as pd

    tol = _check_tol(tol)
    if "hidden_layer_sizes" in narx_params:
        raise ValueError("give structures through candidates, not hidden_layer_sizes")
    cands = []
    for c in (*candidates, *extra_candidates):
        c = tuple(int(h) for h in c)
        if c not in cands:
            cands.append(c)
    if not cands:
        raise ValueError("no candidate structures given")
    rows, models = [], {}
    has_test = test is not None and len(_as_record_list(test)) > 0
    for c in cands:
        m = NARXModel(hidden_layer_sizes=c, **narx_params).fit(train, val)
        models[c] = m
        rows.append(
            {
                "structure": str((*c, 2)),
                "hidden_layer_sizes": c,
                "n_weights": m.n_weights_,
                "train_mse": m.mse(train),
                "val_mse": m.mse(val),
                "test_mse": m.mse(test) if has_test else np.nan,
                "epochs": max(m.n_epochs_),
                "stop_reason": ",".join(m.stop_reasons_),
            }
        )
    return choose_structure(pd.DataFrame(rows), models, tol)


def choose_structure(table, models: dict, tol: float) -> StructureSelection:
    """The rule of ``select_structure`` over candidates already trained.

    Parameters
    ----------
    table : pandas.DataFrame
        One row per candidate with at least ``hidden_layer_sizes``, ``n_weights``
        and ``val_mse``; a ``selected`` column is added to it.
    models : dict
        Fitted model of every candidate, keyed by its hidden layer sizes (a tuple).
    tol : float
        The chosen structure has the fewest weights (then the lowest validation
        MSE) among those whose validation MSE is ``<= (1 + tol) * best``.

    Returns
    -------
    StructureSelection
    """
    best = table["val_mse"].min()
    if not np.isfinite(best):
        raise ValueError(
            "no candidate has a validation MSE: the validation blocks are shorter than the "
            "models' lag (input lags and pressure taps); give longer records"
        )
    ok = table[table["val_mse"] <= (1.0 + tol) * best]
    chosen = ok.sort_values(["n_weights", "val_mse"], kind="stable").iloc[0]
    sel = tuple(chosen["hidden_layer_sizes"])
    table["selected"] = [tuple(h) == sel for h in table["hidden_layer_sizes"]]
    return StructureSelection(table=table, selected=sel, model=models[sel], models=models)


@dataclass
class PruningResult:
    """Result of ``prune_hidden_units``.

    Attributes
    ----------
    model : NARXModel
        The pruned, retrained model.
    removed : list of (int, int, int)
        ``(network, hidden layer (from 1), unit index at removal time)`` of each
        removed unit, in order.
    table : pandas.DataFrame
        One row per trial: ``network``, ``layer``, ``unit``, ``structure``,
        ``n_weights``, ``val_mse`` and ``accepted``.
    reference_val_mse : float
        Validation MSE of the starting model (series-parallel).
    """

    model: NARXModel
    removed: list
    table: object
    reference_val_mse: float


def _saliency(net, X):
    """Per hidden unit: std of its activation times the norm of its outgoing weights."""
    Xs = net.x_scaler_.transform(np.asarray(X)[:, net.input_mask_])
    layers = unpack_weights(net.weights_, net.layer_sizes_)
    a = Xs
    out = []
    for l in range(len(layers) - 1):
        W, b = layers[l]
        a = np.tanh(a @ W.T + b)
        w_out = layers[l + 1][0]
        out.append(a.std(axis=0) * np.sqrt(np.sum(w_out**2, axis=0)))
    return out


def _val_mse_raw(net, X, y):
    e = np.asarray(y).reshape(len(y), -1) - np.asarray(net.predict(X)).reshape(len(y), -1)
    return float(np.mean(e**2))


def prune_hidden_units(model, train, val, tol=0.05, max_trials=None) -> PruningResult:
    """Remove hidden units that the validation error does not need.

    Parameters
    ----------
    model : NARXModel
        Fitted model to prune (not modified).
    train, val : DataFrame or list of DataFrame
        Training and validation records.
    tol : float, default 0.05
        A removal is kept if the validation MSE of the retrained network stays
        ``<= (1 + tol) * reference``, the reference being the starting
        network's validation MSE.
    max_trials : int or None
        Upper bound on the number of retrainings (None: no bound).

    Returns
    -------
    PruningResult

    Notes
    -----
    Greedy backward elimination, per network: hidden units are tried in
    increasing order of saliency (standard deviation of the unit's activation
    on the training data times the norm of its outgoing weights). A unit is
    removed (its row of the incoming weights and bias and its column of the
    outgoing weights), the network is retrained by Levenberg-Marquardt from
    the remaining weights (warm start) with the model's settings, and the
    removal is kept if the validation MSE (series-parallel, record units)
    stays within the tolerance. After a kept removal the ranking is
    recomputed; pruning stops when no unit of the current network can be
    removed. Every hidden layer keeps at least one unit.
    """
    import pandas as pd

    tol = _check_tol(tol)
    model._check_fitted()
    il, ol = model.input_lags_, model.output_lags_
    X, T, _ = model.regressors(train)
    Xv, Tv, _ = model.regressors(val)
    if Xv.shape[0] == 0:
        raise ValueError("pruning needs validation data")
    ref_mse = model.mse(val)
    nets = list(model.networks_)
    rows, removed = [], []
    trials = 0
    position = bool(getattr(model, "flow_from_position", False))
    for k, net in enumerate(nets):
        cols = [k] if len(nets) == 2 else [0, 1]
        yt = T[:, cols[0]] if len(cols) == 1 else T
        yv = Tv[:, cols[0]] if len(cols) == 1 else Tv
        Xk, Xvk = _network_inputs(X, T, k, position), _network_inputs(Xv, Tv, k, position)
        ref = _val_mse_raw(net, Xvk, yv)
        current = net
        while True:
            sal = _saliency(current, Xk)
            order = sorted(
                ((s, l + 1, u) for l, sl in enumerate(sal) for u, s in enumerate(sl)),
                key=lambda t: (t[0], t[1], t[2]),
            )
            accepted = False
            for _, layer, unit in order:
                if current.layer_sizes_[layer] <= 1:
                    continue
                if max_trials is not None and trials >= max_trials:
                    break
                trials += 1
                w0, sizes = _remove_hidden_unit(current.weights_, current.layer_sizes_, layer, unit)
                params = current.get_params()
                params.update(hidden_layer_sizes=tuple(sizes[1:-1]), init_weights=w0)
                cand = MLPRegressorLM(**params).fit(Xk, yt, Xvk, yv)
                v = _val_mse_raw(cand, Xvk, yv)
                ok = v <= (1.0 + tol) * ref
                rows.append(
                    {
                        "network": k,
                        "layer": layer,
                        "unit": unit,
                        "structure": str(tuple(sizes[1:])),
                        "n_weights": cand.n_weights_,
                        "val_mse": v,
                        "accepted": ok,
                    }
                )
                if ok:
                    current = cand
                    removed.append((k, layer, unit))
                    accepted = True
                    break
            if not accepted:
                break
        nets[k] = current
    pruned = NARXModel(**model.get_params())
    pruned._set_networks(nets, il, ol, model.pressure_predictor_)
    if len(nets) == 1:
        pruned.hidden_layer_sizes = tuple(nets[0].layer_sizes_[1:-1])
    table = pd.DataFrame(
        rows, columns=["network", "layer", "unit", "structure", "n_weights", "val_mse", "accepted"]
    )
    return PruningResult(model=pruned, removed=removed, table=table, reference_val_mse=ref_mse)
