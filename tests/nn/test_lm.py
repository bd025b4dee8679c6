import numpy as np
import pytest
from scipy.optimize import least_squares

import nnfdi.nn._lm as lm_module
from nnfdi.nn import (
    LM_DEFAULTS,
    MLPRegressorLM,
    mlp_forward,
    mlp_jacobian,
    nguyen_widrow,
    train_lm,
)

from ._reference import lm_reference


def _sine(n=200, seed=0):
    rng = np.random.default_rng(seed)
    x = np.sort(rng.uniform(-1, 1, n))
    return x[:, None], np.sin(np.pi * x)[:, None]


def test_defaults_are_trainlm():
    assert LM_DEFAULTS == {
        "epochs": 1000,
        "goal": 0.0,
        "max_fail": 6,
        "min_grad": 1e-7,
        "mu": 0.001,
        "mu_dec": 0.1,
        "mu_inc": 10.0,
        "mu_max": 1e10,
    }
    p = MLPRegressorLM().get_params()
    assert {k: p[k] for k in LM_DEFAULTS} == LM_DEFAULTS


def test_linear_problem_matches_lstsq():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(100, 3))
    T = X @ np.array([[1.5, -2.0], [0.5, 1.0], [-1.0, 0.25]]) + [0.3, -0.7]
    T += 0.1 * rng.normal(size=T.shape)
    sizes = (3, 2)  # no hidden layer: the network is linear
    res = train_lm(sizes, np.zeros(8), X, T, epochs=50)
    A = np.column_stack([X, np.ones(100)])
    coef = np.linalg.lstsq(A, T, rcond=None)[0]  # (4, 2)
    W, b = res.weights[:6].reshape(2, 3), res.weights[6:]
    np.testing.assert_allclose(W, coef[:3].T, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(b, coef[3], rtol=1e-8, atol=1e-10)
    assert res.stop_reason == "min_grad"


def test_sine_fit_reaches_low_mse():
    X, T = _sine()
    est = MLPRegressorLM(hidden_layer_sizes=(8,), epochs=300, random_state=0).fit(X, T)
    assert est.train_mse_ < 1e-6
    Xt = np.linspace(-0.95, 0.95, 50)[:, None]
    assert np.max(np.abs(est.predict(Xt) - np.sin(np.pi * Xt))) < 1e-2


def test_matches_plain_reference_loop():
    X, T = _sine(60)
    sizes = (1, 4, 1)
    w0 = nguyen_widrow(sizes, random_state=2)
    res = train_lm(sizes, w0, X, T, epochs=25, min_grad=0.0)
    hist, w_ref = lm_reference(sizes, w0, X, T, mlp_jacobian, epochs=25, min_grad=0.0)
    np.testing.assert_allclose(res.record.perf, [h[0] for h in hist], rtol=1e-7)
    np.testing.assert_allclose(res.record.mu, [h[1] for h in hist], rtol=1e-12)
    np.testing.assert_allclose(res.weights, w_ref, rtol=1e-6, atol=1e-9)


def test_mu_rises_on_rejection_and_falls_on_acceptance():
    X, T = _sine(100, seed=3)
    sizes = (1, 6, 1)
    res = train_lm(sizes, nguyen_widrow(sizes, random_state=5), X, T, epochs=150, min_grad=0.0)
    rec = res.record
    # every epoch: r rejections (mu *= 10 each) then one acceptance (mu *= 0.1)
    r = np.log10(rec.mu[1:] / rec.mu[:-1]) + 1
    np.testing.assert_allclose(r, np.round(r), atol=1e-9)
    assert np.all(np.round(r) >= 0)
    assert np.all(rec.perf[1:] < rec.perf[:-1])  # accepted steps strictly decrease perf
    assert np.any(np.round(r) >= 1), "no rejected step in this run"
    assert np.any(np.round(r) == 0)


def test_first_accepted_step_divides_mu():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(30, 2))
    T = X @ [[1.0], [2.0]]
    res = train_lm((2, 1), np.zeros(3), X, T, epochs=3, min_grad=0.0)
    assert res.record.mu[0] == 1e-3
    np.testing.assert_allclose(res.record.mu[1], 1e-4, rtol=1e-15)


def test_failed_cholesky_counts_as_rejection(monkeypatch):
    X, T = _sine(40)
    sizes = (1, 3, 1)
    calls = []
    real = lm_module._solve_damped

    def flaky(JJ, JE, mu):
        calls.append(mu)
        return None if len(calls) <= 2 else real(JJ, JE, mu)

    monkeypatch.setattr(lm_module, "_solve_damped", flaky)
    res = train_lm(sizes, nguyen_widrow(sizes, random_state=0), X, T, epochs=1)
    np.testing.assert_allclose(calls[:3], [1e-3, 1e-2, 1e-1], rtol=1e-14)
    np.testing.assert_allclose(res.record.mu[1], 1e-2, rtol=1e-14)  # 1e-1 accepted -> * 0.1


