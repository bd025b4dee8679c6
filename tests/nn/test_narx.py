import numpy as np
import pandas as pd
import pytest

from nnfdi.nn import (
    MLPRegressorLM,
    NARXModel,
    build_regressors,
    derive_seed,
    fit_pressure_predictor,
    regressor_names,
    split_records,
)

from ._data import toy_model, toy_record
from ._reference import narx_parallel_reference, predicted_pressures_reference


@pytest.fixture(scope="module")
def linear_model():
    rec = toy_record(600, seed=1, linear=True)
    train, val, _ = split_records(rec)
    return toy_model((6, 3), epochs=200, random_state=0).fit(train, val)


def test_regressor_layout_and_names():
    rec = toy_record(10, seed=0)
    Phi, T, idx = build_regressors(rec, input_lags=(0, 2), output_lags=(1, 3))
    assert regressor_names((0, 2), (1, 3)) == [
        "CV(t-0)", "P1(t-0)", "P2(t-0)", "T1(t-0)",
        "CV(t-2)", "P1(t-2)", "P2(t-2)", "T1(t-2)",
        "X(t-1)", "F(t-1)", "X(t-3)", "F(t-3)",
    ]  # fmt: skip
    assert Phi.shape == (7, 12) and T.shape == (7, 2)
    U, Y = rec[["CV", "P1", "P2", "T1"]].to_numpy(), rec[["X", "F"]].to_numpy()
    row = 2  # sample t = 5
    np.testing.assert_array_equal(Phi[row], np.r_[U[5], U[3], Y[4], Y[2]])
    np.testing.assert_array_equal(T[row], Y[5])
    np.testing.assert_array_equal(idx[:, 1], np.arange(3, 10))


def test_regressors_do_not_straddle_records():
    a, b = toy_record(8, seed=0), toy_record(6, seed=1)
    Phi, T, idx = build_regressors([a, b], (0,), (1, 2))
    assert Phi.shape[0] == (8 - 2) + (6 - 2)
    first_b = np.flatnonzero(idx[:, 0] == 1)[0]
    Yb = b[["X", "F"]].to_numpy()
    np.testing.assert_array_equal(Phi[first_b, 4:], np.r_[Yb[1], Yb[0]])
    np.testing.assert_array_equal(T[first_b], Yb[2])


def test_no_output_feedback_regressors():
    rec = toy_record(5, seed=0)
    Phi, _, _ = build_regressors(rec, (0, 1), ())
    assert Phi.shape == (4, 8)


def test_split_is_contiguous_per_record():
    recs = [toy_record(100, seed=0), toy_record(40, seed=1)]
    train, val, test = split_records(recs, (0.7, 0.15, 0.15))
    assert [len(r) for r in train] == [70, 28]
    assert [len(r) for r in val] == [15, 6]
    assert [len(r) for r in test] == [15, 6]
    for tr, va, te, rec in zip(train, val, test, recs, strict=True):
        joined = pd.concat([tr, va, te])
        np.testing.assert_array_equal(joined["t"].to_numpy(), rec["t"].to_numpy())
    with pytest.raises(ValueError, match="fractions"):
        split_records(recs, (0.8, 0.5))


def test_series_parallel_matches_network_on_regressors(linear_model):
    rec = toy_record(300, seed=7, linear=True)
    est = linear_model.predict(rec, "series-parallel")
    Phi, _, idx = build_regressors(rec)
    assert np.all(np.isnan(est[:1]))
    np.testing.assert_allclose(est[idx[:, 1]], linear_model.predict_regressors(Phi), atol=1e-13)


@pytest.mark.parametrize("start", [None, 50])
def test_parallel_matches_step_by_step_reference(linear_model, start):
    rec = toy_record(300, seed=8, linear=True)
    est = linear_model.predict(rec, "parallel", start=start)
    ref = narx_parallel_reference(linear_model, rec, start=start)
    np.testing.assert_array_equal(np.isnan(est), np.isnan(ref))
    np.testing.assert_allclose(est, ref, atol=1e-12, equal_nan=True)


