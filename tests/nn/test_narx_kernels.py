"""The compiled bank evaluator against the networks' NumPy forward pass."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nnfdi.nn import BankModel, ModelBank, NARXModel, _evaluator, split_records
from nnfdi.nn import _narx_kernels as NK
from nnfdi.nn._evaluator import NARXEvaluator
from nnfdi.nn._narx_kernels import _tanh_block

from ._data import toy_model, toy_record
from ._reference import narx_parallel_reference


@given(st.lists(st.floats(-60, 60, allow_nan=False), min_size=1, max_size=300))
@settings(max_examples=60, deadline=None)
def test_tanh_block_matches_numpy(values):
    x = np.array(values)
    y = x.copy()
    _tanh_block(y, x.size, np.empty(x.size))
    np.testing.assert_allclose(y, np.tanh(x), rtol=0, atol=4e-16)


def test_tanh_block_edges_and_partial_length():
    x = np.array([np.nan, np.inf, -np.inf, 0.0, 19.99, 20.01, -40.5, 0.5, 3.0])
    y = x.copy()
    _tanh_block(y, 8, np.empty(8))
    assert np.isnan(y[0])
    np.testing.assert_allclose(y[1:8], np.tanh(x[1:8]), rtol=0, atol=4e-16)
    assert y[8] == 3.0  # beyond n: untouched


@pytest.fixture(
    scope="module",
    params=[(0, False), (3, False), (3, True), ((3, 5, 2, 4, 1), False)],
    ids=["no-predictors", "pressure-taps-3", "with-Ps", "taps-per-model"],
)
def mixed_bank(request):
    """Joint, separate and flow-from-position models of several shapes, one
    trained where T1 is constant (its column is removed by the networks);
    without and with pressure predictors (each model has its own, of the
    same or of its own number of taps); and with a third output Ps that is
    not fed back."""
    taps, with_ps = request.param
    taps = taps if isinstance(taps, tuple) else (taps,) * 5
    rec = toy_record(300, seed=21)
    train, val, _ = split_records(rec)
    flat = rec.copy()
    flat["T1"] = 0.4
    ftrain, fval, _ = split_records(flat)
    kw = {"input_lags": (0, 1), "output_lags": (1, 2), "epochs": 8}
    if with_ps:
        kw.update(outputs=("X", "F", "Ps"), feedback_outputs=("X", "F"))
    models = [
        toy_model((4, 2), random_state=1, pressure_taps=taps[0], **kw).fit(train, val),
        toy_model((3,), separate_outputs=True, random_state=2, pressure_taps=taps[1], **kw).fit(
            train, val
        ),
        toy_model((4, 2), random_state=3, pressure_taps=taps[2], **kw).fit(ftrain, fval),
        toy_model(
            (4, 2),
            separate_outputs=True,
            flow_from_position=True,
            random_state=4,
            pressure_taps=taps[3],
            **kw,
        ).fit(train, val),
        toy_model((4, 2), separate_outputs=True, random_state=5, pressure_taps=taps[4], **kw).fit(
            ftrain, fval
        ),
    ]
    assert models[2].networks_[0].input_mask_.sum() < models[0].networks_[0].input_mask_.sum()
    return ModelBank([BankModel(i, m) for i, m in enumerate(models)])


def test_bank_kernel_equals_numpy_series_parallel(mixed_bank):
    rec = toy_record(150, seed=22)
    est = mixed_bank.estimates(rec, "series-parallel")
    # the bank estimates from its largest lag on, which a model with fewer taps reaches later
    # than alone
    lag = mixed_bank.max_lag
    assert lag == max(bm.model.max_lag_ for bm in mixed_bank.models)
    for i, bm in enumerate(mixed_bank.models):
        m = bm.model
        Phi, T, idx = m.regressors(rec)
        ref = m.predict_regressors(Phi, position=T[:, 0])
        kept = idx[:, 1] >= lag
        np.testing.assert_allclose(est[idx[kept, 1], i], ref[kept], rtol=0, atol=1e-13)
        assert np.isnan(est[:lag, i]).all()


def test_bank_kernel_equals_reference_free_run(mixed_bank):
    rec = toy_record(150, seed=23)
    est = mixed_bank.estimates(rec, "parallel", start=30)
    for i, bm in enumerate(mixed_bank.models):
        ref = narx_parallel_reference(bm.model, rec, start=30)
        np.testing.assert_allclose(est[:, i], ref, rtol=0, atol=1e-12, equal_nan=True)


@pytest.mark.parametrize("mode", ["series-parallel", "parallel"])
def test_bank_streams_equal_batch_exactly(mixed_bank, mode):
    recs = [toy_record(80, seed=s) for s in (31, 32, 33)]
    batch = np.stack([mixed_bank.residuals(r, mode) for r in recs], axis=1)
    many = mixed_bank.streamer(mode)
    one = mixed_bank.streamer(mode)
    cols_u, cols_y = ["CV", "P1", "P2", "T1"], list(mixed_bank.outputs)
    for t in range(80):
        u = np.stack([r[cols_u].to_numpy()[t] for r in recs])
        y = np.stack([r[cols_y].to_numpy()[t] for r in recs])
        np.testing.assert_array_equal(many.update(u, y), batch[t])
        np.testing.assert_array_equal(one.update(u[1], y[1]), batch[t, 1])


def test_nan_regressor_gives_nan_estimates(mixed_bank):
    rec = toy_record(60, seed=24)
    rec.loc[30, "P1"] = np.nan
    est = mixed_bank.estimates(rec, "series-parallel")
    # P1(t) enters every model at t = 30 and 31, and each model's predicted P1 for its own
    # pressure_taps more samples
    for i, bm in enumerate(mixed_bank.models):
        m = bm.model
        last = 30 + max(m.input_lags_) + m.pressure_taps_
        assert np.isnan(est[30 : last + 1, i]).all()
        assert np.isfinite(est[last + 1, i]).all()


def test_models_with_and_without_pressure_predictors_do_not_share_a_bank():
    train, val, _ = split_records(toy_record(200, seed=25))
    a = toy_model((3,), epochs=2, pressure_taps=0).fit(train, val)
    b = toy_model((3,), epochs=2, pressure_taps=4).fit(train, val)
    with pytest.raises(ValueError, match="pressure predictors"):
        ModelBank([BankModel(0, a), BankModel(1, b)])


def test_resync_restarts_the_free_run_and_keeps_the_predicted_pressures(mixed_bank):
    # resync rewrites only the models' past outputs; with pressure predictors
    # the block of predicted pressures behind them must survive it
    rec = toy_record(120, seed=26)
    batch = mixed_bank.residuals(rec, "parallel", start=50)
    st_ = mixed_bank.streamer("parallel")
    U, Y = rec[["CV", "P1", "P2", "T1"]].to_numpy(), rec[list(mixed_bank.outputs)].to_numpy()
    out = []
    for t in range(120):
        if t == 50:
            st_.resync()
        out.append(st_.update(U[t], Y[t]))
    np.testing.assert_array_equal(np.array(out)[50:], batch[50:])


@pytest.fixture(scope="module")
def strength_aware_models():
    """Two strength-aware models (separate outputs, flow from position, pressure
    predictors) and a plain model of the same shape."""
    recs = []
    for s, level in enumerate((0.2, 0.5, 0.9)):
        rec = toy_record(200, seed=40 + s, fault=1)
        rec["strength"] = level
        recs.append(rec)
    kw = {"input_lags": (0, 1), "output_lags": (1,), "separate_outputs": True,
          "flow_from_position": True, "pressure_taps": 2, "epochs": 6}  # fmt: skip
    aware = [toy_model((4, 3), strength_input=True, random_state=r, **kw).fit(recs) for r in (6, 7)]
    plain = toy_model((4, 3), random_state=8, **kw).fit(split_records(toy_record(300))[0])
    return aware, plain


@pytest.mark.parametrize(
    ("counts", "tiled"),
    [((3, 3), True), ((3, 2), False)],
    ids=["followers-in-blocks", "followers-gathered"],
)
@pytest.mark.parametrize("mode", ["series-parallel", "parallel"])
def test_networks_sharing_a_first_layer_equal_each_model_alone(
    strength_aware_models, counts, tiled, mode
):
    # strength-aware models held at grid strengths share their first layer's weighted sum;
    # with as many strengths per model the followers are laid out in blocks of the leaders
    aware, plain = strength_aware_models
    grids = [(0.1, 0.5, 0.8), (0.1, 0.5, 0.8)[: counts[1]]]
    held = [m.at_strength(g) for m, grid in zip(aware, grids, strict=True) for g in grid]
    models = [plain, *held]
    ev = NARXEvaluator(models)
    pt0 = NK.HEADER + ev.ic[NK.H_N_IN_LAGS] + ev.ic[NK.H_N_OUT_LAGS]
    packs = ev.ic[pt0 : pt0 + NK.PACK_FIELDS * ev.ic[NK.H_PACKS]].reshape(-1, NK.PACK_FIELDS)
    # the X networks and the F networks: 3 leaders each (the plain model and one per aware model)
    assert list(packs[:, NK.P_LEADERS]) == [3, 3]
    assert list(packs[:, NK.P_TILE]) == ([2, 2] if tiled else [0, 0])
    rec = toy_record(120, seed=44)
    start = 10
    est = ev.estimates(
        rec[["CV", "P1", "P2", "T1"]].to_numpy(), rec[["X", "F"]].to_numpy(), mode, start=start
    )
    for i, m in enumerate(models):
        if mode == "parallel":
            ref = narx_parallel_reference(m, rec, start=start)
            np.testing.assert_allclose(est[:, i], ref, rtol=0, atol=1e-12, equal_nan=True)
        else:
            Phi, T, idx = m.regressors(rec)
            ref = m.predict_regressors(Phi, position=T[:, 0])
            kept = idx[:, 1] >= start
            np.testing.assert_allclose(est[idx[kept, 1], i], ref[kept], rtol=0, atol=1e-13)


def test_evaluator_identity_follows_the_models_not_the_layout(strength_aware_models, monkeypatch):
    # a monitor's saved state names its bank by this identity: equal for the same models,
    # different for other weights or another order, whatever the flattened layout
    aware, plain = strength_aware_models
    models = [plain, *(aware[0].at_strength(g) for g in (0.2, 0.6))]
    ev = NARXEvaluator(models)
    pt0 = NK.HEADER + ev.ic[NK.H_N_IN_LAGS] + ev.ic[NK.H_N_OUT_LAGS]
    assert ev.ic[pt0 + NK.P_TILE] == 1  # the X pack: the aware model's follower in a block
    # the same models flattened without the blocks (the followers' sums gathered instead)
    shared = _evaluator._shared_first_layers
    monkeypatch.setattr(_evaluator, "_shared_first_layers", lambda *a: (*shared(*a)[:3], 0))
    gathered = NARXEvaluator(models)
    monkeypatch.undo()
    assert not np.array_equal(gathered.ic, ev.ic)
    assert gathered.identity == ev.identity
    assert NARXEvaluator([NARXModel.from_dict(m.to_dict()) for m in models]).identity == ev.identity
    assert NARXEvaluator(models[::-1]).identity != ev.identity
    assert NARXEvaluator([plain, *(aware[0].at_strength(g) for g in (0.2, 0.7))]).identity != (
        ev.identity
    )
