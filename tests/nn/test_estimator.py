import json

import numpy as np
import pytest

from nnfdi.nn import MLPRegressorLM, NotFittedError, mean_network


def _data(n=120, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-2, 3, size=(n, 3))
    y = np.column_stack([np.sin(X[:, 0]) * X[:, 1], np.cos(X[:, 2]) + 0.1 * X[:, 0]])
    return X, y


def test_fit_predict_shapes_and_attributes():
    X, y = _data()
    est = MLPRegressorLM((5, 3), epochs=30, random_state=0)
    assert est.fit(X[:80], y[:80], X[80:], y[80:]) is est
    assert est.predict(X).shape == (120, 2)
    assert est.layer_sizes_ == (3, 5, 3, 2)
    assert est.n_weights_ == 4 * 5 + 6 * 3 + 4 * 2
    assert len(est.record_) == est.n_epochs_ + 1
    assert est.stop_reason_ in ("epochs", "max_fail", "min_grad", "mu_max", "goal")
    assert est.val_mse_ == pytest.approx(np.min(est.record_.vperf))
    df = est.record_.to_pandas()
    assert list(df.columns) == ["epoch", "perf", "vperf", "mu", "gradient", "val_fail"]
    est1 = MLPRegressorLM((4,), epochs=10).fit(X, y[:, 0])
    assert est1.predict(X).shape == (120,)


def test_init_stores_params_only_and_fit_validates():
    est = MLPRegressorLM(hidden_layer_sizes="bad", epochs=-1)
    assert est.hidden_layer_sizes == "bad"
    X, y = _data(20)
    with pytest.raises(ValueError, match="epochs"):
        est.fit(X, y)
    with pytest.raises(ValueError, match="hidden_layer_sizes"):
        MLPRegressorLM(hidden_layer_sizes=(3, 0)).fit(X, y)
    with pytest.raises(ValueError, match="mu_dec"):
        MLPRegressorLM(mu_dec=1.5).fit(X, y)
    with pytest.raises(ValueError, match="finite"):
        MLPRegressorLM().fit(np.full((5, 2), np.nan), np.zeros(5))


def test_not_fitted_raises():
    with pytest.raises(NotFittedError):
        MLPRegressorLM().predict(np.zeros((2, 3)))


def test_constant_input_columns_are_removed():
    X, y = _data(60)
    Xc = np.column_stack([X[:, 0], np.full(60, 4.2), X[:, 1:]])
    est = MLPRegressorLM((4,), epochs=20, random_state=1).fit(Xc, y)
    assert est.input_mask_.tolist() == [True, False, True, True]
    assert est.layer_sizes_[0] == 3
    ref = MLPRegressorLM((4,), epochs=20, random_state=1).fit(X, y)
    np.testing.assert_array_equal(est.weights_, ref.weights_)


def test_to_dict_round_trip_is_exact_and_json_able():
    X, y = _data()
    est = MLPRegressorLM((4, 2), epochs=15, random_state=3).fit(X[:90], y[:90], X[90:], y[90:])
    d = est.to_dict()
    meta = json.loads(json.dumps(d["meta"]))
    assert all(isinstance(v, np.ndarray) for v in d["arrays"].values())
    est2 = MLPRegressorLM.from_dict({"meta": meta, "arrays": d["arrays"]})
    np.testing.assert_array_equal(est2.predict(X), est.predict(X))
    assert est2.get_params()["hidden_layer_sizes"] == (4, 2)
    assert est2.stop_reason_ == est.stop_reason_ and est2.n_epochs_ == est.n_epochs_
    np.testing.assert_array_equal(est2.record_.vperf, est.record_.vperf)
    assert est2.get_params() == {**est.get_params(), "hidden_layer_sizes": (4, 2)}


def test_mean_network_averages_the_members_and_round_trips():
    X, y = _data()
    Xt, yt, Xv, yv = X[:90], y[:90], X[90:], y[90:]
    members = [
        MLPRegressorLM((4, 2), epochs=15, random_state=s).fit(Xt, yt, Xv, yv) for s in (1, 2, 3)
    ]
    merged = mean_network(members, Xt, yt, Xv, yv, record_from=2)
    expected = np.mean([m.predict(X) for m in members], axis=0)
    np.testing.assert_allclose(merged.predict(X), expected, rtol=1e-12, atol=1e-12)
    assert merged.layer_sizes_ == (3, 12, 6, 2)
    assert merged.get_params()["hidden_layer_sizes"] == (12, 6)
    assert merged.stop_reason_ == members[2].stop_reason_
    assert merged.n_epochs_ == members[2].n_epochs_
    # the merged network's own performance, in the scaled space of training
    scaled = merged.y_scaler_.transform(yv) - merged.predict_scaled(Xv)
    assert merged.val_mse_ == pytest.approx(np.mean(scaled**2), rel=1e-12)
    assert merged.val_mse_ < np.mean([m.val_mse_ for m in members])
    assert np.isnan(mean_network(members, Xt, yt).val_mse_)
    again = MLPRegressorLM.from_dict(merged.to_dict())
    np.testing.assert_array_equal(again.predict(X), merged.predict(X))


def test_mean_network_refuses_networks_of_other_data_or_shapes():
    X, y = _data()
    a = MLPRegressorLM((3,), epochs=5, random_state=0).fit(X, y)
    other_data = MLPRegressorLM((3,), epochs=5, random_state=1).fit(X[:60], y[:60])
    other_shape = MLPRegressorLM((4,), epochs=5, random_state=1).fit(X, y)
    for b in (other_data, other_shape):
        with pytest.raises(ValueError, match="same data"):
            mean_network([a, b], X, y)
    with pytest.raises(ValueError, match="at least one"):
        mean_network([], X, y)
    with pytest.raises(ValueError, match="record_from"):
        mean_network([a], X, y, record_from=1)
    with pytest.raises(NotFittedError):
        mean_network([a, MLPRegressorLM((3,))], X, y)


def test_warm_start_from_init_weights():
    X, y = _data()
    a = MLPRegressorLM((4,), epochs=20, random_state=0).fit(X, y)
    b = MLPRegressorLM((4,), epochs=20, init_weights=a.weights_).fit(X, y)
    assert b.record_.perf[0] == pytest.approx(a.train_mse_, rel=1e-12)
    with pytest.raises(ValueError, match="init_weights"):
        MLPRegressorLM((5,), init_weights=a.weights_).fit(X, y)