def test_series_parallel_vs_parallel_on_linear_system(linear_model):
    rec = toy_record(400, seed=9, linear=True)
    Y = rec[["X", "F"]].to_numpy()
    e_sp = Y - linear_model.predict(rec, "series-parallel")
    e_p = Y - linear_model.predict(rec, "parallel")
    mse_sp, mse_p = np.nanmean(e_sp**2), np.nanmean(e_p**2)
    assert mse_sp < 1e-5  # one-step-ahead fits the linear system closely
    assert mse_p < 1e-3  # the free run stays on the trajectory
    assert mse_p > mse_sp  # but accumulates error
    assert linear_model.mse(rec, "parallel") == pytest.approx(mse_p, rel=1e-12)
    # a persistent gain change of the plant: the one-step-ahead residual sees only
    # (1 - a) of the steady-state deviation that the free run shows (a = 0.7)
    faulty = toy_record(400, seed=9, fault=2, linear=True)
    Yf = faulty[["X", "F"]].to_numpy()
    r_sp = np.abs(Yf - linear_model.predict(faulty, "series-parallel"))[200:, 0]
    r_p = np.abs(Yf - linear_model.predict(faulty, "parallel"))[200:, 0]
    assert np.median(r_p) > 2.5 * np.median(r_sp)


def test_without_output_feedback_both_modes_agree():
    rec = toy_record(300, seed=2)
    train, val, test = split_records(rec)
    m = toy_model((4,), input_lags=(0, 1, 2), output_lags=(), epochs=20).fit(train, val)
    assert m.max_lag_ == 2 and m.n_regressors_ == 12
    a, b = m.predict(rec, "series-parallel"), m.predict(rec, "parallel")
    np.testing.assert_array_equal(a, b)
    assert np.isnan(a[:2]).all() and not np.isnan(a[2:]).any()


def test_separate_outputs_and_round_trip():
    rec = toy_record(300, seed=3)
    train, val, _ = split_records(rec)
    m = toy_model((5, 2), separate_outputs=True, epochs=15, random_state=4).fit(train, val)
    assert len(m.networks_) == 2 and [s[-1] for s in m.structure_] == [1, 1]
    assert not np.array_equal(m.networks_[0].weights_[:5], m.networks_[1].weights_[:5])
    Phi, _, idx = build_regressors(rec)
    est = m.predict(rec)
    np.testing.assert_allclose(est[idx[:, 1]], m.predict_regressors(Phi), atol=1e-13)
    m2 = NARXModel.from_dict(m.to_dict())
    np.testing.assert_array_equal(m2.predict(rec, "parallel"), m.predict(rec, "parallel"))


def test_narx_seed_reproducibility():
    rec = toy_record(200, seed=5)
    a = toy_model((3,), epochs=10, random_state=9).fit(rec)
    b = toy_model((3,), epochs=10, random_state=9).fit(rec)
    np.testing.assert_array_equal(a.networks_[0].weights_, b.networks_[0].weights_)


def test_restarts_keep_the_lowest_validation_mse_and_round_trip():
    rec = toy_record(300, seed=13)
    train, val, _ = split_records(rec)
    kw = {"hidden_layer_sizes": (4, 2), "separate_outputs": True, "epochs": 15, "random_state": 6}
    one = toy_model(**kw).fit(train, val)
    three = toy_model(**kw, n_restarts=3).fit(train, val)
    assert [len(s) for s in one.restart_mse_] == [1, 1]
    assert [len(s) for s in three.restart_mse_] == [3, 3]
    kept = []
    for k in range(2):
        scores = three.restart_mse_[k]
        # restart 0 is the single-start network; the others start elsewhere
        assert scores[0] == one.restart_mse_[k][0] == one.networks_[k].val_mse_
        assert len(set(scores)) == 3
        assert three.networks_[k].val_mse_ == min(scores)
        kept.append(int(np.argmin(scores)))
        if kept[-1] == 0:
            np.testing.assert_array_equal(three.networks_[k].weights_, one.networks_[k].weights_)
    assert kept != [0, 0]  # these seeds exercise the choice of a later restart
    again = toy_model(**kw, n_restarts=3).fit(train, val)
    assert again.restart_mse_ == three.restart_mse_
    loaded = NARXModel.from_dict(three.to_dict())
    assert loaded.n_restarts == 3 and loaded.restart_mse_ == three.restart_mse_
    np.testing.assert_array_equal(loaded.predict(rec), three.predict(rec))
    # without validation records the training MSE chooses
    no_val = toy_model(**kw, n_restarts=2).fit(train)
    for net, scores in zip(no_val.networks_, no_val.restart_mse_, strict=True):
        assert net.train_mse_ == min(scores)


