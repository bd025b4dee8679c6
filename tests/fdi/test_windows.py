"""Sliding-window cumulative residuals of the diagnoser against brute force."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nnfdi.fdi import Diagnoser, SignatureTable, ThresholdDetector, write_calibration

from ._fakes import PrecomputedBank
from ._reference import probabilities, window_sums

LABELS = ["fault-free", "f1", "f2", "f3"]


def _bank(residuals, labels=LABELS, threshold=100.0):
    bank = PrecomputedBank(residuals, labels)
    det = ThresholdDetector.from_dict(
        {"kappa": 10.0, "sigma": [threshold / 10] * 2, "thresholds": [threshold] * 2}
    )
    table = SignatureTable.from_signatures({lab: [0, 0, 1, 0] for lab in labels[1:]})
    write_calibration(bank, det, table)
    return bank


def _window_seconds(w):
    return None if w == 0 else float(w - 1)


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 70),
    w=st.integers(0, 25),
    seed=st.integers(0, 2**31),
    nan_fraction=st.sampled_from([0.0, 0.1]),
)
def test_single_stage_sums_equal_brute_force(n, w, seed, nan_fraction):
    rng = np.random.default_rng(seed)
    r = rng.normal(0, 3.0, (n, len(LABELS), 2)) * rng.lognormal(0, 2, (n, 1, 1))
    r[rng.random(r.shape) < nan_fraction] = np.nan
    bank = _bank(r, threshold=1e300)
    d = Diagnoser(
        bank, window=_window_seconds(w), scheme="single-stage", single_stage_faults=LABELS[1:]
    )
    res = d.run_residuals(r)
    expected = np.sqrt(window_sums(r, w).sum(axis=-1))
    np.testing.assert_allclose(res.distances, expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(res.rho, np.sqrt(window_sums(r, w)), rtol=1e-9, atol=1e-12)
    for i in range(n):
        np.testing.assert_allclose(res.probabilities[i], probabilities(expected[i]), rtol=1e-9)
    assert np.array_equal(res.missing, np.isnan(r).any(axis=(1, 2)))


@settings(max_examples=60, deadline=None)
@given(n=st.integers(2, 70), w=st.integers(0, 25), seed=st.integers(0, 2**31))
def test_hierarchical_sums_count_from_tau(n, w, seed):
    rng = np.random.default_rng(seed)
    tau = int(rng.integers(0, n))
    r = rng.normal(0, 1.0, (n, len(LABELS), 2))
    r[tau, 0, 1] = 500.0  # F+ on R_0 at tau: detection, candidates f1, f2, f3
    bank = _bank(r)
    # the paper's rule: the one sample beyond the threshold at tau detects
    d = Diagnoser(bank, window=_window_seconds(w), scheme="hierarchical", confirmation=1)
    res = d.run_residuals(r)
    assert res.diagnosis.detection_time == float(tau)
    assert np.isnan(res.distances[:tau]).all()
    expected = np.sqrt(window_sums(r, w, start=tau).sum(axis=-1))
    np.testing.assert_allclose(res.distances[tau:], expected[tau:], rtol=1e-9, atol=1e-12)
    for i in range(tau, n):
        np.testing.assert_allclose(
            res.probabilities[i, 1:], probabilities(expected[i, 1:]), rtol=1e-9
        )
        assert np.isnan(res.probabilities[i, 0])


def test_window_zero_is_current_sample_and_inf_is_everything():
    rng = np.random.default_rng(3)
    r = rng.normal(0, 1.0, (40, len(LABELS), 2))
    bank = _bank(r, threshold=1e300)
    kw = {"scheme": "single-stage", "single_stage_faults": LABELS[1:]}
    now = Diagnoser(bank, window=0.0, **kw).run_residuals(r)
    np.testing.assert_allclose(now.distances, np.sqrt((r**2).sum(axis=-1)), rtol=1e-12)
    full = Diagnoser(bank, window=np.inf, **kw).run_residuals(r)
    np.testing.assert_allclose(
        full.distances, np.sqrt(np.cumsum((r**2).sum(axis=-1), axis=0)), rtol=1e-12
    )
    assert (
        Diagnoser(bank, window=None, **kw).run_residuals(r).to_dict()["settings"]["window"] is None
    )


def test_dt_scales_the_sums():
    rng = np.random.default_rng(4)
    r = rng.normal(0, 1.0, (30, len(LABELS), 2))
    bank = _bank(r, threshold=1e300)
    kw = {"scheme": "single-stage", "single_stage_faults": LABELS[1:]}
    a = Diagnoser(bank, window=10.0, dt=1.0, **kw).run_residuals(r)
    b = Diagnoser(bank, window=20.0, dt=2.0, **kw).run_residuals(r)
    np.testing.assert_allclose(b.distances, np.sqrt(2.0) * a.distances, rtol=1e-12)


@pytest.mark.parametrize("w", [1, 7, 50])
def test_running_sums_do_not_drift(w):
    # huge residuals leave the window, tiny ones remain: running sums without a
    # guard keep an absolute error ~ eps * 1e8 that swamps the tiny sum
    n = 3000
    rng = np.random.default_rng(5)
    r = np.empty((n, len(LABELS), 2))
    r[:200] = rng.normal(0, 1e4, (200, len(LABELS), 2))
    r[200:] = rng.normal(0, 1e-4, (n - 200, len(LABELS), 2))
    bank = _bank(r, threshold=1e300)
    kw = {"scheme": "single-stage", "single_stage_faults": LABELS[1:]}
    res = Diagnoser(bank, window=float(w - 1), **kw).run_residuals(r)
    tail = slice(200 + w, n)
    expected = np.sqrt(window_sums(r, w).sum(axis=-1))
    np.testing.assert_allclose(res.distances[tail], expected[tail], rtol=1e-9)
    assert np.all(res.distances >= 0)