def test_validation_counter_and_best_weights(monkeypatch):
    """Scripted validation MSEs: better resets, worse increments, equal leaves val_fail."""
    X, T = _sine(80)
    Xv, Tv = X[::3].copy(), T[::3].copy()
    script = iter([1.0, 0.9, 0.9, 1.0, 0.9, 0.95, 0.8, 0.8, 0.85, 0.9, 0.9, 0.95, 1.0, 1.1, 1.2])
    seen = []
    real = lm_module._mse

    def fake(w, A, B, sizes):
        if A is not None and A.shape == Xv.shape and np.array_equal(A, Xv):
            v = next(script)
            seen.append((v, w.copy()))
            return v
        return real(w, A, B, sizes)

    monkeypatch.setattr(lm_module, "_mse", fake)
    sizes = (1, 5, 1)
    res = train_lm(sizes, nguyen_widrow(sizes, random_state=0), X, T, Xv, Tv, min_grad=0.0)
    vf = res.record.val_fail.tolist()
    assert res.record.vperf.tolist()[: len(vf)] == [v for v, _ in seen][: len(vf)]
    assert vf[:7] == [0, 0, 0, 1, 1, 2, 0]
    assert vf[7:] == [0, 1, 2, 3, 4, 5, 6]  # 0.9 > best 0.8: a failure, not "equal"
    assert res.stop_reason == "max_fail"
    assert res.best_epoch == 6 and res.vperf == 0.8
    np.testing.assert_array_equal(res.weights, seen[6][1])


def test_returns_best_validation_network_when_overfitting():
    rng = np.random.default_rng(4)
    x = np.linspace(-1, 1, 60)
    y = np.sin(2 * x) + 0.3 * rng.normal(size=60)
    X, T = x[:, None], y[:, None]
    tr, va = slice(0, 60, 2), slice(1, 60, 2)
    sizes = (1, 20, 1)
    res = train_lm(sizes, nguyen_widrow(sizes, 1), X[tr], T[tr], X[va], T[va], max_fail=4)
    assert res.stop_reason == "max_fail"
    rec = res.record
    assert res.vperf == np.nanmin(rec.vperf)
    assert res.best_epoch == int(np.nanargmin(rec.vperf))
    assert res.best_epoch < res.n_epochs
    direct = float(np.mean((T[va] - mlp_forward(res.weights, X[va], sizes)) ** 2))
    assert direct == pytest.approx(res.vperf, rel=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "reason"),
    [
        ({"epochs": 5}, "epochs"),
        ({"goal": 1e-2}, "goal"),
        ({"min_grad": 1e3}, "min_grad"),
        ({"mu_max": 1e-3}, "mu_max"),
    ],
)
def test_stop_reasons(kwargs, reason):
    X, T = _sine(50)
    sizes = (1, 4, 1)
    res = train_lm(sizes, nguyen_widrow(sizes, 0), X, T, **kwargs)
    assert res.stop_reason == reason
    if reason == "epochs":
        assert res.n_epochs == 5 and len(res.record) == 6
    if reason == "goal":
        assert res.record.perf[-1] <= 1e-2 < res.record.perf[0]
    if reason in ("min_grad", "mu_max"):
        assert res.n_epochs == 0


def test_stop_check_order_goal_before_epochs():
    X, T = _sine(50)
    sizes = (1, 4, 1)
    res = train_lm(sizes, nguyen_widrow(sizes, 0), X, T, epochs=0, goal=1e9)
    assert res.stop_reason == "goal"


def test_final_mse_close_to_scipy_least_squares_lm():
    rng = np.random.default_rng(1)
    x = np.sort(rng.uniform(-1, 1, 80))
    X, T = x[:, None], (np.sin(3 * x) + 0.1 * rng.normal(size=80))[:, None]
    sizes = (1, 3, 1)
    w0 = nguyen_widrow(sizes, random_state=0)
    res = train_lm(sizes, w0, X, T, epochs=300)

    def fun(w):
        return (T - mlp_forward(w, X, sizes)).ravel()

    def jac(w):
        return -mlp_jacobian(w, X, sizes)[1]

    sp = least_squares(fun, w0, jac=jac, method="lm", max_nfev=5000)
    mse_sp = float(np.mean(sp.fun**2))
    assert abs(res.perf - mse_sp) <= 0.1 * mse_sp


def test_seed_reproducibility():
    X, T = _sine(60)
    a = MLPRegressorLM((5,), epochs=20, random_state=11).fit(X, T)
    b = MLPRegressorLM((5,), epochs=20, random_state=11).fit(X, T)
    c = MLPRegressorLM((5,), epochs=20, random_state=12).fit(X, T)
    np.testing.assert_array_equal(a.weights_, b.weights_)
    np.testing.assert_array_equal(a.record_.perf, b.record_.perf)
    assert not np.array_equal(a.weights_, c.weights_)