def test_mean_of_restarts_averages_every_restart_and_runs_in_the_kernel():
    rec = toy_record(300, seed=13)
    train, val, _ = split_records(rec)
    kw = {
        "hidden_layer_sizes": (4, 2),
        "separate_outputs": True,
        "flow_from_position": True,
        "pressure_taps": 3,
        "epochs": 15,
        "random_state": 6,
    }
    best = toy_model(**kw, n_restarts=3).fit(train, val)
    mean = toy_model(**kw, n_restarts=3, combine_restarts="mean").fit(train, val)
    assert mean.restart_mse_ == best.restart_mse_
    assert [s[1:] for s in mean.structure_] == [(12, 6, 1), (12, 6, 1)]
    # the members are the restarts that "best" chose among: rebuild them
    Phi, T, _ = mean.regressors(train)
    Pv, Tv, _ = mean.regressors(val)
    for k, net in enumerate(mean.networks_):
        seed = derive_seed(6, k)
        inputs = Phi if k == 0 else np.column_stack([Phi, T[:, 0]])
        val_inputs = Pv if k == 0 else np.column_stack([Pv, Tv[:, 0]])
        members = [
            MLPRegressorLM((4, 2), epochs=15, random_state=seed if r == 0 else derive_seed(seed, r))
            .fit(inputs, T[:, k], val_inputs, Tv[:, k])
            .predict(inputs)
            for r in range(3)
        ]  # fmt: skip
        np.testing.assert_allclose(net.predict(inputs), np.mean(members, axis=0), atol=1e-12)
        # it carries the training record of the restart that "best" keeps
        kept = best.networks_[k]
        assert (net.n_epochs_, net.stop_reason_) == (kept.n_epochs_, kept.stop_reason_)
        np.testing.assert_array_equal(net.record_.vperf, kept.record_.vperf)
    # the compiled evaluator runs the wide networks as any other
    Phi, T, idx = mean.regressors(rec)
    np.testing.assert_allclose(
        mean.predict(rec)[idx[:, 1]],
        mean.predict_regressors(Phi, position=T[:, 0]),
        rtol=1e-12,
        atol=1e-12,
    )
    loaded = NARXModel.from_dict(mean.to_dict())
    assert loaded.combine_restarts == "mean"
    np.testing.assert_array_equal(loaded.predict(rec), mean.predict(rec))
    # one restart: "mean" is the single network
    single = toy_model(**kw, combine_restarts="mean").fit(train, val)
    one = toy_model(**kw).fit(train, val)
    np.testing.assert_array_equal(single.predict(rec), one.predict(rec))


def test_mean_of_restarts_leaves_out_a_diverged_restart(monkeypatch):
    rec = toy_record(200, seed=15)
    train, val, _ = split_records(rec)
    kw = {"hidden_layer_sizes": (3,), "epochs": 5, "random_state": 2, "n_restarts": 3}
    plain = toy_model(**kw, combine_restarts="mean").fit(train, val)
    build = NARXModel._network
    diverged = derive_seed(2, 1)  # restart 1 of the joint network

    def network(self, random_state):
        net = build(self, random_state)
        if random_state != diverged:
            return net
        fit = net.fit

        def fit_and_diverge(*args):
            fit(*args)
            net.weights_ = np.full_like(net.weights_, np.nan)
            net.val_mse_ = np.nan
            return net

        net.fit = fit_and_diverge
        return net

    monkeypatch.setattr(NARXModel, "_network", network)
    model = toy_model(**kw, combine_restarts="mean").fit(train, val)
    assert np.isnan(model.restart_mse_[0][1])
    assert model.structure_[0][1:] == (6, 2)  # restarts 0 and 2 only
    est = model.predict(rec)
    assert np.isfinite(est[model.max_lag_ :]).all()
    assert not np.allclose(est, plain.predict(rec), equal_nan=True)


def test_models_saved_before_restarts_load_and_bad_restarts_raise():
    rec = toy_record(200, seed=14)
    m = toy_model((3,), epochs=5, n_restarts=2).fit(rec)
    d = m.to_dict()
    del d["meta"]["restart_mse"], d["meta"]["params"]["n_restarts"]
    old = NARXModel.from_dict(d)
    assert old.n_restarts == 1 and old.restart_mse_ is None
    d = m.to_dict()
    d["meta"]["restart_mse"] = [["x"]]
    with pytest.raises(ValueError, match="restart_mse"):
        NARXModel.from_dict(d)
    for bad in (0, 1.5, True, None):
        with pytest.raises(ValueError, match="n_restarts"):
            toy_model((3,), n_restarts=bad).fit(rec)
    for bad in ("average", None, 1):
        with pytest.raises(ValueError, match="combine_restarts"):
            toy_model((3,), combine_restarts=bad).fit(rec)
    d = m.to_dict()
    del d["meta"]["params"]["combine_restarts"]
    assert NARXModel.from_dict(d).combine_restarts == "best"


