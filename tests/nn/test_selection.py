import numpy as np
import pytest

from nnfdi.nn import (
    DEFAULT_CANDIDATES,
    prune_hidden_units,
    select_structure,
    split_records,
)

from ._data import toy_model, toy_record


@pytest.fixture(scope="module")
def data():
    recs = [toy_record(300, seed=s) for s in range(2)]
    return split_records(recs)


def test_default_candidates_are_paper_table_3():
    assert DEFAULT_CANDIDATES == ((6, 3), (10, 8), (21, 12), (26, 26))


def test_select_structure_table_and_rule(data):
    train, val, test = data
    # 45-sample validation blocks: predictors shorter than the default so that they have a lag
    sel = select_structure(train, val, test, epochs=5, random_state=0, pressure_taps=20)
    t = sel.table
    assert list(t["structure"]) == ["(6, 3, 2)", "(10, 8, 2)", "(21, 12, 2)", "(26, 26, 2)"]
    assert {"train_mse", "val_mse", "test_mse", "n_weights", "epochs", "stop_reason"} <= set(t)
    assert t["selected"].sum() == 1
    assert np.all(np.isfinite(t[["train_mse", "val_mse", "test_mse"]].to_numpy()))


@pytest.mark.parametrize("tol", [0.0, 0.2, 10.0])
def test_selection_picks_smallest_within_tolerance(data, tol):
    train, val, test = data
    sel = select_structure(
        train,
        val,
        test,
        candidates=[(8, 4), (2,)],
        extra_candidates=[(4, 2)],
        tol=tol,
        epochs=15,
        pressure_taps=20,
    )
    t = sel.table
    assert list(t["hidden_layer_sizes"]) == [(8, 4), (2,), (4, 2)]
    ok = t[t["val_mse"] <= (1 + tol) * t["val_mse"].min()]
    expected = ok.sort_values("n_weights").iloc[0]["hidden_layer_sizes"]
    assert sel.selected == expected
    assert sel.model is sel.models[expected]
    if tol == 10.0:
        assert sel.selected == (2,)
    if tol == 0.0:
        assert t.loc[t["selected"], "val_mse"].iloc[0] == t["val_mse"].min()


def test_pruning_removes_units_within_tolerance(data):
    train, val, _ = data
    model = toy_model((6, 3), epochs=40, random_state=0).fit(train, val)
    tol = 0.5
    res = prune_hidden_units(model, train, val, tol=tol)
    assert len(res.removed) == int(res.table["accepted"].sum()) >= 1
    sizes0, sizes1 = model.structure_[0], res.model.structure_[0]
    assert sum(sizes1[1:-1]) == sum(sizes0[1:-1]) - len(res.removed)
    assert all(h >= 1 for h in sizes1[1:-1])
    assert res.model.mse(val) <= (1 + tol) * res.reference_val_mse * (1 + 1e-9)
    assert res.model.n_weights_ < model.n_weights_
    # starting model untouched
    assert model.structure_[0] == sizes0
    rec = toy_record(100, seed=9)
    assert res.model.predict(rec, "parallel").shape == (100, 2)


def test_pruning_respects_max_trials(data):
    train, val, _ = data
    model = toy_model((3, 2), epochs=10, random_state=0).fit(train, val)
    res = prune_hidden_units(model, train, val, tol=0.0, max_trials=2)
    assert len(res.table) <= 2


def test_pruning_keeps_the_pressure_predictors(data):
    train, val, _ = data
    model = toy_model(
        (4,), separate_outputs=True, flow_from_position=True, pressure_taps=3, epochs=20
    ).fit(train, val)
    res = prune_hidden_units(model, train, val, tol=0.5)
    assert res.model.pressure_taps_ == 3
    np.testing.assert_array_equal(res.model.pressure_predictor_, model.pressure_predictor_)
    assert res.model.mse(val) <= 1.5 * res.reference_val_mse * (1 + 1e-9)
    assert res.model.max_lag_ == 3  # input lag 0 + 3 taps
    rec = toy_record(100, seed=9)
    for mode in ("series-parallel", "parallel"):
        est = res.model.predict(rec, mode)
        assert np.isnan(est[:3]).all() and np.isfinite(est[3:]).all()


def test_selection_says_when_validation_blocks_are_shorter_than_the_lag(data):
    train, val, test = data
    with pytest.raises(ValueError, match="validation blocks are shorter than the models' lag"):
        select_structure(train, val, test, candidates=[(2,)], epochs=2, pressure_taps=60)
