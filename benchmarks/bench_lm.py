"""Benchmark of ``nnfdi.nn``: Levenberg-Marquardt training and bank streaming.

Run with ``OMP_NUM_THREADS=1 python benchmarks/bench_lm.py [--repeats 3] [--quick]``.
Prints:

* LM (trainlm semantics) time per epoch and to convergence for a (6, 3, 2)
  network (sizes (6, 6, 3, 2)) on 10,000 samples of a smooth 6-input, 2-output function;
* scipy ``least_squares(method="lm")`` time to reach the same MSE from the same
  start (its residuals and Jacobian by ``mlp_forward`` / ``mlp_jacobian``; the
  time MINPACK spends outside them is printed too, a lower bound of scipy's
  time with free residuals and Jacobians), and the ratio of LM's time to
  convergence (validation stop included) to it;
* scikit-learn ``MLPRegressor`` (lbfgs, adam) MSE reached in the same time;
* streaming residuals of a 20-model (6, 3, 2) bank: samples/s in one stream and
  model evaluations/s batched over many streams.

All MSEs are in the scaled ([-1, 1]) target space. Figures are medians over
the repeats.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from nnfdi.nn import (
    BankModel,
    MapMinMax,
    ModelBank,
    NARXModel,
    mlp_forward,
    mlp_jacobian,
    nguyen_widrow,
    train_lm,
)


def smooth_function(n, seed):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1.0, 1.0, size=(n, 6))
    y1 = np.sin(X[:, 0] + X[:, 1] * X[:, 2]) + 0.5 * X[:, 3]
    y2 = np.cos(2.0 * X[:, 4]) * X[:, 5] + np.tanh(X[:, 0] - X[:, 3])
    return X, np.column_stack([y1, y2])


def bench_training(repeats, n=10_000, max_nfev=1000):
    X, Y = smooth_function(n, 0)
    Xv, Yv = smooth_function(n // 5, 1)
    xs, ys = MapMinMax().fit(X), MapMinMax().fit(Y)
    Xs, Ys, Xvs, Yvs = xs.transform(X), ys.transform(Y), xs.transform(Xv), ys.transform(Yv)
    sizes = (6, 6, 3, 2)
    w0 = nguyen_widrow(sizes, random_state=0)

    times, res = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = train_lm(sizes, w0, Xs, Ys, Xvs, Yvs)
        times.append(time.perf_counter() - t0)
    t_lm = float(np.median(times))
    # per epoch: a fixed number of epochs without early stopping
    per = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        r20 = train_lm(sizes, w0, Xs, Ys, epochs=20, min_grad=0.0)
        per.append((time.perf_counter() - t0) / r20.n_epochs)
    t_epoch = float(np.median(per))
    target = res.perf
    print(f"== LM training, (6, 3, 2) on {n} samples (+{n // 5} validation) ==")
    print(f"  time per epoch            : {1e3 * t_epoch:8.2f} ms")
    print(
        f"  to convergence            : {t_lm:8.2f} s  ({res.n_epochs} epochs, stop "
        f"'{res.stop_reason}', best epoch {res.best_epoch})"
    )
    print(f"  train MSE / val MSE       : {res.perf:.3e} / {res.vperf:.3e}")
    t0 = time.perf_counter()
    long = train_lm(sizes, w0, Xs, Ys, epochs=300)
    print(
        f"  no validation, 300 epochs : {time.perf_counter() - t0:8.2f} s, train MSE "
        f"{long.perf:.3e} (stop '{long.stop_reason}', single run)"
    )

    # scipy least_squares 'lm' from the same start: time to reach the same MSE
    class _Reached(Exception):
        pass

    def run_scipy():
        from scipy.optimize import least_squares

        trace = []
        inside = [0.0]  # time spent in fun and jac (our NumPy code, not MINPACK)
        t0 = time.perf_counter()

        def fun(w):
            t1 = time.perf_counter()
            e = (Ys - mlp_forward(w, Xs, sizes)).ravel()
            mse = float(np.mean(e * e))
            t2 = time.perf_counter()
            inside[0] += t2 - t1
            trace.append((t2 - t0, mse, inside[0]))
            if mse <= target:
                raise _Reached  # stop MINPACK as soon as LM's MSE is matched
            return e

        def jac(w):
            t1 = time.perf_counter()
            J = -mlp_jacobian(w, Xs, sizes)[1]
            inside[0] += time.perf_counter() - t1
            return J

        try:
            least_squares(fun, w0, jac=jac, method="lm", max_nfev=max_nfev)
        except _Reached:
            pass
        hit = [(t, t - t_in) for t, m, t_in in trace if m <= target]
        t_hit, t_minpack = hit[0] if hit else (np.nan, np.nan)
        return t_hit, len(trace), min(m for _, m, _ in trace), t_minpack

    sp = [run_scipy() for _ in range(repeats)]
    t_hit = float(np.median([s[0] for s in sp]))
    print("== scipy.optimize.least_squares(method='lm'), same start ==")
    if np.isfinite(t_hit):
        t_minpack = float(np.median([s[3] for s in sp]))
        print(f"  time to LM's MSE          : {t_hit:8.2f} s")
        print(f"  of which MINPACK itself   : {t_minpack:8.2f} s  (time outside fun/jac)")
        print(
            f"  ratio LM / scipy          : {t_lm / t_hit:8.2f}   "
            f"(LM / MINPACK alone: {t_lm / t_minpack:.2f})"
        )
    else:
        print("  time to LM's MSE          :  not reached")
    print(
        f"  function evaluations      : {int(np.median([s[1] for s in sp]))}"
        f" (cap {max_nfev}), best MSE {sp[0][2]:.3e}"
    )

    # scikit-learn in the same wall time as LM to convergence
    try:
        import warnings

        from sklearn.exceptions import ConvergenceWarning
        from sklearn.neural_network import MLPRegressor
    except ImportError:  # pragma: no cover
        print("== scikit-learn not installed ==")
        return
    print(f"== scikit-learn MLPRegressor (6, 3), tanh, {t_lm:.2f} s budget ==")
    for solver in ("lbfgs", "adam"):
        mses = []
        for rep in range(repeats):
            m = MLPRegressor(
                hidden_layer_sizes=(6, 3),
                activation="tanh",
                solver=solver,
                alpha=0.0,
                random_state=rep,
                max_iter=10 if solver == "lbfgs" else 1,
                warm_start=True,
                tol=0.0,
                shuffle=True,
            )
            t0 = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ConvergenceWarning)
                while time.perf_counter() - t0 < t_lm:
                    m.fit(Xs, Ys)
            mses.append(float(np.mean((Ys - m.predict(Xs)) ** 2)))
        print(f"  {solver:5s} train MSE reached   : {np.median(mses):.3e}   (LM: {target:.3e})")


def make_bank(n_models=20, seed=0):
    """A bank of ``n_models`` one-network (6, 3) NARX models (perturbed copies of one fit)."""
    import pandas as pd

    rng = np.random.default_rng(seed)
    n = 600
    t = np.arange(n, dtype=float)
    cv = 0.5 + 0.3 * np.sin(t / 15.0) + 0.02 * rng.standard_normal(n)
    p1 = 0.6 + 0.05 * np.sin(t / 27.0)
    p2 = 0.3 + 0.05 * np.cos(t / 21.0)
    t1 = 0.4 + 0.02 * np.sin(t / 40.0)
    x = np.zeros(n)
    f = np.zeros(n)
    for k in range(1, n):
        x[k] = 0.7 * x[k - 1] + 0.3 * cv[k]
        f[k] = 0.5 * f[k - 1] + 0.5 * x[k] * np.sqrt(p1[k] - p2[k])
    rec = pd.DataFrame({"t": t, "CV": cv, "P1": p1, "P2": p2, "T1": t1, "X": x, "F": f})
    # One joint network with plain lags, so that the figures stay comparable across changes
    # of the library's default regressors (separate outputs, pressure taps).
    base = NARXModel(
        (6, 3),
        separate_outputs=False,
        flow_from_position=False,
        pressure_taps=0,
        epochs=5,
        random_state=0,
    ).fit(rec)
    assert base.structure_[0][1:] == (6, 3, 2), base.structure_
    d = base.to_dict()
    models = []
    for i in range(n_models):
        arrays = dict(d["arrays"])
        w = arrays["net0/weights"]
        arrays["net0/weights"] = w + 0.01 * rng.standard_normal(w.shape)
        models.append(BankModel(i, NARXModel.from_dict({"meta": d["meta"], "arrays": arrays})))
    return ModelBank(models), rec


def bench_streaming(repeats):
    bank, rec = make_bank(20)
    U = rec[["CV", "P1", "P2", "T1"]].to_numpy()
    Y = rec[["X", "F"]].to_numpy()
    print("== Streaming residuals, 20-model (6, 3, 2) bank ==")
    for mode in ("series-parallel", "parallel"):
        st = bank.streamer(mode)
        st.update(U[0], Y[0])  # compile / warm up
        rates = []
        n_steps = 20_000
        for _ in range(repeats):
            st.reset()
            t0 = time.perf_counter()
            for k in range(n_steps):
                j = k % U.shape[0]
                st.update(U[j], Y[j])
            rates.append(n_steps / (time.perf_counter() - t0))
        print(f"  one stream, {mode:15s}: {np.median(rates):12,.0f} samples/s")
        S, n_steps = 1000, 200
        Ub = np.repeat(U[:n_steps, None, :], S, axis=1)
        Yb = np.repeat(Y[:n_steps, None, :], S, axis=1)
        rates = []
        for _ in range(repeats):
            st = bank.streamer(mode)
            t0 = time.perf_counter()
            for k in range(n_steps):
                st.update(Ub[k], Yb[k])
            rates.append(S * len(bank) * n_steps / (time.perf_counter() - t0))
        print(f"  {S} streams, {mode:15s}: {np.median(rates):12,.0f} model evaluations/s")
    t0 = time.perf_counter()
    reps = 20
    for _ in range(reps):
        bank.residuals(rec)
    dt = (time.perf_counter() - t0) / reps
    print(
        f"  batch residuals           : {len(rec) * len(bank) / dt:12,.0f} model evaluations/s"
        f" ({len(rec)} samples)"
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="2,000 training samples")
    args = ap.parse_args()
    bench_training(args.repeats, n=2_000 if args.quick else 10_000)
    bench_streaming(args.repeats)


if __name__ == "__main__":
    main()