def test_bad_lags_and_mode_raise():
    rec = toy_record(50, seed=0)
    with pytest.raises(ValueError, match="output_lags"):
        toy_model(output_lags=(0,)).fit(rec)
    m = toy_model((2,), epochs=2).fit(rec)
    with pytest.raises(ValueError, match="mode"):
        m.predict(rec, mode="free")


@pytest.fixture(scope="module")
def position_model():
    rec = toy_record(400, seed=11)
    train, val, _ = split_records(rec)
    return toy_model(
        (5, 3), separate_outputs=True, flow_from_position=True, epochs=30, random_state=2
    ).fit(train, val)


def test_flow_from_position_takes_measured_position(position_model):
    m = position_model
    assert [net.n_features_in_ for net in m.networks_] == [m.n_regressors_, m.n_regressors_ + 1]
    rec = toy_record(200, seed=12)
    Phi, T, idx = build_regressors(rec)
    est = m.predict(rec, "series-parallel")
    ref = m.predict_regressors(Phi, position=T[:, 0])
    np.testing.assert_allclose(est[idx[:, 1]], ref, atol=1e-13)
    # the flow estimate follows the measured X(t): perturb X at one sample only
    bumped = rec.copy()
    bumped.loc[100, "X"] += 0.05
    est2 = m.predict(bumped, "series-parallel")
    assert est2[100, 1] != est[100, 1] and est2[100, 0] == est[100, 0]
    np.testing.assert_array_equal(est2[:100], est[:100])


@pytest.mark.parametrize("start", [None, 40])
def test_flow_from_position_free_run_uses_own_position(position_model, start):
    rec = toy_record(200, seed=13)
    est = position_model.predict(rec, "parallel", start=start)
    ref = narx_parallel_reference(position_model, rec, start=start)
    np.testing.assert_allclose(est, ref, atol=1e-12, equal_nan=True)


def test_flow_from_position_round_trip_and_validation(position_model):
    rec = toy_record(120, seed=14)
    m2 = NARXModel.from_dict(position_model.to_dict())
    assert m2.flow_from_position
    for mode in ("series-parallel", "parallel"):
        np.testing.assert_array_equal(m2.predict(rec, mode), position_model.predict(rec, mode))
    with pytest.raises(ValueError, match="separate_outputs"):
        toy_model(flow_from_position=True).fit(rec)
    with pytest.raises(ValueError, match="flow_from_position"):
        toy_model(separate_outputs=True, flow_from_position=1).fit(rec)
    d = position_model.to_dict()
    d["meta"]["params"]["flow_from_position"] = False
    with pytest.raises(ValueError, match="inputs do not match"):
        NARXModel.from_dict(d)


# ----------------------------------------------------------------------------- pressure predictors
def _sine_record(n, offset, omega=0.6, seed=0):
    t = np.arange(n, dtype=float)
    rng = np.random.default_rng(seed)
    return pd.DataFrame(
        {
            "t": t,
            "CV": rng.uniform(0, 1, n),
            "P1": offset + 0.04 * np.sin(omega * t),
            "P2": 0.5 * offset + 0.01 * np.cos(omega * t),
            "T1": np.full(n, 0.2),
            "X": rng.uniform(0, 1, n),
            "F": rng.uniform(0, 1, n),
        }
    )


def test_pressure_predictor_is_exact_on_a_sinusoid_and_never_straddles_records():
    # (1 - q^-1)(1 - 2 cos(w) q^-1 + q^-2) annihilates c + A sin(w t + phi) for
    # any offset c: s(t) = (1 + 2 cos w)(s(t-1) - s(t-2)) + s(t-3). A row
    # across the two records (offsets 0.8 and 0.3) would break it.
    recs = [_sine_record(60, 0.8), _sine_record(50, 0.3)]
    coef = fit_pressure_predictor(recs, 3)
    g = 1 + 2 * np.cos(0.6)
    np.testing.assert_allclose(coef, [[g, -g, 1.0, 0.0]] * 2, atol=1e-8)
    Phi, T, idx = build_regressors(recs, (0, 1), (1,), coef)
    assert Phi.shape == (56 + 46, 4 * 2 + 2 + 2 * 2)
    assert regressor_names((0, 1), (1,), 3)[-4:] == [
        "P1_pred(t-0)", "P2_pred(t-0)", "P1_pred(t-1)", "P2_pred(t-1)",
    ]  # fmt: skip
    U = np.vstack([r[["CV", "P1", "P2", "T1"]].to_numpy() for r in recs])
    rows = idx[:, 1] + np.where(idx[:, 0] == 1, 60, 0)
    np.testing.assert_allclose(Phi[:, -4:-2], U[rows][:, 1:3], atol=1e-10)  # exact prediction
    np.testing.assert_allclose(Phi[:, -2:], U[rows - 1][:, 1:3], atol=1e-10)
    assert idx[0, 1] == 4  # max input lag 1 + 3 taps


def test_pressure_predictor_columns_match_the_slow_reference():
    rec = toy_record(120, seed=15)
    coef = fit_pressure_predictor(rec, 5)
    Phi, _, idx = build_regressors(rec, (0, 2), (1,), coef)
    ref = predicted_pressures_reference(coef, rec[["CV", "P1", "P2", "T1"]].to_numpy())
    np.testing.assert_allclose(Phi[:, -4:-2], ref[idx[:, 1]], rtol=0, atol=1e-13)
    np.testing.assert_allclose(Phi[:, -2:], ref[idx[:, 1] - 2], rtol=0, atol=1e-13)


def test_pressure_predictor_reduces_dgen_transducer_noise():
    from nnfdi.damadics import simulate

    noisy = simulate(1200, None, noise=True, seed=41)
    clean = simulate(1200, None, noise=False, seed=41)
    coef = fit_pressure_predictor(noisy.iloc[20:800], 20)
    U = noisy[["CV", "P1", "P2", "T1"]].to_numpy()[800:]
    Uc = clean[["CV", "P1", "P2", "T1"]].to_numpy()[800:]
    pred = predicted_pressures_reference(coef, U)[20:]
    sigma = 1.4142e-3
    measured = np.std(U[20:, 1:3] - Uc[20:, 1:3], axis=0) / sigma
    predicted = np.std(pred - Uc[20:, 1:3], axis=0) / sigma
    assert np.all(np.abs(measured - 1) < 0.15)
    assert np.all(predicted < 0.6), predicted


@pytest.fixture(scope="module")
def predictor_model():
    rec = toy_record(400, seed=16)
    train, val, _ = split_records(rec)
    return toy_model(
        (4,), separate_outputs=True, flow_from_position=True, pressure_taps=4, epochs=20
    ).fit(train, val)


def test_pressure_taps_model_shapes_and_round_trip(predictor_model):
    m = predictor_model
    assert m.pressure_taps_ == 4 and m.pressure_predictor_.shape == (2, 5)
    assert m.max_lag_ == 4 and m.n_regressors_ == 4 + 2 + 2
    rec = toy_record(100, seed=17)
    Phi, T, idx = m.regressors(rec)
    np.testing.assert_allclose(
        m.predict(rec)[idx[:, 1]], m.predict_regressors(Phi, position=T[:, 0]), atol=1e-13
    )
    m2 = NARXModel.from_dict(m.to_dict())
    np.testing.assert_array_equal(m2.pressure_predictor_, m.pressure_predictor_)
    for mode in ("series-parallel", "parallel"):
        np.testing.assert_array_equal(m2.predict(rec, mode), m.predict(rec, mode))
    d = m.to_dict()
    del d["arrays"]["pressure_predictor"]
    with pytest.raises(ValueError, match="pressure predictor"):
        NARXModel.from_dict(d)
    d = m.to_dict()
    d["arrays"]["pressure_predictor"] = d["arrays"]["pressure_predictor"][:, :3]
    with pytest.raises(ValueError, match="pressure_taps"):
        NARXModel.from_dict(d)


def test_pressure_predictor_refuses_short_or_nan_records():
    rec = toy_record(30, seed=18)
    with pytest.raises(ValueError, match="too short"):
        fit_pressure_predictor(rec.iloc[:5], 5)
    bad = rec.copy()
    bad.loc[10, "P2"] = np.nan
    with pytest.raises(ValueError, match="finite"):
        fit_pressure_predictor(bad, 3)
    with pytest.raises(ValueError, match="taps"):
        fit_pressure_predictor(rec, 0)


@pytest.mark.parametrize("bad", [-1, 2.5, "3", True])
def test_bad_pressure_taps_raise(bad):
    with pytest.raises(ValueError, match="pressure_taps"):
        toy_model(pressure_taps=bad).fit(toy_record(50, seed=0))


# ----------------------------------------------------------------------------- more outputs
def test_third_output_not_fed_back_regressors_and_targets():
    rec = toy_record(12, seed=3)
    Phi, T, idx = build_regressors(
        rec, (0,), (1,), outputs=("X", "F", "Ps"), feedback_outputs=("X", "F")
    )
    assert regressor_names((0,), (1,), feedback_outputs=("X", "F")) == [
        "CV(t-0)", "P1(t-0)", "P2(t-0)", "T1(t-0)", "X(t-1)", "F(t-1)",
    ]  # fmt: skip
    assert Phi.shape == (11, 6) and T.shape == (11, 3)
    np.testing.assert_array_equal(T[:, 2], rec["Ps"].to_numpy()[1:])
    fed_back, _, _ = build_regressors(rec, (0,), (1,), outputs=("X", "F", "Ps"))
    assert fed_back.shape == (11, 7)  # Ps(t-1) fed back too when asked


@pytest.mark.parametrize("position", [False, True])
def test_a_third_output_leaves_the_x_and_f_networks_unchanged(position):
    # separate networks with seeds derive_seed(random_state, k): adding Ps' (k = 2) trains
    # the same X and F networks, so a bank with Ps' holds the bank without it
    rec = toy_record(300, seed=4)
    train, val, _ = split_records(rec)
    kw = dict(separate_outputs=True, flow_from_position=position, epochs=15, random_state=3)
    two = toy_model((4,), **kw).fit(train, val)
    three = toy_model((4,), outputs=("X", "F", "Ps"), feedback_outputs=("X", "F"), **kw).fit(
        train, val
    )
    assert three.outputs_ == ("X", "F", "Ps") and three.n_feedback_ == 2
    assert len(three.networks_) == 3
    test = toy_record(120, seed=5)
    est2, est3 = two.predict(test), three.predict(test)
    assert est3.shape == (120, 3)
    np.testing.assert_array_equal(est3[:, :2], est2)
    # the static Ps is learnt from the inputs and X, F
    ok = np.isfinite(est3[:, 2])
    assert np.sqrt(np.mean((est3[ok, 2] - test["Ps"].to_numpy()[ok]) ** 2)) < 0.02
    for mode in ("series-parallel", "parallel"):
        back = NARXModel.from_dict(three.to_dict())
        np.testing.assert_array_equal(back.predict(test, mode), three.predict(test, mode))
        assert back.outputs_ == ("X", "F", "Ps") and back.n_feedback_ == 2


def test_joint_network_with_three_outputs_and_strength_input():
    rec = toy_record(300, seed=6)
    rec["strength"] = np.linspace(0, 1, len(rec))
    train, val, _ = split_records(rec)
    model = toy_model(
        (5,), outputs=("X", "F", "Ps"), feedback_outputs=("X",), strength_input=True, epochs=10
    ).fit(train, val)
    assert model.structure_ == [(model.networks_[0].n_features_in_, 5, 3)]
    assert model.n_regressors_ == 4 + 1
    fixed = model.at_strength(0.3)
    test = toy_record(60, seed=7)
    test["strength"] = 0.3
    np.testing.assert_allclose(fixed.predict(test), model.predict(test), rtol=0, atol=1e-12)
    assert fixed.outputs_ == ("X", "F", "Ps")


@pytest.mark.parametrize(
    ("outputs", "feedback", "match"),
    [
        ("XF", None, "sequence"),
        (("F", "X"), None, "first output"),
        (("X", "X"), None, "distinct"),
        (("X", "Pz"), None, "unknown outputs"),
        (("X", "F", "Ps"), ("X", "Ps"), "first outputs"),
        ((), None, "distinct"),
    ],
)
def test_bad_outputs_raise(outputs, feedback, match):
    with pytest.raises(ValueError, match=match):
        toy_model(outputs=outputs, feedback_outputs=feedback).fit(toy_record(50))


def test_models_saved_before_outputs_existed_load_with_x_and_f():
    rec = toy_record(200, seed=8)
    train, val, _ = split_records(rec)
    model = toy_model((3,), epochs=5).fit(train, val)
    data = model.to_dict()
    del data["meta"]["params"]["outputs"], data["meta"]["params"]["feedback_outputs"]
    old = NARXModel.from_dict(data)
    assert old.outputs_ == ("X", "F") and old.n_feedback_ == 2
    np.testing.assert_array_equal(old.predict(rec), model.predict(rec))
